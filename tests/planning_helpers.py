"""Planning scenes for tests that plan on a simulated bin: the sensed one a robot has, or the privileged
one filled from the simulation's truth (synced before each plan, as `PickAttempt` does)."""

from __future__ import annotations

import numpy as np

from binpick.sim.scene import BinScene
from binpick.tasks.grasping.planning_scene import PlanningScene
from binpick.tasks.grasping.privileged import ground_truth_planning_scene, sync_ground_truth


def planning_scene(scene: BinScene, privileged: bool = False) -> PlanningScene:
    """The planning scene of `scene`'s workcell with its objects as the catalogue."""
    if privileged:
        return ground_truth_planning_scene(scene, scene.object_models)
    return PlanningScene(scene.config, scene.object_models)


def true_poses(scene: BinScene) -> dict[int, np.ndarray]:
    """The true pose of every object still in the bin, by instance id (what a frame's truth holds)."""
    return {
        i.instance_id: scene.object_pose(i.instance_id)
        for i in scene.instances
        if scene.in_play(i.instance_id)
    }


def plan_instance(planner, scene: BinScene, instance: int, T: np.ndarray | None = None, model=None, **kwargs):
    """`planner.plan` on an instance (at its true pose unless `T`, as its own model unless `model`),
    the privileged planning scene synced to the simulation first."""
    if planner.planning.ground_truth:
        sync_ground_truth(planner.planning, true_poses(scene), instance)
    T = scene.object_pose(instance) if T is None else T
    model = scene.object_models[instance - 1] if model is None else model
    return planner.plan(T, model, **kwargs)
