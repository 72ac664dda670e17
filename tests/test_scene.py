"""Bin scenes: MjSpec world, settled objects, determinism, robot placement."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from binpick.sim import BinConfig, BinScene, RandomizationConfig, SceneConfig, SceneError


def test_world_has_the_robot_bin_and_grasping_solver_settings(clean_scene):
    model = clean_scene.model
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio >= 5
    for body in ("link1", "link4", "hand"):
        assert model.body_gravcomp[model.body(body).id] == 1.0
    assert model.site("tcp").id >= 0
    assert model.nu == 8  # 7 arm position actuators + the hand
    for wall in ("bin_floor", "bin_wall_xpos", "bin_wall_xneg", "bin_wall_ypos", "bin_wall_yneg"):
        assert model.geom(wall).id >= 0


def test_every_object_is_at_rest_inside_the_bin(clean_scene):
    config = clean_scene.config
    half = np.array(config.bin.inner_size[:2]) / 2
    centre = np.array(config.bin.center_xy)
    linear, angular = clean_scene._max_speeds()
    assert linear < config.settle.max_linear_speed and angular < config.settle.max_angular_speed
    for instance, model in zip(clean_scene.instances, clean_scene.object_models, strict=True):
        pose = instance.T_world_obj
        points = model.vertices[::50] @ pose[:3, :3].T + pose[:3, 3]
        assert np.all(np.abs(points[:, :2] - centre) <= half + 0.003), instance.name
        assert points[:, 2].min() >= config.bin.floor_z - 0.003, instance.name
        assert pose[2, 3] <= config.bin.floor_z + config.bin.inner_size[2], instance.name


def test_same_seed_same_scene_and_images():
    config = SceneConfig(num_objects=4, split="test")
    with BinScene(config, seed=11) as a, BinScene(config, seed=11) as b:
        assert [i.name for i in a.instances] == [i.name for i in b.instances]
        for ia, ib in zip(a.instances, b.instances, strict=True):
            np.testing.assert_array_equal(ia.T_world_obj, ib.T_world_obj)
        oa, ob = a.capture(), b.capture()
        np.testing.assert_array_equal(oa.rgb, ob.rgb)
        np.testing.assert_array_equal(oa.depth, ob.depth)  # noise is seeded too
        np.testing.assert_array_equal(oa.mask, ob.mask)
    with BinScene(config, seed=12) as c:
        assert [i.T_world_obj[0, 3] for i in c.instances] != [i.T_world_obj[0, 3] for i in a.instances]


def test_observation_contents(clean_obs, clean_scene):
    obs = clean_obs
    assert obs.rgb.shape == (480, 640, 3) and obs.rgb.dtype == np.uint8
    assert obs.depth.shape == (480, 640) and obs.depth.dtype == np.float32
    assert obs.mask.dtype == np.int32
    assert set(np.unique(obs.mask)) <= {0, *range(1, len(clean_scene.instances) + 1)}
    assert set(obs.ids) == set(np.unique(obs.mask[obs.mask > 0]))
    assert obs.names == {i.instance_id: i.name for i in clean_scene.instances}
    valid = obs.depth[obs.depth > 0]
    assert 0.4 < valid.min() and valid.max() < 0.7
    for instance in clean_scene.instances:
        assert 0.0 <= instance.visib_fract["overhead"] <= 1.0
        if instance.instance_id in obs.ids:
            assert instance.visib_fract["overhead"] > 0


def test_object_count_is_validated():
    with pytest.raises(ValueError, match="between 1 and 30"):
        SceneConfig(num_objects=31)
    with pytest.raises(ValueError, match="between 1 and 30"):
        SceneConfig(num_objects=0)


def test_train_split_scene_with_domain_randomisation():
    config = SceneConfig(num_objects=3, split="train", randomization=RandomizationConfig(), depth_noise=None)
    with BinScene(config, seed=5) as scene, BinScene(replace(config, randomization=None), seed=5) as plain:
        assert all(i.name not in _test_names() for i in scene.instances)
        randomised = scene.capture(visibility=False)
        assert not np.array_equal(randomised.rgb, plain.capture(visibility=False).rgb)
        assert not np.allclose(randomised.T_world_cam, plain.camera_pose())


def _test_names() -> set[str]:
    from binpick.objects import split_names

    return set(split_names("test"))


def test_an_object_that_cannot_stay_in_the_bin_is_named():
    tiny = BinConfig(inner_size=(0.03, 0.03, 0.02))
    config = SceneConfig(object_names=("ketchup",), bin=tiny, with_robot=False)
    config = replace(config, settle=replace(config.settle, max_respawns=1, max_time=1.0))
    with pytest.raises(SceneError, match=r"object 'ketchup' .* could not be placed in the bin"):
        BinScene(config, seed=0)


def test_bin_floor_is_reachable_from_above(clean_scene):
    """IK (mink) reaches a top-down TCP pose over the bin's corners and centre."""
    import mink

    model = clean_scene.model
    config = mink.Configuration(model)
    config.update(clean_scene.data.qpos.copy())
    bin_cfg = clean_scene.config.bin
    half = np.array(bin_cfg.inner_size[:2]) / 2 - 0.03
    cx, cy = bin_cfg.center_xy
    targets = [(cx, cy)] + [(cx + sx * half[0], cy + sy * half[1]) for sx in (-1, 1) for sy in (-1, 1)]
    task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5)
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target_from_configuration(config)
    limits = [mink.ConfigurationLimit(model)]
    down = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # TCP z (approach) pointing at the floor
    start = clean_scene.data.qpos.copy()
    for x, y in targets:
        config.update(start)
        target = np.eye(4)
        target[:3, :3] = down
        target[:3, 3] = [x, y, bin_cfg.floor_z + 0.02]
        task.set_target(mink.SE3.from_matrix(target))
        for _ in range(300):
            velocity = mink.solve_ik(config, [task, posture], 0.02, "daqp", damping=1e-3, limits=limits)
            config.integrate_inplace(velocity, 0.02)
        error = task.compute_error(config)
        assert np.linalg.norm(error[:3]) < 0.005 and np.linalg.norm(error[3:]) < 0.02, (x, y, error)


