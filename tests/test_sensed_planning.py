"""Planning from what the camera sees: the sensed obstacle model, the planner modes, bad input."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from binpick.sim.panda import PANDA
from binpick.tasks.errors import PlanningInputError, SettingsError
from binpick.tasks.grasping.ik import ArmIK
from binpick.tasks.grasping.outcome import Reason
from binpick.tasks.grasping.planner import GraspPlanner, PlannerConfig
from binpick.tasks.grasping.sensed import SensedObstacles, covers_part, world_points

from planning_helpers import planning_scene, true_poses


@pytest.fixture(scope="module")
def bin_scene():
    from binpick.sim import BinScene, SceneConfig

    scene = BinScene(SceneConfig(num_objects=4, split="test", pickable_only=True), seed=0)
    yield scene, scene.capture(noise=True, visibility=False)
    scene.close()


def _inside_point(scene, instance: int) -> np.ndarray:
    """A point just below the top of an object: inside it (so inside the sensed occupied space)."""
    model = scene.object_models[instance - 1]
    T = scene.object_pose(instance)
    vertices = model.vertices @ T[:3, :3].T + T[:3, 3]
    top = vertices[np.argmax(vertices[:, 2])]
    centre = T[:3, 3]
    return centre + 0.6 * (top - centre)


def test_the_height_map_sees_the_other_objects_but_not_the_target(bin_scene):
    scene, capture = bin_scene
    target = 1
    sensed = SensedObstacles.build(
        capture.observation,
        capture.mask == target,
        scene.object_models[0],
        scene.object_pose(target),
        scene.config.bin,
    )
    assert sensed.points > 1000
    for other in (2, 3, 4):
        if (capture.mask == other).sum() > 200:  # well visible: its inside is occupied
            assert sensed.clearance(_inside_point(scene, other)[None])[0] <= 0
    # the target's own space is free: it is the estimate's business, not an obstacle
    assert sensed.clearance(_inside_point(scene, target)[None])[0] > 0
    # far above the bin: free and beyond the grid
    assert np.isinf(sensed.clearance(np.array([[0.5, 0.0, 1.0]]))[0])


def test_a_segment_over_the_bare_floor_or_the_table_covers_no_part(bin_scene):
    """The learned segmenter's false detections over the workcell are left out of a frame's detections:
    every visible object's own mask rises from the bin; the bare floor and the table beside the bin do
    not (all from the depth image and the known bin, no ground truth)."""
    scene, capture = bin_scene
    obs, bin_config = capture.observation, scene.config.bin
    for instance in (1, 2, 3, 4):
        if (capture.mask == instance).sum() > 200:
            assert covers_part(obs, capture.mask == instance, bin_config)
    everything = np.ones(capture.mask.shape, dtype=bool)
    xyz = world_points(obs, everything).reshape(*capture.mask.shape, 3)
    offset = np.abs(xyz[..., :2] - np.array(bin_config.center_xy))
    half = np.array(bin_config.inner_size[:2]) / 2
    background = (capture.mask == 0) & (np.asarray(obs.depth) > 0)
    floor = background & np.all(offset < half - 0.02, axis=-1)
    table = background & np.any(offset > half + 0.03, axis=-1)
    rows, cols = np.nonzero(floor)
    patch = floor & (np.abs(np.arange(floor.shape[0])[:, None] - rows[0]) < 6)
    patch &= np.abs(np.arange(floor.shape[1])[None, :] - cols[0]) < 6
    assert patch.sum() > 20 and table.sum() > 20
    assert not covers_part(obs, patch, bin_config)
    assert not covers_part(obs, table, bin_config)
    assert not covers_part(obs, np.zeros_like(everything), bin_config)


def test_the_space_below_an_observed_surface_counts_as_occupied(bin_scene):
    scene, capture = bin_scene
    sensed = SensedObstacles.build(
        capture.observation, capture.mask == 1, scene.object_models[0], scene.object_pose(1), scene.config.bin
    )
    i, j = np.unravel_index(np.argmax(sensed.heights), sensed.heights.shape)
    top = sensed.heights[i, j]
    xy = sensed.origin[:2] + (np.array([i, j]) + 1) * sensed.cell  # grid is padded by one voxel
    below = np.array([[xy[0], xy[1], scene.config.bin.floor_z + 0.5 * (top - scene.config.bin.floor_z)]])
    assert sensed.clearance(below)[0] <= 0


def test_both_modes_plan_and_neither_planner_reads_the_simulation(bin_scene, monkeypatch):
    """The planners query only the planning scene: with every attribute of the physics scene (its model,
    data, `in_play`, true poses) made to fail while they plan, both modes still plan; the privileged
    mode learns the other objects' poses only from `sync_ground_truth`, before it plans."""
    from binpick.sim.scene import BinScene
    from binpick.tasks.grasping.privileged import sync_ground_truth

    scene, capture = bin_scene
    ik = ArmIK(PANDA.ready)
    privileged = GraspPlanner(planning_scene(scene, True), ik, PlannerConfig(mode="privileged"))
    sensed = GraspPlanner(planning_scene(scene), ik)
    assert sensed.config.mode == "sensed"
    planned = {"sensed": 0, "privileged": 0}

    def read(self, name):
        pytest.fail(f"a planner read the simulation: BinScene.{name}")

    poses = true_poses(scene)
    for i in (1, 2, 3, 4):
        model, pose, mask = scene.object_models[i - 1], scene.object_pose(i), capture.mask == i
        sync_ground_truth(privileged.planning, poses, i)
        monkeypatch.setattr(BinScene, "__getattribute__", read)
        planned["privileged"] += privileged.plan(pose, model).ok
        planned["sensed"] += sensed.plan(pose, model, capture.observation, mask).ok
        monkeypatch.undo()
    assert planned["sensed"] >= 2 and planned["privileged"] >= 2


