"""Pushing a part no grasp reaches: the plan from the estimate and the camera, the motion, the counts."""

from __future__ import annotations

import numpy as np
import pytest

from sim.panda import PANDA
from tasks.campaign.summary import summarize_estimator
from tasks.grasping.controller import PickController
from tasks.grasping.ik import ArmIK
from tasks.grasping.outcome import Reason
from tasks.grasping.planner import GraspPlanner
from tasks.grasping.push import PushPlanner


def test_a_planned_push_moves_the_part_where_it_was_planned_to_go(binpick_scene):
    scene = binpick_scene(seed=3, objects=1, pickable_only=True, depth_noise=None)
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(scene, ik)
    capture = scene.capture(visibility=False)
    model, before = scene.object_models[0], scene.object_pose(1)
    plan = PushPlanner(planner).plan(before, model, 1, capture.observation, capture.mask == 1)
    assert plan.ok, plan.detail
    push = plan.push
    d = push.direction
    assert abs(np.linalg.norm(d) - 1) < 1e-9 and d[2] == 0.0
    # the fingers come down behind the part (on the far side from where it goes), near the floor
    points = model.vertices[:, :2] @ before[:2, :2].T + before[:2, 3] - push.T_world_start[:2, 3]
    ahead = np.abs(points @ np.array([-d[1], d[0]])) < PANDA.hand.finger_thickness  # in the hand's way
    assert ahead.any() and (points[ahead] @ d[:2]).min() > PANDA.hand.finger_width / 2
    assert push.T_world_start[2, 3] - PANDA.hand.tip_beyond_tcp < scene.config.bin.floor_z + 0.02
    # the planner only pushes a part somewhere a grasp reaches it
    moved = before.copy()
    moved[:3, 3] += d * push.travel
    assert planner.plan(moved, model, 1, capture.observation, capture.mask == 1).ok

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
