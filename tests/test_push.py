"""Pushing a part no grasp reaches: the plan from the estimate and the camera, the motion, the counts."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from binpick.objects.model import ObjectModel
from binpick.sim.config import BinConfig
from binpick.sim.panda import PANDA
from binpick.tasks.campaign.summary import summarize_estimator
from binpick.tasks.grasping.controller import PickController
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import GraspPlanner
from binpick.tasks.grasping.policy import PastPush, PushMemory
from binpick.tasks.grasping.push import PushConfig, PushPlanner, _hand_poses
from binpick.tasks.grasping.push_sim import PushSimulator
from binpick.tasks.grasping.sensed import SensedObstacles

from planning_helpers import planning_scene


def test_a_planned_push_moves_the_part_where_it_was_planned_to_go(binpick_scene):
    scene = binpick_scene(seed=3, objects=1, pickable_only=True, depth_noise=None)
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(planning_scene(scene), ik)
    capture = scene.capture(visibility=False)
    model, before = scene.object_models[0], scene.object_pose(1)
    plan = PushPlanner(planner).plan(before, model, capture.observation, capture.mask == 1)
    assert plan.ok, plan.detail
    push = plan.push
    d = push.direction
    assert abs(np.linalg.norm(d) - 1) < 1e-9 and d[2] == 0.0
    # the fingers come down behind the part (on the far side from where it goes), near the floor
    points = model.vertices[:, :2] @ before[:2, :2].T + before[:2, 3] - push.T_world_start[:2, 3]
    ahead = np.abs(points @ np.array([-d[1], d[0]])) < PANDA.hand.finger_thickness  # in the hand's way
    assert ahead.any() and (points[ahead] @ d[:2]).min() > PANDA.hand.finger_width / 2
    assert push.T_world_start[2, 3] - PANDA.hand.tip_beyond_tcp < scene.config.bin.floor_z + 0.02
    # the planner pushes a part only where a grasp reaches it (as its simulation predicts), or to give
    # it room enough that a later push may
    moved = push.T_world_obj_end
    reached = planner.plan(moved, model, capture.observation, capture.mask == 1).ok
    assert reached or push.room_gain >= PushConfig().min_room_gain
    # a push like one that left the part where it was is not made again
    made = PastPush(tuple(push.direction[:2]), push.on_top)
    again = PushPlanner(planner).plan(before, model, capture.observation, capture.mask == 1, avoid=[made])
    assert again.push is None or not made.same_as(again.push.direction, again.push.on_top), again.detail

    outcome = PickController(scene, ik).push(push)
    assert outcome.reason is Reason.PUSHED, outcome.detail
    assert list(outcome.timings) == ["open", "pregrasp", "approach", "push", "retreat"]
    shift = scene.object_pose(1)[:3, 3] - before[:3, 3]
    along = float(shift[:2] @ d[:2])
    # a part that rolls or turns goes less far than the hand (the next attempt sees where it went)
    assert along > 0.3 * push.travel, f"moved {along * 1000:.0f} mm of {push.travel * 1000:.0f} mm"
    assert np.linalg.norm(shift[:2] - along * d[:2]) < along  # within 45 deg of the planned direction
    half = np.array(scene.config.bin.inner_size[:2]) / 2
    assert np.all(np.abs(scene.object_pose(1)[:2, 3] - scene.config.bin.center_xy) < half)


def test_a_push_that_left_the_part_where_it_was_is_remembered_and_one_that_moved_it_is_not():
    pushed = np.zeros((240, 320), bool)
    pushed[100:160, 100:160] = True  # a 60 px (~6 cm) part
    memory = PushMemory()
    memory.record(pushed, PastPush((1.0, 0.0), on_top=True))
    assert memory.still(pushed) == [PastPush((1.0, 0.0), on_top=True)]
    nudged = np.roll(pushed, 1, axis=1)  # 1 px: segmentation noise, the part is where it was
    assert memory.still(nudged)
    moved = np.roll(pushed, 6, axis=1)  # 6 px along the push: a step made
    assert memory.still(moved) == []
    past = memory.still(pushed)[0]
    assert past.same_as(np.array([np.cos(0.1), np.sin(0.1), 0.0]), True)  # 6 deg off: the same push
    assert not past.same_as(np.array([np.cos(0.3), np.sin(0.3), 0.0]), True)  # 17 deg off: another
    assert not past.same_as(np.array([1.0, 0.0, 0.0]), False)  # a side push is another kind


def test_pushes_are_counted_apart_from_pick_attempts():
    def row(attempt: int, reason: str, **fields) -> dict:
        return {
            "episode": 0,
            "attempt": attempt,
            "reason": reason,
            "is_success": reason == "success",
            "objects_in_bin": 2,
            "timings": {"motion": 10.0},
            **fields,
        }

    rows = [
        row(1, "pushed", push={"travel": 0.05}),
        row(2, "success", grasp_outcome="success"),
        row(3, "missed", grasp_outcome="missed"),
        row(4, "pushed", push={"travel": 0.08}),
        row(5, "success", grasp_outcome="success"),
    ]
    summary = summarize_estimator(rows)
    assert summary["attempts"] == 3 and summary["pushes"] == 2
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert "pushed" not in summary["reasons"]
    figures = summary["bin_picking"]
    assert figures["pushes"] == 2
    assert figures["clearance_rate"] == 1.0
    assert figures["attempts_per_removed_object"] == pytest.approx(5 / 2)  # every action counts
    assert figures["longest_failure_run"] == 1  # pushes neither break nor extend a run of failures
    assert figures["picks_per_hour_simulated"] == pytest.approx(3600 * 2 / 50)  # pushes' motion included


def _box(size: tuple[float, float, float]) -> ObjectModel:
    return _part("box", trimesh.creation.box(size))


def _part(name: str, mesh: trimesh.Trimesh) -> ObjectModel:
    faces = np.asarray(mesh.faces)
    return ObjectModel(
        name,
        "test",
        np.asarray(mesh.vertices, float),
        faces,
        np.zeros((len(faces), 3, 2), np.float32),
        np.full((4, 4, 3), 128, np.uint8),
        mass=0.15,
    )


def test_the_push_simulation_turns_a_part_off_a_wall_where_a_centred_push_slides_it_along():
    """A 90 x 50 x 30 mm box 2 mm from the tray's +y wall, pushed on its end toward -x: through its
    centre it slides along the wall; slanted away from the wall beside the centre it comes off it."""
    bin_config = BinConfig()
    simulator = PushSimulator(bin_config)
    wall_y = bin_config.center_xy[1] + bin_config.inner_size[1] / 2
    T_box = np.eye(4)
    T_box[:3, 3] = [0.5, wall_y - 0.025 - 0.002, bin_config.floor_z + 0.015]
    model = _box((0.09, 0.05, 0.03))
    tip_z = bin_config.floor_z + 0.012 + PANDA.hand.tip_beyond_tcp

    def gap_to_wall(angle_deg: float, lateral: float) -> float:
        d = np.array([-np.cos(np.radians(angle_deg)), -np.sin(np.radians(angle_deg)), 0.0])
        contact = np.array([0.5 + 0.045, T_box[1, 3] + lateral, tip_z])
        T_start = _hand_poses(d, contact - d * (0.006 + PANDA.hand.finger_width / 2))[0]
        predicted = simulator.predict(model, T_box, T_start, d, 0.08, 0.08)
        assert predicted.rests_alone and predicted.moved > 0.04
        corners = model.vertices @ predicted.T_world_end[:3, :3].T + predicted.T_world_end[:3, 3]
        return float(wall_y - corners[:, 1].max())

    along = gap_to_wall(0.0, 0.0)
    off = gap_to_wall(22.5, 0.01)
    assert along < 0.004, f"a centred push left it {along * 1000:.1f} mm from the wall"
    assert off > along + 0.005, f"the slanted push left it {off * 1000:.1f} mm from the wall"


def test_a_part_that_does_not_rest_alone_at_its_estimate_is_flagged():
    """Balanced on an edge (as if leaning on a neighbour), the part falls in a world without that
    neighbour: the prediction says so instead of predicting from where it fell."""
    bin_config = BinConfig()
    simulator = PushSimulator(bin_config)
    model = _box((0.03, 0.05, 0.12))
    T_leaning = np.eye(4)
    T_leaning[:3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    T_leaning[:3, 3] = [0.5, 0.0, bin_config.floor_z + 0.065]
    T_start = _hand_poses(np.array([1.0, 0, 0]), np.array([0.4, 0.0, bin_config.floor_z + 0.02]))[0]
    predicted = simulator.predict(model, T_leaning, T_start, np.array([1.0, 0, 0]), 0.05, 0.08)
    assert not predicted.rests_alone


def test_a_push_from_the_top_rolls_a_bottle_off_the_wall_it_lies_along():
    """A bottle (60 x 150 mm) lying along the tray's +y wall, 0.5 mm from it: no finger fits behind it,
    and a push on its end slides it along the wall. The closed fingertips pressed on its top and moved
    away from the wall roll it off (the push planner's `on_top` pushes)."""
    bin_config = BinConfig()
    simulator = PushSimulator(bin_config)
    wall_y = bin_config.center_xy[1] + bin_config.inner_size[1] / 2
    radius = 0.03
    bottle = _part("bottle", trimesh.creation.cylinder(radius=radius, height=0.15, sections=48))
    T_bottle = np.eye(4)
    T_bottle[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()  # its axis along x
    T_bottle[:3, 3] = [0.5, wall_y - radius - 0.0005, bin_config.floor_z + radius]
    d = np.array([0.0, -1.0, 0.0])
    top = T_bottle[2, 3] + radius
    press = PushConfig().press_depth
    T_start = _hand_poses(d, np.array([0.5, T_bottle[1, 3], top - press + PANDA.hand.tip_beyond_tcp]))[0]
    predicted = simulator.predict(
        model := bottle, T_bottle, T_start, d, 0.05, 0.08, descend=0.03, on_top=True
    )
    assert predicted.rests_alone and predicted.plausible
    surface = model.vertices @ predicted.T_world_end[:3, :3].T + predicted.T_world_end[:3, 3]
    gap = float(wall_y - surface[:, 1].max())
    assert gap > 0.015, f"the bottle ended {gap * 1000:.1f} mm from the wall"
    assert predicted.T_world_end[2, 3] == pytest.approx(T_bottle[2, 3], abs=0.005)  # rolled, not lifted


def test_a_part_is_pushed_from_its_top_exactly_where_no_finger_fits_behind_it(binpick_scene):
    """A part with less room than `top_push_room` to a wall gets pushes from its top; with more, the
    closed fingers fit behind it for a push on its side. No room between the two is left without a
    push (with 30 mm, a part dragged 30-36 mm off a wall had neither)."""
    scene = binpick_scene(seed=3, objects=1, pickable_only=True, depth_noise=None)
    planner = GraspPlanner(planning_scene(scene), ArmIK(PANDA.ready))
    c, bin_config = PushConfig(), scene.config.bin
    wall_y = bin_config.center_xy[1] + bin_config.inner_size[1] / 2
    d = np.array([0.0, -1.0, 0.0])  # away from the +y wall

    def side_push_fits(room: float) -> bool:
        # the fingers' front face `contact_gap` behind the part's face nearest the wall, as plan() puts it
        tcp_y = wall_y - room + c.contact_gap + PANDA.hand.finger_width / 2
        tcp = np.array([0.5, tcp_y, bin_config.floor_z + c.tip_height + PANDA.hand.tip_beyond_tcp])
        static = list(planner.planning.static_geoms)
        return any(
            planner.clearance(T, static, planner.config.clearance_cap, opening=0.0) >= c.workcell_clearance
            for T in _hand_poses(d, tcp)
        )

    assert not side_push_fits(c.top_push_room - 0.001)
    assert side_push_fits(c.top_push_room + 0.001)


def test_the_fingertips_of_a_simulated_push_from_the_top_press_and_drag_where_the_hand_goes():
    """The part-alone prediction of a push from the top: the welded fingertips come down onto the part
    and drag a light box (20 g, the lightest procedural part) in the open along with them (they used to hang
    from the weld as from a 1 m pendulum, fall onto the part and stay where they fell)."""
    bin_config = BinConfig()
    simulator = PushSimulator(bin_config)
    model = _box((0.06, 0.06, 0.03))
    model.mass = 0.02
    T_box = np.eye(4)
    T_box[:3, 3] = [0.5, 0.0, bin_config.floor_z + 0.015]
    d = np.array([0.0, -1.0, 0.0])
    top = bin_config.floor_z + 0.03
    T_start = _hand_poses(
        d, np.array([0.5, 0.0, top - PushConfig().press_depth + PANDA.hand.tip_beyond_tcp])
    )[0]
    predicted = simulator.predict(model, T_box, T_start, d, 0.05, 0.08, descend=0.03, on_top=True)
    assert predicted.rests_alone and predicted.plausible
    along = float((predicted.T_world_end[:3, 3] - T_box[:3, 3]) @ d)
    assert along > 0.03, f"dragged {along * 1000:.1f} mm of 50"


def test_the_suction_tool_pushes_with_its_cup_its_vacuum_off(binpick_scene):
    """A cell without the jaw pushes too: the cup and shaft come down behind the part, the lip at the
    push's height (its TCP is at the lip), and slide it along as planned."""
    from binpick.tasks.grasping.gripper import make_gripper
    from binpick.tasks.grasping.suction_planner import SuctionPlanner

    scene = binpick_scene(seed=3, objects=1, pickable_only=True, depth_noise=None, gripper="suction")
    ik = ArmIK(PANDA.ready, gripper="suction")
    planner = SuctionPlanner(planning_scene(scene), ik)
    capture = scene.capture(visibility=False)
    model, before = scene.object_models[0], scene.object_pose(1)
    plan = PushPlanner(planner, tool="suction").plan(before, model, capture.observation, capture.mask == 1)
    assert plan.ok, plan.detail
    push = plan.push
    floor = scene.config.bin.floor_z
    assert floor + PushConfig().min_tip_height - 1e-6 <= push.T_world_start[2, 3] < floor + 0.02
    outcome = PickController(scene, ik, gripper=make_gripper(scene, "suction")).push(push)
    assert outcome.reason is Reason.PUSHED, outcome.detail
    shift = scene.object_pose(1)[:3, 3] - before[:3, 3]
    assert float(shift[:2] @ push.direction[:2]) > 0.3 * push.travel


@pytest.mark.parametrize("tool", ["parallel", "suction"])
def test_a_stir_sweeps_through_the_pile_from_free_floor_and_moves_its_parts(binpick_scene, tool):
    """At a dead end the mounted tool sweeps through what the camera sees: it comes down where the
    depth image shows free floor, stays clear of the bin's walls along the way, and moves parts."""
    from binpick.tasks.grasping.gripper import make_gripper
    from binpick.tasks.grasping.pusher import sensed_gap, workcell_gap
    from binpick.tasks.grasping.stir import StirConfig, StirPlanner
    from binpick.tasks.grasping.suction_planner import SuctionPlanner

    scene = binpick_scene(seed=5, objects=8, pickable_only=True, gripper=tool)
    ik = ArmIK(PANDA.ready, gripper=tool)
    planning = planning_scene(scene)
    planner = GraspPlanner(planning, ik) if tool == "parallel" else SuctionPlanner(planning, ik)
    capture = scene.capture(visibility=False)
    plan = StirPlanner().plan(planner, capture.observation)
    assert plan.ok, plan.detail
    stir = plan.stir
    assert stir.stir and stir.as_dict()["kind"] == "stir"
    sensed = SensedObstacles.everything(capture.observation, scene.config.bin)
    planner.use_proxy()
    assert sensed_gap(planner, sensed, stir.T_world_start) >= planner.config.min_clearance
    for T in (stir.T_world_start, stir.T_world_end):
        assert workcell_gap(planner, T, list(planning.static_geoms)) >= StirConfig().workcell_clearance
    planning.park_proxy()
    before = {i.instance_id: scene.object_pose(i.instance_id)[:3, 3] for i in scene.instances}
    outcome = PickController(scene, ik, gripper=make_gripper(scene, tool)).push(stir)
    assert outcome.reason is Reason.PUSHED, outcome.detail
    assert "stirred the pile" in outcome.detail
    moved = [np.linalg.norm(scene.object_pose(i)[:2, 3] - p[:2]) for i, p in before.items()]
    assert max(moved) > 0.01


def test_an_episode_at_a_dead_end_stirs_then_ends_after_stirs_without_a_pick():
    """Hex spacers in the tray under the 22 mm cup: lying on their sides no patch faces up, so at the
    dead end the cell stirs, at most STIRS_WITHOUT_PICK times in a row without a pick, and picks what
    the stirs stood up; stirs are counted with the pushes, not as pick attempts. Without stirs the
    episode ends at its first dead end."""
    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.episode import run_episode
    from binpick.tasks.grasping.policy import STIRS_WITHOUT_PICK

    catalogue = Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts" / "catalogue.toml"
    config = CampaignConfig.of(
        ["oracle"],
        episodes=1,
        seed=7,
        catalogue=str(catalogue),
        object_names=("hex_spacer",) * 3,
        objects=3,
        gripper="suction",
        segmenter="gt",
        max_attempts=20,
        stir=True,
    )
    rows = run_episode(config, "oracle", 0)
    stirs = [r for r in rows if (r.get("push") or {}).get("kind") == "stir"]
    assert stirs, [r["reason"] for r in rows]
    run = longest = 0
    for r in rows:
        run = 0 if r["is_success"] else run + (r in stirs)
        longest = max(longest, run)
    assert longest <= STIRS_WITHOUT_PICK
    summary = summarize_estimator(rows)
    assert summary["bin_picking"]["stirs"] == len(stirs)
    assert summary["attempts"] == len(rows) - summary["pushes"] < 20  # it ended before its budget
    assert summary["successes"] >= 1
    plain = run_episode(replace(config, settings=config.settings.with_(stir=False)), "oracle", 0)
    assert not any((r.get("push") or {}).get("kind") == "stir" for r in plain)
    assert sum(r["is_success"] for r in plain) < summary["successes"]
