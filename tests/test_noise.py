"""Depth noise model: seeded, grows with depth, drops edges and grazing views, can be switched off."""

from __future__ import annotations

import numpy as np

from binpick.sim.camera import CameraIntrinsics
from binpick.sim.config import DepthNoiseConfig
from binpick.sim.noise import apply_depth_noise, surface_cosines

K = CameraIntrinsics().K


def _plane(depth: float) -> np.ndarray:
    return np.full((480, 640), depth, dtype=np.float32)


def test_noise_is_seeded():
    a = apply_depth_noise(_plane(0.6), K, np.random.default_rng(1), DepthNoiseConfig())
    b = apply_depth_noise(_plane(0.6), K, np.random.default_rng(1), DepthNoiseConfig())
    c = apply_depth_noise(_plane(0.6), K, np.random.default_rng(2), DepthNoiseConfig())
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_axial_noise_grows_with_depth_squared():
    config = DepthNoiseConfig(edge_dropout=0, grazing_dropout=0, random_dropout=0, quantization=0)
    rng = np.random.default_rng(0)
    stds = [float(np.std(apply_depth_noise(_plane(z), K, rng, config) - z)) for z in (0.5, 1.0, 2.0)]
    expected = [config.axial_base + config.axial_quadratic * z**2 for z in (0.5, 1.0, 2.0)]
    np.testing.assert_allclose(stds, expected, rtol=0.02)


def test_dropout_at_depth_discontinuities():
    depth = _plane(0.65)
    depth[:, 320:] = 0.55  # a 10 cm step
    config = DepthNoiseConfig(edge_dropout=1.0, grazing_dropout=0, random_dropout=0)
    noisy = apply_depth_noise(depth, K, np.random.default_rng(0), config)
    assert np.all(noisy[:, 319:321] == 0)
    assert np.all(noisy[:, 100] > 0) and np.all(noisy[:, 500] > 0)


def test_grazing_angles_drop_out():
    rows, cols = np.mgrid[0:480, 0:640]
    rx, ry = (cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1]
    for angle_deg, expect_drop in ((30, False), (85, True)):
        normal = np.array([np.sin(np.radians(angle_deg)), 0, np.cos(np.radians(angle_deg))])
        depth = (0.6 / (normal[0] * rx + normal[2])).astype(np.float32)
        depth[depth <= 0] = 0
        cosines = surface_cosines(depth, K)
        exact = np.abs(normal[0] * rx + normal[2]) / np.sqrt(rx**2 + ry**2 + 1)
        centre = (slice(200, 280), slice(280, 360))
        np.testing.assert_allclose(cosines[centre], exact[centre], atol=5e-4)
        config = DepthNoiseConfig(grazing_dropout=1.0, edge_dropout=0, random_dropout=0)
        noisy = apply_depth_noise(depth, K, np.random.default_rng(0), config)
        dropped = np.mean(noisy[centre] == 0)
        assert (dropped > 0.9) if expect_drop else (dropped < 0.01)


def test_quantisation():
    config = DepthNoiseConfig(
        axial_base=0, axial_quadratic=0, edge_dropout=0, grazing_dropout=0, random_dropout=0
    )
    noisy = apply_depth_noise(_plane(0.61234), K, np.random.default_rng(0), config)
    np.testing.assert_allclose(noisy, 0.612, atol=1e-6)


def test_scene_noise_can_be_switched_off(clean_scene):
    clean = clean_scene.capture(noise=False, visibility=False)
    again = clean_scene.capture(noise=False, visibility=False)
    noisy = clean_scene.capture(noise=True, visibility=False)
    np.testing.assert_array_equal(clean.depth, again.depth)
    assert not np.array_equal(clean.depth, noisy.depth)
    both = (clean.depth > 0) & (noisy.depth > 0)
    assert np.abs(clean.depth[both] - noisy.depth[both]).mean() < 0.003