def test_bad_observations_give_a_named_outcome_or_a_clear_error(bin_scene):
    scene, capture = bin_scene
    planner = GraspPlanner(planning_scene(scene), ArmIK(PANDA.ready))
    model, pose, mask = scene.object_models[0], scene.object_pose(1), capture.mask == 1
    obs = capture.observation
    for depth, expected in (
        (np.zeros_like(obs.depth), "no valid reading"),
        (np.full_like(obs.depth, np.nan), "no valid reading"),
        (np.where(mask, 0.0, obs.depth).astype(np.float32), "mask holds no valid depth"),
    ):
        result = planner.plan(pose, model, dataclasses.replace(obs, depth=depth), mask)
        assert result.reason == Reason.NO_REACHABLE_GRASP and expected in result.detail
    noisy = obs.depth.copy()
    noisy[::7, ::5] = np.nan  # NaN readings are ignored, not propagated
    assert planner.plan(pose, model, dataclasses.replace(obs, depth=noisy), mask).reason in (
        None,
        Reason.NO_REACHABLE_GRASP,
    )
    sheared = obs.T_world_cam.copy()
    sheared[:3, :3] *= 1.1
    with pytest.raises(PlanningInputError, match="not a rigid transform"):
        planner.plan(pose, model, dataclasses.replace(obs, T_world_cam=sheared), mask)
    with pytest.raises(PlanningInputError, match="needs the observation"):
        planner.plan(pose, model)
    with pytest.raises(ValueError, match="unknown planner mode"):
        PlannerConfig(mode="psychic")


