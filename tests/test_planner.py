"""Grasp planning from an estimated pose."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.sim.panda import PANDA
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.jaw_grasps import _GRASPS, jaw_grasps
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import GraspCandidates, GraspPlanner, PlannerConfig

from planning_helpers import plan_instance, planning_scene


@pytest.fixture
def planner_scene(binpick_scene):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True)
    return scene, GraspPlanner(
        planning_scene(scene, True), ArmIK(PANDA.ready), PlannerConfig(mode="privileged")
    )


def test_plan_opens_the_fingers_to_the_grasp_and_keeps_clear(planner_scene):
    scene, planner = planner_scene
    planned = [plan_instance(planner, scene, i) for i in (1, 2, 3)]
    grasps = [p.grasp for p in planned if p.grasp is not None]
    assert grasps, [p.detail for p in planned]
    for grasp in grasps:
        assert grasp.opening == pytest.approx(min(0.08, grasp.width + 2 * planner.config.finger_margin))
        assert -grasp.approach[2] >= np.cos(np.radians(planner.config.approach_cone_deg)) - 1e-9
        assert grasp.clearance >= planner.config.min_clearance
    # the same grasp pushed 3 cm down puts the fingertips into the floor
    sunk = grasps[0].T_world_tcp.copy()
    sunk[2, 3] -= 0.03
    floor = [planner.planning.model.geom("bin_floor").id]
    assert planner.clearance(sunk, floor, 0.03, grasps[0].opening) < 0


def test_an_object_with_no_grasps_is_refused_with_a_reason(planner_scene, box_file):
    from binpick.objects import load_mesh_file

    scene, planner = planner_scene
    too_wide = load_mesh_file(box_file((150, 150, 150)), units="mm")
    result = plan_instance(planner, scene, 1, model=too_wide)
    assert result.grasp is None and result.reason == Reason.NO_REACHABLE_GRASP
    assert "no grasp the hand can make" in result.detail


def test_candidates_are_typed_and_aligned(planner_scene):
    scene, planner = planner_scene
    found = planner.candidates(scene.object_pose(1), scene.object_models[0])
    assert isinstance(found, GraspCandidates) and len(found) > 0
    assert found.poses.shape == (len(found), 4, 4)
    for column in (found.quality, found.widths, found.index, found.turned):
        assert len(column) == len(found)


def test_pregrasp_distance_of_the_config_sets_the_proxy_sweep_and_the_grasp(binpick_scene):
    scene = binpick_scene(seed=5, objects=3, pickable_only=True)
    planning = planning_scene(scene, True)
    planner = GraspPlanner(
        planning, ArmIK(PANDA.ready), PlannerConfig(pregrasp_distance=0.06, mode="privileged")
    )
    palm = planning.model.geom(PANDA.proxy_geoms[2]).id
    default_half_z = 0.5 * (PANDA.hand.palm_size[2] + PANDA.pregrasp_distance)
    assert planning.model.geom_size[palm][2] == pytest.approx(default_half_z - 0.02)
    grasp = next(p.grasp for i in (1, 2, 3) if (p := plan_instance(planner, scene, i)).ok)
    assert grasp.pregrasp_distance == 0.06
    offset = grasp.T_world_tcp[:3, 3] - grasp.T_world_pregrasp[:3, 3]
    np.testing.assert_allclose(offset, grasp.approach * 0.06, atol=1e-12)


def test_the_arm_must_clear_the_tote_not_only_the_hand(binpick_scene):
    from binpick.sim.config import BinConfig

    scene = binpick_scene(seed=6, objects=5, pickable_only=True, bin=BinConfig.preset("tote"))
    ik = ArmIK(PANDA.ready)
    planner = GraspPlanner(planning_scene(scene, True), ik, PlannerConfig(mode="privileged"))
    state = scene.data.qpos.copy()
    assert planner.arm_clear(PANDA.ready)
    # a configuration an earlier planner chose for a grasp by the tote's +y wall: the hand cleared it,
    # the forearm (link5) leaned on the wall and stopped the arm 21 mm short
    assert not planner.arm_clear(np.array([-1.89, -1.27, 1.88, -2.08, 1.47, 1.99, 1.55]))
    np.testing.assert_array_equal(scene.data.qpos, state)  # the check leaves the scene as it was
    grasps = [plan_instance(planner, scene, i).grasp for i in range(1, 6)]
    grasps = [g for g in grasps if g is not None]
    assert grasps
    # (in this bin, a planner that checked only the hand chose 4 grasps, all 4 with the arm on the tote)
    for grasp in grasps:  # every planned grasp has the arm clear where the way in puts it
        checked: list[np.ndarray] = []

        def record(q: np.ndarray, checked: list = checked) -> bool:
            checked.append(q)
            return True

        q = planner.arm.way_in(grasp.T_world_pregrasp, grasp.T_world_tcp, record)
        assert q is not None and len(checked) == 2  # the pre-grasp and the grasp
        assert all(planner.arm_clear(q) for q in checked)


def test_a_grasp_that_failed_is_not_chosen_again_where_the_part_moved(planner_scene):
    """The grasp memory avoids a failed grasp by the model's annotation, not only by pose: a miss
    nudges the part, and the same contacts come back centimetres away from where they failed."""
    from binpick.tasks.grasping.policy import FailedGrasp, GraspMemory

    scene, planner = planner_scene
    model = scene.object_models[0]
    first = plan_instance(planner, scene, 1).grasp
    assert first is not None
    far_away = first.T_world_tcp.copy()
    far_away[:3, 3] += [0.0, 0.0, 0.5]  # no candidate is near this pose: only the index can match
    memory = GraspMemory()
    mask = np.zeros((60, 80), bool)
    mask[:30] = True
    memory.record(mask, FailedGrasp(far_away, first.index, model.name))
    again = plan_instance(planner, scene, 1, avoid=memory.avoid(mask)).grasp
    assert again is not None and again.index != first.index
    # another segment, or the same annotation index on another model, is not affected
    assert memory.avoid(~mask) == []
    other = [FailedGrasp(far_away, first.index, "another_model")]
    assert plan_instance(planner, scene, 1, avoid=other).grasp.index == first.index
    # every annotation failed already: refused, and the detail says why
    every = [FailedGrasp(far_away, i, model.name) for i in range(len(jaw_grasps(model)))]
    refused = plan_instance(planner, scene, 1, avoid=every)
    assert refused.grasp is None and "all like ones that already failed here" in refused.detail


def test_a_grasp_needs_surface_toward_the_palm(planner_scene):
    """A grasp whose contacts lie within `min_slide` of an edge toward the palm is not made: the pads
    squeeze the edge and ride over it (a standing mug's rim, 2 mm below its top: `missed`)."""
    import copy
    import dataclasses

    scene, planner = planner_scene
    model, T = scene.object_models[0], scene.object_pose(1)
    found = planner.candidates(T, model)
    grasps = jaw_grasps(model)
    under_pads = np.maximum(grasps.slides, grasps.bulges)[found.index]
    assert np.all(under_pads[~found.turned] >= planner.config.min_slide)
    on_edges = copy.copy(model)  # the same grasps, every one on an edge
    none = np.zeros(len(grasps))
    _GRASPS[on_edges] = dataclasses.replace(grasps, slides=none, bulges=none)
    unturned = GraspPlanner(
        planner.planning, planner.ik, PlannerConfig(mode="privileged", min_turn_deg=180.0)
    )
    assert plan_instance(unturned, scene, 1).ok
    result = plan_instance(
        unturned, scene, 1, model=on_edges
    )  # (a turned grasp's slide is measured again on the mesh)
    assert result.reason == Reason.NO_REACHABLE_GRASP and "edge" in result.detail


def test_the_hand_stays_out_of_the_target_itself(planner_scene):
    """The hand is checked against the identified model's collision parts where the estimate puts it in
    the planning scene (the CAD model's convex decomposition fills concavities an annotation reaches
    into, e.g. a mug's inside)."""
    scene, planner = planner_scene
    for i in (1, 2, 3):
        T, model = scene.object_pose(i), scene.object_models[i - 1]
        own = planner.planning.place_target(model, T)
        inside = T.copy()  # the hand 6 cm below the part's centre, pointing down: the palm in the part
        inside[:3, :3] = np.diag([1.0, -1.0, -1.0])
        inside[2, 3] -= 0.06
        assert planner.clearance(inside, [], 0.05, target=own) < 0
        assert planner.clearance(inside, [], 0.05) == 0.05  # not an obstacle otherwise
        grasp = plan_instance(planner, scene, i).grasp
        if grasp is not None:
            own = planner.planning.place_target(model, T)
            assert planner.clearance(grasp.T_world_tcp, [], 0.05, grasp.opening, target=own) >= 0
