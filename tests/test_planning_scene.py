"""The robot's planning scene: its own model of the workcell, the tool's proxy and the identified CAD model
at the estimate; the planners reach nothing else."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from binpick.sim.panda import PANDA, hand_boxes
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.planner import GraspPlanner
from binpick.tasks.grasping.planning_scene import PARKED, PlanningScene
from binpick.tasks.grasping.privileged import sync_ground_truth

from planning_helpers import planning_scene, true_poses

ROOT = Path(__file__).resolve().parents[1]
# Every module a planner runs: none may import the simulation or name its ground truth.
PLANNING_MODULES = ("planner", "suction_planner", "push", "push_sim", "search", "planning_scene", "sensed")
GROUND_TRUTH_NAMES = {"instance_id", "in_play", "object_pose", "BinScene", "instances", "object_models"}


@pytest.mark.parametrize("name", PLANNING_MODULES)
def test_no_planning_module_imports_the_simulation_or_names_its_truth(name):
    tree = ast.parse((ROOT / "tasks" / "grasping" / f"{name}.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.module not in ("binpick.sim.scene", "binpick.tasks.grasping.privileged"), node.module
        if isinstance(node, ast.Name | ast.Attribute | ast.arg):
            named = getattr(node, "id", None) or getattr(node, "attr", None) or getattr(node, "arg", None)
            assert named not in GROUND_TRUTH_NAMES, f"{name}.py line {node.lineno} names '{named}'"


def test_the_proxy_geoms_are_the_hand_boxes_in_order(clean_scene):
    planning = planning_scene(clean_scene)
    boxes = hand_boxes(PANDA.hand, sweep=PANDA.pregrasp_distance)
    for name, (lo, hi) in zip(PANDA.proxy_geoms, boxes, strict=True):
        geom = planning.model.geom(name)
        assert geom.contype == 0 and geom.conaffinity == 0  # queries only, never a contact
        np.testing.assert_allclose(planning.model.geom_size[geom.id], (hi - lo) / 2, atol=1e-12)


def test_the_target_is_the_identified_model_at_its_estimate_and_only_it(clean_scene):
    models = clean_scene.object_models
    planning = PlanningScene(clean_scene.config, models[:2])
    first, second = models[0], models[1]
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.02, 0.05]
    geoms = planning.place_target(first, T)
    assert len(geoms) == len(first.collision_parts)
    body = int(planning.model.geom_bodyid[geoms[0]])
    np.testing.assert_allclose(planning.data.xpos[body], T[:3, 3])
    others = planning.place_target(second, T)  # another identity: the first one leaves
    np.testing.assert_allclose(planning.data.xpos[body], PARKED)
    assert len(others) == len(second.collision_parts) and not set(others) & set(geoms)
    # a model outside the catalogue joins it when first placed; the workcell's geoms keep their ids
    static = list(planning.static_geoms)
    third = planning.place_target(models[2], T)
    assert planning.static_geoms == static and len(third) == len(models[2].collision_parts)


def test_the_planner_checks_the_hand_against_the_identified_model_not_the_true_one(clean_scene, clean_obs):
    """A segment identified as the wrong model is planned against that model's shape: the planning scene
    never holds the object the segment really covers."""
    scene = clean_scene
    planning = planning_scene(scene)
    planner = GraspPlanner(planning, ArmIK(PANDA.ready))
    placed = []
    place = planning.place_target
    planning.place_target = lambda model, T: placed.append(model.name) or place(model, T)
    wrong = next(m for m in scene.object_models if m.name != scene.object_models[0].name)
    planner.plan(scene.object_pose(1), wrong, clean_obs.observation, clean_obs.truth.mask == 1)
    assert placed == [wrong.name]


def test_the_privileged_scene_knows_the_other_objects_only_once_synced(clean_scene):
    scene = clean_scene
    planning = planning_scene(scene, privileged=True)
    assert planning.ground_truth and not planning_scene(scene).ground_truth
    centre = np.array([*scene.config.bin.center_xy, scene.config.bin.floor_z])
    assert planning.known_near(centre, 1.0) == []  # nothing placed before the sync
    sync_ground_truth(planning, true_poses(scene), target_instance=1)
    known = planning.known_near(centre, 1.0)
    expected = sum(len(m.collision_parts) for m in scene.object_models[1:])
    assert len(known) == expected  # every object but the target
    with pytest.raises(ValueError, match="poses for"):
        planning.place_known([None])