def test_the_environment_and_campaigns_record_the_planner(tmp_path):
    env = gym.make("binpick/BinPick-v0", num_objects=2, estimator="oracle", max_attempts=1)
    _, info = env.reset(seed=1)
    assert info["planner"] == "sensed" and info["uses_ground_truth"]
    _, info = env.reset(seed=1, options={"planner": "privileged"})
    assert info["planner"] == "privileged"
    assert env.step(0)[-1]["planner"] == "privileged"
    env.close()
    with pytest.raises(ValueError, match="unknown planner"):
        gym.make("binpick/BinPick-v0", planner="psychic")

    from binpick.tasks.campaign import CampaignConfig, run_campaign

    with pytest.raises(SettingsError, match="unknown planner"):
        CampaignConfig.of(estimators=("oracle",), planner="psychic")
    config = CampaignConfig.of(
        estimators=("oracle", "ppf"), episodes=1, objects=2, max_attempts=2, planner="privileged"
    )
    result = run_campaign(config, tmp_path, workers=1, progress=False)
    assert result.summary["planner"] == "privileged" and result.summary["config"]["planner"] == "privileged"
    assert result.summary["estimators"]["oracle"]["uses_ground_truth"]
    assert not result.summary["estimators"]["ppf"]["uses_ground_truth"]
    for name in ("summary.md", "report.html"):
        text = (tmp_path / name).read_text()
        assert "Planner: privileged (ground truth" in text and "(ground truth)" in text


def test_the_walls_the_camera_sees_are_the_known_workcell_not_obstacles(bin_scene):
    """Depth noise puts about half the points seen on a wall's inner face just inside the bin; they are
    the wall (which the planner checks exactly), not a phantom obstacle as high as the rim standing
    inside it, which kept the hand from every part lying along a wall."""
    scene, capture = bin_scene
    sensed = SensedObstacles.build(
        capture.observation, capture.mask == 1, scene.object_models[0], scene.object_pose(1), scene.config.bin
    )
    bin_config = scene.config.bin
    half = np.array(bin_config.inner_size[:2]) / 2
    centre = np.array(bin_config.center_xy)
    z = bin_config.floor_z + bin_config.inner_size[2] / 2
    points = []
    for s in np.linspace(-0.9, 0.9, 40):  # 6 mm inside each wall, halfway up
        points += [[centre[0] + s * half[0], centre[1] + sign * (half[1] - 0.006), z] for sign in (-1, 1)] + [
            [centre[0] + sign * (half[0] - 0.006), centre[1] + s * half[1], z] for sign in (-1, 1)
        ]
    points = np.array(points)
    objects = [
        scene.object_models[i - 1].vertices @ scene.object_pose(i)[:3, :3].T + scene.object_pose(i)[:3, 3]
        for i in range(1, 5)
    ]
    far = [p for p in points if all(np.linalg.norm(v[:, :2] - p[:2], axis=1).min() > 0.03 for v in objects)]
    assert len(far) > 100
    assert (sensed.clearance(np.array(far)) > 0.005).all()


def test_covered_is_the_share_of_the_parts_top_under_something_lying_on_it(box_file):
    """SensedObstacles.covered: another part's surface a little above half the box's top covers half
    of it; the floor covers nothing, nor does something far above (a wall's rim, the hand)."""
    from binpick.objects import load_mesh_file

    model = load_mesh_file(box_file((100.0, 60.0, 30.0)), units="mm")
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.025]  # resting on a floor at z = 0.01: top at 0.04
    cell = 0.004
    shape = (60, 40)
    origin = np.array([0.5 - 30 * cell - cell / 2, -20 * cell - cell / 2, 0.0])
    lo_x = origin[0] + cell / 2

    def sensed(heights: np.ndarray) -> SensedObstacles:
        return SensedObstacles(np.zeros((1, 1, 1)), origin, cell, heights, 0)

    floor = np.full(shape, 0.01)
    assert sensed(floor).covered(model, T) == 0.0
    lying_on = floor.copy()
    lying_on[: round((0.5 - lo_x) / cell), :] = 0.04 + 0.02  # over the half with x < 0.5
    assert sensed(lying_on).covered(model, T) == pytest.approx(0.5, abs=0.08)
    far_above = floor.copy()
    far_above[:, :] = 0.04 + 0.2
    assert sensed(far_above).covered(model, T) == 0.0
