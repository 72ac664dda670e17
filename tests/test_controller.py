"""The pick controller executes what the planner planned, phase by phase."""

from __future__ import annotations

import numpy as np
import pytest

from sim.panda import PANDA
from tasks.grasping.controller import PickController
from tasks.grasping.ik import ArmIK
from tasks.grasping.outcome import Reason
from tasks.grasping.planner import GraspPlanner, PlannerConfig


class RecordingController(PickController):
    """Records every Cartesian goal and where the TCP was when the move ended."""

    def move(self, goal, duration, gripper, check_collision=False):
        result = super().move(goal, duration, gripper, check_collision)
        self.moves.append((goal.copy(), self.tcp_pose()))
        return result


def _plan(scene, pregrasp_distance: float):
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(scene, ik, PlannerConfig(pregrasp_distance=pregrasp_distance))
    capture = scene.capture(visibility=False)
    for instance in (1, 2, 3):
        model, pose = scene.object_models[instance - 1], scene.object_pose(instance)
        plan = planner.plan(pose, model, instance, capture.observation, capture.mask == instance)
        if plan.ok:
            return ik, plan.grasp, instance
    pytest.fail("no plannable object in the scene")


@pytest.mark.parametrize("pregrasp_distance", [0.06, 0.14])
def test_the_executed_pregrasp_is_the_planned_one(binpick_scene, pregrasp_distance):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True, depth_noise=None)
    ik, grasp, instance = _plan(scene, pregrasp_distance)
    controller = RecordingController(scene, ik)
    controller.moves = []
    outcome = controller.execute(grasp, instance)
    assert outcome.reason not in (Reason.IK_FAILED, Reason.SIM_UNSTABLE), outcome.detail
    goals = [goal for goal, _ in controller.moves]
    # the pre-grasp, the grasp, the lift (above the pre-grasp is reached in joint space)
    pregrasp_goal, reached = controller.moves[0]
    np.testing.assert_allclose(pregrasp_goal, grasp.T_world_pregrasp, atol=1e-12)
    back = grasp.T_world_tcp[:3, 3] - pregrasp_goal[:3, 3]
    assert np.linalg.norm(back) == pytest.approx(pregrasp_distance, abs=1e-9)
    assert np.linalg.norm(reached[:3, 3] - pregrasp_goal[:3, 3]) < 2 * controller.config.position_tolerance
    np.testing.assert_allclose(goals[1], grasp.T_world_tcp, atol=1e-12)


def test_the_hand_comes_in_the_way_the_planner_checked(binpick_scene):
    """The transit from the ready pose to above the pre-grasp goes to the IK solution the planner
    checked. A grasp tilted 35 deg (from a validation bin): a Cartesian transit took the wrist to its
    limit on another branch and stopped 23 mm from above the pre-grasp (`ik_failed`)."""
    from tasks.grasping.planner import come_in

    scene = binpick_scene(seed=5, objects=1, pickable_only=True, depth_noise=None)
    scene.remove_object(1)
    goal = np.array(
        [
            [-0.99906, -0.03548, -0.02501, 0.60079],
            [-0.04341, 0.81656, 0.57563, 0.12298],
            [0.0, 0.57618, -0.81733, 0.05089],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    goal[:3, :3] = np.linalg.svd(goal[:3, :3])[0] @ np.linalg.svd(goal[:3, :3])[2]  # exactly a rotation
    pregrasp = goal.copy()
    pregrasp[:3, 3] -= goal[:3, 2] * PANDA.pregrasp_distance
    ik = ArmIK(PANDA.ready)
    assert come_in(ik, pregrasp, goal) is not None  # the planner's check: reachable
    controller = PickController(scene, ik)
    failed, why = controller._come_in(pregrasp, goal, controller.gripper.open_command, {})
    assert failed is None, why


def test_a_pick_runs_its_phases_in_order_and_names_its_outcome(binpick_scene):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True, depth_noise=None)
    ik, grasp, instance = _plan(scene, PANDA.pregrasp_distance)
    outcome = PickController(scene, ik).execute(grasp, instance)
    assert isinstance(outcome.reason, Reason)
    assert list(outcome.timings)[:3] == ["open", "pregrasp", "approach"]
    if outcome.success:
        assert outcome.lift_height >= 0.10 and outcome.lifted_instance == instance
        assert list(outcome.timings) == ["open", "pregrasp", "approach", "close", "lift", "hold"]
    assert outcome.wall_time > 0
