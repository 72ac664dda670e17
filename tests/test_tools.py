"""The ambidextrous cell: both tools on a tool changer, one mounted at a time, the other when only it
reaches a part."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import trimesh

from binpick.sim.panda import PANDA, SUCTION

from planning_helpers import planning_scene


@pytest.fixture(scope="module")
def both_tools_scene():
    from binpick.sim import BinScene, SceneConfig

    scene = BinScene(SceneConfig(num_objects=2, split="test", gripper="parallel+suction"), seed=3)
    yield scene
    scene.close()


def test_the_tool_changer_mounts_one_tool_at_a_time(both_tools_scene):
    from binpick.sim.builder import SUCTION_LIP_GEOM
    from binpick.sim.tools import ToolChanger

    scene = both_tools_scene
    model = scene.model
    lip = model.geom(SUCTION_LIP_GEOM).id
    finger = next(g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("left_finger").id)
    tcp = model.site(PANDA.tcp_site).id
    changer = ToolChanger(model)
    changer.mount("parallel")
    assert model.geom_contype[lip] == 0 and model.geom_rgba[lip][3] == 0.0
    assert model.geom_rgba[finger][3] > 0.0
    assert model.site_pos[tcp][2] == pytest.approx(PANDA.tcp_offset)
    changer.mount("suction")
    assert model.geom_contype[lip] != 0 and model.geom_rgba[finger][3] == 0.0
    assert model.geom_contype[finger] == 0 and model.geom_conaffinity[finger] == 0
    assert model.site_pos[tcp][2] == pytest.approx(SUCTION.tcp_offset)
    with pytest.raises(ValueError, match="unknown tool 'magnet'"):
        changer.mount("magnet")
    changer.mount("parallel")


def test_a_rack_hands_the_controller_the_mounted_tool_and_counts_the_change(both_tools_scene):
    from binpick.tasks.grasping.controller import PickController
    from binpick.tasks.grasping.gripper import ParallelJaw, SuctionCup
    from binpick.tasks.grasping.planner import PlannerConfig
    from binpick.tasks.grasping.tools import TOOL_CHANGE_TIME, ToolRack

    scene = both_tools_scene
    rack = ToolRack(scene, planning_scene(scene), PlannerConfig())
    assert rack.names == ["parallel", "suction"] and rack.mounted == "parallel"
    controller = PickController(scene, rack.current.ik, gripper=rack.current.gripper)
    assert isinstance(controller.gripper, ParallelJaw)
    assert rack.mount("suction", controller) == TOOL_CHANGE_TIME
    assert isinstance(controller.gripper, SuctionCup) and controller.ik is rack.tools["suction"].ik
    assert [tool.name for tool in rack.order()] == ["suction", "parallel"]
    assert rack.mount("suction", controller) == 0.0  # on already
    rack.mount("parallel", controller)


@pytest.mark.e2e
def test_a_part_only_the_cup_takes_gets_a_tool_change(tmp_path):
    """A disc wider than the hand opens, lying flat: the jaw has no grasp, so the cell mounts the
    suction tool (a row's tool and its 4 s tool change), picks it, and keeps the cup on."""
    disc = trimesh.creation.cylinder(radius=0.045, height=0.01, sections=48)
    disc.export(tmp_path / "disc.stl")
    (tmp_path / "catalogue.toml").write_text('[[object]]\nname = "disc"\nmesh = "disc.stl"\nunits = "m"\n')
    env = gym.make(
        "binpick/BinPick-v0",
        catalogue=str(tmp_path / "catalogue.toml"),
        num_objects=1,
        gripper="parallel+suction",
        estimator="oracle",
        segmenter="gt",
    )
    try:
        env.reset(seed=1)
        _, reward, _, _, info = env.step(0)
        assert info["tool"] == "suction" and info["timings"]["tool_change"] == pytest.approx(4.0)
        assert reward == 1.0, info["detail"]
        assert env.unwrapped.cell.pick_attempt.rack.mounted == "suction"
        assert np.isfinite(info["hold_margin"]) and info["hold_margin"] >= 1.0
    finally:
        env.close()


def test_gripper_names_one_tool_or_a_set_of_distinct_ones():
    from binpick.sim.config import check_gripper, gripper_tools
    from binpick.sim.panda import SUCTION, cup_spec, tool_cup

    for good in ("parallel", "suction", "suction10", "parallel+suction", "suction+suction10+suction40"):
        assert check_gripper(good) == good
    for bad in ("magnet", "suction12", "parallel+parallel", "parallel+"):
        with pytest.raises(ValueError, match="unknown gripper"):
            check_gripper(bad)
    assert gripper_tools("parallel+suction") == ("parallel", "suction")
    assert tool_cup("parallel") is None and tool_cup("suction") is SUCTION
    small = tool_cup("suction10")
    assert small == cup_spec(10) and small.cup_radius == pytest.approx(0.005)
    assert small.compliance < SUCTION.compliance and small.vacuum_force < SUCTION.vacuum_force / 4


def test_cups_share_the_lip_and_a_cup_change_is_quicker_than_a_tool_change():
    from binpick.sim import BinScene, SceneConfig
    from binpick.sim.builder import SUCTION_LIP_GEOM
    from binpick.tasks.grasping.controller import PickController
    from binpick.tasks.grasping.planner import PlannerConfig
    from binpick.tasks.grasping.tools import CUP_CHANGE_TIME, ToolRack

    scene = BinScene(SceneConfig(num_objects=1, split="test", gripper="suction+suction10"), seed=2)
    try:
        lip = scene.model.geom(SUCTION_LIP_GEOM).id
        rack = ToolRack(scene, planning_scene(scene), PlannerConfig())
        assert scene.model.geom_size[lip][0] == pytest.approx(0.011)
        controller = PickController(scene, rack.current.ik, gripper=rack.current.gripper)
        assert rack.mount("suction10", controller) == CUP_CHANGE_TIME
        assert scene.model.geom_size[lip][0] == pytest.approx(0.005)
        assert controller.gripper.cup.cup_radius == pytest.approx(0.005)
        assert rack.current.planner.cup.cup_radius == pytest.approx(0.005)
    finally:
        scene.close()
