"""The suction cup: the seal model on hand-made surfaces, the hold limits, the tool in the scene, and a
pick in the tote from the estimated pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from binpick.sim.panda import SUCTION
from binpick.tasks.grasping.suction_grasps import (
    CupLoad,
    hold_margin,
    load_on_cup,
    raycaster,
    seals,
    worst_margins,
)

from planning_helpers import planning_scene

DOWN = np.array([0.0, 0.0, -1.0])


def _solid_model(mesh: trimesh.Trimesh, name: str):
    """A one-colour ObjectModel of a hand-made mesh."""
    from binpick.objects.mesh_io import model_from_part
    from binpick.objects.texture import TexturedPart, solid_texture, uniform_uvs

    faces = np.asarray(mesh.faces)
    part = TexturedPart(
        np.asarray(mesh.vertices), faces, uniform_uvs(len(faces)), solid_texture([0.6, 0.4, 0.3])
    )
    return model_from_part(part, name=name, source="test")


def _seal(mesh: trimesh.Trimesh, point, approach=DOWN):
    return seals(raycaster(mesh.vertices, mesh.faces), np.array([point]), np.array([approach]))[0]


def test_a_plane_seals_and_a_tilt_within_the_bellows_travel_too():
    slab = trimesh.creation.box(extents=(0.2, 0.2, 0.05))
    flat = _seal(slab, [0.0, 0.0, 0.025])
    assert flat.ok and flat.quality == pytest.approx(1.0)
    limit = np.degrees(np.arctan(SUCTION.compliance / (2 * SUCTION.cup_radius)))
    for angle, ok in ((limit - 3, True), (limit + 3, False)):
        tilted = np.array([np.sin(np.radians(angle)), 0.0, -np.cos(np.radians(angle))])
        assert _seal(slab, [0.0, 0.0, 0.025], tilted).ok is ok, angle


def test_a_sphere_smaller_than_the_cup_does_not_seal_a_large_one_does():
    small = trimesh.creation.icosphere(3, radius=SUCTION.cup_radius * 0.7)
    result = _seal(small, [0.0, 0.0, small.bounds[1, 2]])
    assert not result.ok and "lip points fall off the part" in result.reason
    large = trimesh.creation.icosphere(4, radius=0.25)
    assert _seal(large, [0.0, 0.0, large.bounds[1, 2]]).ok


def test_an_edge_and_a_narrow_rib_do_not_seal():
    slab = trimesh.creation.box(extents=(0.2, 0.2, 0.05))
    on_edge = _seal(slab, [0.1 - SUCTION.cup_radius / 3, 0.0, 0.025])
    assert not on_edge.ok and "fall off the part" in on_edge.reason
    step = trimesh.util.concatenate(
        [
            trimesh.creation.box(extents=(0.2, 0.2, 0.05)),
            trimesh.creation.box(
                extents=(0.1, 0.2, 0.02),
                transform=trimesh.transformations.translation_matrix([0.05, 0, 0.035]),
            ),
        ]
    )
    at_step = _seal(step, [0.0, 0.0, 0.045])  # half the lip on the raised block, half 20 mm lower
    assert not at_step.ok and "not flat enough" in at_step.reason
    rib = trimesh.creation.box(extents=(SUCTION.cup_radius, 0.2, 0.05))  # narrower than the cup
    assert not _seal(rib, [0.0, 0.0, 0.025]).ok


def _hanging(mass: float, lever: float, tilt_deg: float = 0.0) -> float:
    """hold_margin of a part hanging at rest from a cup tilted by tilt_deg, its centre of mass `lever`
    beside the lip."""
    tilt = np.radians(tilt_deg)
    axis = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    return hold_margin(load_on_cup(mass, [lever, 0.0, -0.02], axis))[0]


def test_the_vacuum_holds_light_parts_near_their_centre_not_heavy_or_far_ones():
    assert _hanging(0.1, 0.0) > 10
    assert _hanging(5.0, 0.0) < 1  # 5 kg is more than the 22 mm cup pulls
    assert _hanging(0.5, 0.0) > _hanging(0.5, 0.08)  # the weight's moment about the lip
    assert _hanging(0.5, 0.08) < 1
    assert _hanging(0.5, 0.0, tilt_deg=40) < _hanging(0.5, 0.0)  # a tilted cup carries shear


def test_the_margin_is_where_each_limit_is_reached():
    """hold_margin's factor k is where k x the load meets a limit: the execution drops there."""
    load = load_on_cup(0.4, [0.03, 0.0, -0.05], [0.2, 0.0, -0.98], [0.0, 0.0, 2.0])
    k, binding = hold_margin(load)
    scaled = CupLoad(load.pull * k, load.shear * k, load.moment * k)
    left = SUCTION.vacuum_force - scaled.pull
    limits = {
        "pull": SUCTION.vacuum_force,
        "shear": SUCTION.friction * left,
        "moment": SUCTION.cup_radius * left,
    }
    assert getattr(scaled, binding) == pytest.approx(limits[binding])
    for what in limits:
        assert getattr(scaled, what) <= limits[what] * (1 + 1e-9)


