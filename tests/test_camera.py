"""Camera conventions: OpenCV frames from MuJoCo cameras, checked against rendered masks and depth."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.sim.camera import CameraIntrinsics, backproject, look_at, mujoco_quat, pose_from_mujoco, project


def test_intrinsics_match_the_spec():
    intr = CameraIntrinsics()
    assert (intr.width, intr.height) == (640, 480)
    assert intr.K[0, 0] == intr.K[1, 1] == 615.0
    assert intr.fovy_deg == pytest.approx(np.degrees(2 * np.arctan(240 / 615)))
    with pytest.raises(ValueError, match="square pixels"):
        CameraIntrinsics(fx=600, fy=615)


def test_mujoco_round_trip():
    pose = look_at(np.array([0.5, 0.1, 0.8]), np.array([0.45, 0.0, 0.0]), np.array([1.0, 0, 0]))
    w, x, y, z = mujoco_quat(pose)
    from scipy.spatial.transform import Rotation

    mj_rot = Rotation.from_quat([x, y, z, w]).as_matrix()
    np.testing.assert_allclose(pose_from_mujoco(pose[:3, 3], mj_rot), pose, atol=1e-12)
    # OpenCV: the optical axis (z) points at the target, image y points "down" away from world +z
    forward = pose[:3, 2]
    np.testing.assert_allclose(forward, [-0.05, -0.1, -0.8] / np.linalg.norm([-0.05, -0.1, -0.8]), atol=1e-12)


def test_overhead_camera_looks_down_with_image_x_along_world_x(clean_obs):
    rotation = clean_obs.T_world_cam[:3, :3]
    np.testing.assert_allclose(rotation[:, 2], [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(rotation[:, 0], [1, 0, 0], atol=1e-9)
    assert 0.6 <= clean_obs.T_world_cam[2, 3] - 0.01 <= 0.8


def test_ground_truth_projects_into_the_rendered_mask_and_depth(clean_scene, clean_obs):
    obs = clean_obs
    T_cam_world = np.linalg.inv(obs.T_world_cam)
    for instance, model in zip(clean_scene.instances, clean_scene.object_models, strict=True):
        sample = model.sample_surface(4000, np.random.default_rng(0))
        T_cam_obj = T_cam_world @ instance.T_world_obj
        points = sample.points @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
        normals = sample.normals @ T_cam_obj[:3, :3].T
        facing = np.sum(normals * points, axis=1) < -0.3 * np.linalg.norm(points, axis=1)
        uv = np.round(project(points, obs.K)).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < obs.width) & (uv[:, 1] >= 0) & (uv[:, 1] < obs.height)
        keep = facing & inside
        depth_at = obs.depth[uv[keep, 1], uv[keep, 0]]
        visible = np.abs(depth_at - points[keep, 2]) < 0.002  # not hidden behind something
        assert visible.sum() > 50, instance.name
        # every visible surface point lands in its own instance mask ...
        own = obs.mask[uv[keep, 1], uv[keep, 0]][visible] == instance.instance_id
        assert own.mean() > 0.97, (instance.name, own.mean())
        # ... and where it lands inside the mask interior, rendered depth agrees within 2 mm
        interior = obs.mask[uv[keep, 1], uv[keep, 0]] == instance.instance_id
        assert np.median(np.abs(depth_at[interior] - points[keep][interior, 2])) < 0.002


def test_backprojection_inverts_projection():
    K = CameraIntrinsics().K
    depth = np.zeros((480, 640), np.float32)
    depth[100, 200] = 0.7
    depth[300, 500] = 0.5
    points, pixels = backproject(depth, K)
    np.testing.assert_allclose(project(points, K), pixels[:, ::-1], atol=1e-9)


def test_optional_hand_camera_looks_along_the_approach():
    from dataclasses import replace

    from binpick.sim import BinScene, SceneConfig

    config = replace(SceneConfig(num_objects=2, depth_noise=None), hand_camera=True)
    with BinScene(config, seed=1) as scene:
        obs = scene.capture(camera="hand")
        hand = scene.data.body("hand")
        approach = hand.xmat.reshape(3, 3)[:, 2]
        np.testing.assert_allclose(obs.T_world_cam[:3, 2], approach, atol=1e-9)
        assert obs.camera == "hand" and obs.depth.shape == (480, 640)
        assert all("hand" in inst.visib_fract for inst in scene.instances)