def test_the_tote_preset_is_deep_and_its_whole_floor_is_in_view():
    """`tote`: 0.40 x 0.30 x 0.20 m inside; objects rest on its floor below the rim and the overhead
    camera sees every floor corner (no pixel of the floor is hidden by a wall)."""
    from binpick.sim.camera import project

    tote = BinConfig.preset("tote")
    assert tote.inner_size == (0.40, 0.30, 0.20) and tote.name == "tote"
    with pytest.raises(ValueError, match=r"unknown bin 'crate'; expected one of \['tote', 'tray'\]"):
        BinConfig.preset("crate")
    scene = BinScene(SceneConfig(num_objects=3, split="test", bin=tote), seed=5)
    with scene:
        model = scene.model
        wall = model.geom("bin_wall_xpos")
        assert wall.size[2] * 2 == pytest.approx(0.20)
        for instance in scene.instances:
            assert instance.T_world_obj[2, 3] < tote.rim_z
        obs = scene.capture(noise=False).observation
        cx, cy = tote.center_xy
        half = np.array(tote.inner_size[:2]) / 2
        corners = np.array(
            [[cx + sx * half[0], cy + sy * half[1], tote.floor_z] for sx in (-1, 1) for sy in (-1, 1)]
        )
        T_cam_world = np.linalg.inv(obs.T_world_cam)
        pixels = project(corners @ T_cam_world[:3, :3].T + T_cam_world[:3, 3], obs.K)
        h, w = obs.depth.shape
        assert np.all((pixels >= 0) & (pixels < [w, h]))
        # the depth at each corner (4 mm inside) reads the floor, not a wall top
        inner = corners.copy()
        inner[:, :2] -= np.sign(inner[:, :2] - [cx, cy]) * 0.004
        for point in inner:
            u, v = np.round(
                project((T_cam_world[:3, :3] @ point + T_cam_world[:3, 3])[None], obs.K)[0]
            ).astype(int)
            assert obs.depth[v, u] == pytest.approx(obs.T_world_cam[2, 3] - tote.floor_z, abs=0.01)
