"""Grasp planning from an estimated pose."""

from __future__ import annotations

import numpy as np
import pytest

from sim.builder import READY_QPOS
from tasks.ik import ArmIK
from tasks.planner import GraspPlanner


@pytest.fixture
def planner_scene(binpick_scene):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True)
    return scene, GraspPlanner(scene, ArmIK(READY_QPOS))


def test_plan_opens_the_fingers_to_the_grasp_and_keeps_clear(planner_scene):
    scene, planner = planner_scene
    planned = [planner.plan(scene.object_pose(i), scene.object_models[i - 1], i) for i in (1, 2, 3)]
    grasps = [p.grasp for p in planned if p.grasp is not None]
    assert grasps, [p.reason for p in planned]
    for grasp in grasps:
        assert grasp.opening == pytest.approx(min(0.08, grasp.width + 2 * planner.config.finger_margin))
        assert -grasp.approach[2] >= np.cos(np.radians(planner.config.approach_cone_deg)) - 1e-9
        assert grasp.clearance >= planner.config.min_clearance
    # the same grasp pushed 3 cm down puts the fingertips into the floor
    sunk = grasps[0].T_world_tcp.copy()
    sunk[2, 3] -= 0.03
    floor = [scene.model.geom("bin_floor").id]
    assert planner.clearance(sunk, floor, 0.03, grasps[0].opening) < 0


def test_plan_leaves_the_scene_as_it_was(planner_scene):
    scene, planner = planner_scene
    qpos = scene.data.qpos.copy()
    wrong = scene.object_pose(1)
    wrong[:3, 3] += [0.02, 0.0, 0.01]  # an estimate 2 cm off
    planner.plan(wrong, scene.object_models[0], 1)
    np.testing.assert_array_equal(scene.data.qpos, qpos)


def test_an_object_with_no_grasps_is_refused_with_a_reason(planner_scene, box_file):
    from objects import load_mesh_file

    scene, planner = planner_scene
    too_wide = load_mesh_file(box_file((150, 150, 150)), units="mm")
    result = planner.plan(scene.object_pose(1), too_wide, 1)
    assert result.grasp is None and "no grasp the hand can make" in result.reason
