"""The pick controller executes what the planner planned, phase by phase."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.sim.panda import PANDA
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.evaluation import judge
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import GraspPlanner, PlannerConfig

from planning_helpers import planning_scene


class RecordingController(PickController):
    """Records every Cartesian goal and where the TCP was when the move ended."""

    def move(self, goal, duration, gripper, check_collision=False):
        result = super().move(goal, duration, gripper, check_collision)
        self.moves.append((goal.copy(), self.tcp_pose()))
        return result


def _plan(scene, pregrasp_distance: float):
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(planning_scene(scene), ik, PlannerConfig(pregrasp_distance=pregrasp_distance))
    capture = scene.capture(visibility=False)
    for instance in (1, 2, 3):
        model, pose = scene.object_models[instance - 1], scene.object_pose(instance)
        plan = planner.plan(pose, model, capture.observation, capture.mask == instance)
        if plan.ok:
            return ik, plan.grasp, instance
    pytest.fail("no plannable object in the scene")


@pytest.mark.parametrize("pregrasp_distance", [0.06, 0.14])
def test_the_executed_pregrasp_is_the_planned_one(binpick_scene, pregrasp_distance):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True, depth_noise=None)
    ik, grasp, instance = _plan(scene, pregrasp_distance)
    controller = RecordingController(scene, ik)
    controller.moves = []
    outcome = judge(controller.execute(grasp), instance, controller.config)
    assert outcome.reason not in (Reason.IK_FAILED, Reason.SIM_UNSTABLE), outcome.detail
    goals = [goal for goal, _ in controller.moves]
    # above the pre-grasp, the pre-grasp, the grasp, the lift
    pregrasp_goal, reached = controller.moves[1]
    np.testing.assert_allclose(pregrasp_goal, grasp.T_world_pregrasp, atol=1e-12)
    back = grasp.T_world_tcp[:3, 3] - pregrasp_goal[:3, 3]
    assert np.linalg.norm(back) == pytest.approx(pregrasp_distance, abs=1e-9)
    assert np.linalg.norm(reached[:3, 3] - pregrasp_goal[:3, 3]) < 2 * controller.config.position_tolerance
    np.testing.assert_allclose(goals[2], grasp.T_world_tcp, atol=1e-12)
    _, at_grasp = controller.moves[2]  # the arm settled at the grasp before the fingers closed
    assert (
        np.linalg.norm(at_grasp[:3, 3] - grasp.T_world_tcp[:3, 3])
        < controller.config.grasp_position_tolerance
    )


def test_the_planner_accepts_the_way_in_the_controller_can_make(binpick_scene):
    """The planners run the controller's way in on the arm alone (`ArmDryRun.way_in`) and accept what it
    reaches. A grasp tilted 35 deg (from a validation bin) that the IK reaches by iterating from the ready
    pose: along the controller's path the wrist runs into its limit, 23 mm short above the pre-grasp
    (`ik_failed`); the same grasp with the fingers swapped is fine. A suction pose tilted 18 deg that the
    IK alone ends 1.2 tolerances short of (the arm settles onto it). The verdicts must agree."""
    from binpick.tasks.grasping.motion import ArmDryRun
    from binpick.tasks.grasping.planner import FLIP_ABOUT_APPROACH

    def come_in(scene, ik, goal: np.ndarray) -> tuple[bool, bool, str]:
        pregrasp = goal.copy()
        pregrasp[:3, 3] -= goal[:3, 2] * PANDA.pregrasp_distance
        planned = ArmDryRun(ik, scene.config.timestep).way_in(pregrasp, goal) is not None
        controller = PickController(scene, ik)
        controller.go_home()
        failed, why = controller._come_in(pregrasp, goal, controller.gripper.open_command, {})
        return planned, failed is None, why

    def rotation(T: np.ndarray) -> np.ndarray:
        u, _, vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = u @ vt  # exactly a rotation
        return T

    scene = binpick_scene(seed=5, objects=1, pickable_only=True, depth_noise=None)
    scene.remove_object(1)
    tilted = rotation(
        np.array(
            [
                [-0.99906, -0.03548, -0.02501, 0.60079],
                [-0.04341, 0.81656, 0.57563, 0.12298],
                [0.0, 0.57618, -0.81733, 0.05089],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    )
    ik = ArmIK(PANDA.ready)
    _, iterated = ik.solve(tilted, PANDA.ready)
    assert iterated  # what the planner used to check
    verdicts = []
    for goal in (tilted, tilted @ FLIP_ABOUT_APPROACH):
        planned, reached, why = come_in(scene, ik, goal)
        assert planned == reached, why
        verdicts.append(planned)
    assert verdicts == [False, True]

    suction = binpick_scene(seed=5, objects=1, pickable_only=True, depth_noise=None, gripper="suction")
    suction.remove_object(1)
    pose = rotation(
        np.array(
            [
                [0.93831, 0.16209, 0.30545, 0.32697],
                [0.15678, -0.98674, 0.04201, 0.03441],
                [0.30821, 0.00847, -0.95128, 0.05396],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    )
    assert come_in(suction, ArmIK(PANDA.ready, gripper="suction"), pose)[:2] == (True, True)


def test_the_hand_rises_out_of_a_deep_tote_before_it_turns_home(binpick_scene):
    """From low in the tote (where a push ends) the arm goes home without touching the walls: it rises
    above the rim first. (Turning home from there in joint space swept the fingers through the wall and
    left them jammed shut: every later grasp missed.)"""
    from binpick.sim.config import BinConfig

    scene = binpick_scene(seed=2, objects=1, bin=BinConfig.preset("tote"), depth_noise=None)
    scene.remove_object(1)
    controller = PickController(scene, ArmIK(PANDA.ready))
    controller.go_home()
    low = np.eye(4)
    low[:3, :3] = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]  # down, the palm along the tote
    low[:3, 3] = [0.5, -0.05, scene.config.bin.floor_z + 0.12]  # 9 cm below the rim
    controller.ik.reset(PANDA.ready)
    controller._joint_move(PANDA.ready, controller.gripper.closed_command)
    above = low.copy()
    above[2, 3] = scene.config.bin.rim_z + 0.15
    for goal in (above, low):
        failed, why = controller.move(goal, 1.0, controller.gripper.closed_command, check_collision=True)
        assert failed is None, why

    touched: list[str] = []
    tick = controller.tick

    def watched(q_arm, gripper):
        tick(q_arm, gripper)
        touched.append(controller._hand_touches_scenery())

    controller.tick = watched
    controller.go_home()
    assert not any(touched), sorted(set(touched) - {""})
    np.testing.assert_allclose(scene.data.qpos[:7], PANDA.home[:7], atol=0.02)
    assert controller.gripper.gap() > 0.95 * PANDA.hand.max_width  # open again


def test_a_part_picked_from_the_tote_is_lifted_out_over_its_rim(binpick_scene):
    """The lift goes up lift_height or out of the bin, whichever is higher: from a 20 cm deep tote the part
    (how far it hangs below the hand known from its estimate) is held above the rim, not inside it."""
    from binpick.sim.config import BinConfig

    scene = binpick_scene(
        seed=4, objects=1, pickable_only=True, bin=BinConfig.preset("tote"), depth_noise=None
    )
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(planning_scene(scene), ik)
    capture = scene.capture(visibility=False)
    model, pose = scene.object_models[0], scene.object_pose(1)
    plan = planner.plan(pose, model, capture.observation, capture.mask == 1)
    assert plan.ok, plan.detail
    assert plan.grasp.hang > 0.01  # the part reaches below the TCP
    controller = PickController(scene, ik)
    outcome = judge(controller.execute(plan.grasp), 1, controller.config)
    assert outcome.reason is Reason.SUCCESS, outcome.detail
    held = scene.object_pose(1)
    lowest = float((model.vertices @ held[2, :3]).min() + held[2, 3])
    assert lowest > scene.config.bin.rim_z, f"held {1000 * (scene.config.bin.rim_z - lowest):.0f} mm inside"
