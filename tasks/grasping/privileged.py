"""The `privileged` planning mode's ground truth: the one place a planning scene learns from the
simulation. It holds one body per object in the bin, put at its true pose in the frame planned from
before each plan (the target itself left out), so the hand is checked against the other objects' true geometry: an upper bound of
what sensing could give, marked as ground truth in every report."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.perception.segmentation.types import Detection
from binpick.sim.observation import GroundTruth
from binpick.sim.scene import BinScene
from binpick.tasks.grasping.planning_scene import PlanningScene


def ground_truth_planning_scene(scene: BinScene, catalogue: Sequence[ObjectModel]) -> PlanningScene:
    """A planning scene of the scene's workcell and `catalogue` that also knows every object in the bin."""
    return PlanningScene(scene.config, catalogue, known=scene.object_models)


def sync_ground_truth(
    planning: PlanningScene, poses: Mapping[int, np.ndarray], target_instance: int | None
) -> None:
    """Put the planning scene's known objects at their true poses (`poses`: T_world_obj by instance id,
    of those still in the bin), all but `target_instance` (planned for, it is seen at its estimate)."""
    planning.place_known(
        [
            poses.get(instance_id) if instance_id != target_instance else None
            for instance_id in range(1, len(planning.known_models) + 1)
        ]
    )


def sync_to_frame(planning: PlanningScene, truth: GroundTruth, target: Detection) -> None:
    """`sync_ground_truth` to a frame's ground truth, leaving out the object `target`'s segment covers."""
    covered, _ = truth.covered(target.mask, target.instance_id)
    sync_ground_truth(planning, truth.poses, covered)
