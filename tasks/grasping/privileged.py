"""The `privileged` planning mode's ground truth: the one place a planning scene learns from the
simulation. It holds one body per object in the bin, put at its true pose before each plan (the target
itself left out), so the hand is checked against the other objects' true geometry: an upper bound of
what sensing could give, marked as ground truth in every report."""

from __future__ import annotations

from collections.abc import Sequence

from binpick.objects.model import ObjectModel
from binpick.sim.scene import BinScene
from binpick.tasks.grasping.planning_scene import PlanningScene


def ground_truth_planning_scene(scene: BinScene, catalogue: Sequence[ObjectModel]) -> PlanningScene:
    """A planning scene of the scene's workcell and `catalogue` that also knows every object in the bin."""
    return PlanningScene(scene.config, catalogue, known=scene.object_models)


def sync_ground_truth(planning: PlanningScene, scene: BinScene, target_instance: int | None) -> None:
    """Put the planning scene's known objects where the simulation has them: those still in the bin
    except `target_instance` (the one planned for, which the planner sees at its estimate)."""
    planning.place_known(
        [
            scene.object_pose(i.instance_id)
            if scene.in_play(i.instance_id) and i.instance_id != target_instance
            else None
            for i in scene.instances
        ]
    )