def test_the_planners_load_case_is_the_worst_of_its_accelerations():
    offset, axis = np.array([0.02, 0.01, -0.04]), np.array([0.0, 0.0, -1.0])
    worst = worst_margins(0.3, offset[None], axis[None])[0]
    directions = [(0, 0, 0), (0, 0, 1)] + [(np.cos(a), np.sin(a), 0) for a in np.arange(8) * np.pi / 4]
    one_by_one = [hold_margin(load_on_cup(0.3, offset, axis, 2.0 * np.array(d)))[0] for d in directions]
    assert worst == pytest.approx(min(one_by_one))
    assert worst < hold_margin(load_on_cup(0.3, offset, axis))[0]  # at rest it holds more
    assert worst_margins(0.3, offset[None], axis[None], acceleration=0.0)[0] == pytest.approx(
        hold_margin(load_on_cup(0.3, offset, axis))[0]
    )


def test_the_suction_scene_has_the_tool_and_inactive_welds(binpick_scene):
    import mujoco

    from binpick.sim.builder import SUCTION_CUP_BODY, SUCTION_WELD_PREFIX
    from binpick.sim.config import BinConfig
    from binpick.sim.panda import PANDA

    scene = binpick_scene(seed=2, objects=2, bin=BinConfig.preset("tote"), gripper="suction")
    model, data = scene.model, scene.data
    cup = model.body(SUCTION_CUP_BODY).id
    hand = model.body("hand").id
    tcp = data.site_xpos[model.site(PANDA.tcp_site).id]
    along = data.xmat[hand].reshape(3, 3)[:, 2] @ (tcp - data.xpos[hand])
    assert along == pytest.approx(SUCTION.tcp_offset, abs=1e-6)
    assert model.body_parentid[cup] == hand
    for finger in PANDA.finger_bodies:  # the fingers keep their joints but lose their geometry
        assert not np.any(model.geom_bodyid == model.body(finger).id)
    welds = [e for e in range(model.neq) if model.equality(e).name.startswith(SUCTION_WELD_PREFIX)]
    assert len(welds) == 2 and not any(data.eq_active[w] for w in welds)
    assert all(model.eq_type[w] == mujoco.mjtEq.mjEQ_WELD for w in welds)


def test_a_flat_top_part_without_flat_patch_gives_no_reachable_grasp_with_the_reason(binpick_scene):
    """A part with no patch the cup seals on is refused by the planner, with a detail that says so."""
    from binpick.sim.config import BinConfig
    from binpick.sim.panda import PANDA
    from binpick.tasks.grasping.ik import ArmIK
    from binpick.tasks.grasping.planner import PlannerConfig
    from binpick.tasks.grasping.suction_planner import SuctionPlanner

    model = _solid_model(trimesh.creation.icosphere(3, radius=0.012), "test_marble")
    scene = binpick_scene(seed=2, objects=1, bin=BinConfig.preset("tote"), gripper="suction")
    planner = SuctionPlanner(
        planning_scene(scene, True), ArmIK(PANDA.ready, gripper="suction"), PlannerConfig(mode="privileged")
    )
    pose = np.eye(4)
    pose[:3, 3] = [0.5, 0.0, 0.03]
    result = planner.plan(pose, model)
    assert not result.ok and str(result.reason) == "no_reachable_grasp"
    assert "no flat patch the 22 mm cup seals on" in result.detail


def test_suction_picks_from_the_tote_with_the_estimated_pose(tmp_path):
    """End to end in the tote: PPF's estimate from the camera, the suction planner on the sensed depth, the
    seal model and the vacuum. The masks are the renderer's (`gt`): the segmenter is trained on tray bins
    only and finds half the objects in the tote (AP50 0.51), which would measure it, not the suction."""
    from binpick.tasks.testing import assert_pick_rate

    summary = assert_pick_rate(
        "ppf",
        min_rate=0.5,
        episodes=1,
        objects=4,
        seed=72000,
        bin="tote",
        gripper="suction",
        segmenter="gt",
        out=tmp_path,
    )
    assert summary["attempts"] >= 1
    rows = (tmp_path / "episodes.jsonl").read_text()
    assert '"gripper": "suction"' in (tmp_path / "config.json").read_text() and "success" in rows


def test_the_eef_environment_drives_the_suction_tool():
    import gymnasium as gym

    env = gym.make("binpick/BinPickEEF-v0", gripper="suction", bin="tote", num_objects=2)
    try:
        obs, _ = env.reset(seed=0)
        obs, _reward, _terminated, _truncated, info = env.step(
            np.array([0, 0, -1, 0, 0, 0, -1.0], dtype=np.float32)
        )
        assert obs["finger_gap"][0] == 0.0 and info["held"] == [] and not info["sim_unstable"]
        with pytest.raises(ValueError, match="unknown gripper 'magnet'"):
            gym.make("binpick/BinPickEEF-v0", gripper="magnet")
        with pytest.raises(ValueError, match="drives one tool"):
            gym.make("binpick/BinPickEEF-v0", gripper="parallel+suction")
    finally:
        env.close()


def test_grasps_a_wider_lip_seals_on_too_are_marked_robust():
    """A patch whose lip just fits a face seals, but a millimetre off it the lip falls on the next face:
    such grasps are kept (a small face has no other) and marked not robust; planners try robust ones
    first (`SuctionPlannerConfig.robust_weight`)."""
    from binpick.tasks.grasping.suction_grasps import SEAL_MARGIN, sample_suction_grasps

    model = _solid_model(trimesh.creation.box(extents=(0.1, 0.06, 0.04)), "test_brick")
    found = sample_suction_grasps(model, np.random.default_rng(0))
    on_top = found.approaches[:, 2] < -0.99
    top = found.points[on_top]
    to_edge = np.min(np.abs(np.abs(top[:, :2]) - [0.05, 0.03]), axis=1)  # to the top face's nearest edge
    robust = found.robust[on_top]
    assert robust.any() and not robust.all()
    assert np.all(to_edge[robust] >= SUCTION.cup_radius + SEAL_MARGIN - 1e-3)
    assert np.all(to_edge[~robust] < SUCTION.cup_radius + SEAL_MARGIN + 1e-3)
    assert np.all(to_edge >= SUCTION.cup_radius - 1e-3)  # every kept grasp seals with the real lip


def test_after_a_drop_the_next_suction_grasp_on_the_part_must_hold_more():
    from binpick.tasks.grasping.policy import FailedGrasp
    from binpick.tasks.grasping.suction_planner import DROP_MARGIN_STEP, required_margin

    assert required_margin([], "carton") == SUCTION.safety_factor
    dropped = FailedGrasp(np.eye(4), 3, "carton", dropped_at=2.0)
    missed = FailedGrasp(np.eye(4), 4, "carton")
    assert required_margin([dropped, missed], "carton") == pytest.approx(2.0 * DROP_MARGIN_STEP)
    assert required_margin([dropped], "bottle") == SUCTION.safety_factor  # another part's drop


def test_a_part_the_planner_holds_with_margin_is_lifted_with_that_margin():
    """One model of a hold: the lowest hold margin the execution's drop test sees while the 10 mm cup
    lifts a part with the true pose is no less than the planner's (its load case is the lift's worst
    acceleration). The arm's joint targets ramp over each control tick (`motion.step_arm`); when they
    jumped once a tick, the jolts took this bin's second t_block from a planned x1.66 to x0.72: dropped."""
    from binpick.tasks.cell import PickCell, create_estimator
    from binpick.tasks.settings import PickSettings

    settings = PickSettings(
        catalogue=str(
            Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts" / "catalogue.toml"
        ),
        object_names=("t_block", "t_block", "t_block", "hex_spacer", "flange"),
        objects=5,
        bin="tray",
        gripper="suction10",
        segmenter="gt",
    )
    cell = PickCell()
    try:
        cell.reset(settings, 700, create_estimator("oracle"), cell.segmenter("gt"))
        for _ in range(2):
            report = cell.act(0).report
            assert report.reason == "success", report.detail
            planned = report.grasp["hold_margin"]
            assert report.hold_margin >= planned, (report.hold_margin, planned)
    finally:
        cell.close()
