"""Point-cloud helpers."""

from __future__ import annotations

import numpy as np

from binpick.perception.pointcloud import (
    Cloud,
    estimate_normals,
    farthest_point_indices,
    knn,
    voxel_downsample,
)


def test_voxel_downsample_keeps_one_real_point_per_voxel():
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 0.1, (5000, 3))
    reduced = voxel_downsample(Cloud(points, colors=np.ones_like(points)), 0.02)
    keys = np.floor(reduced.points / 0.02).astype(int)
    assert len(np.unique(keys, axis=0)) == len(reduced) == 125
    assert np.all(np.isin(reduced.points[:, 0], points[:, 0]))
    assert reduced.colors.shape == reduced.points.shape


def test_farthest_point_sampling_spreads_points():
    rng = np.random.default_rng(0)
    points = np.vstack([rng.normal(0, 0.001, (1000, 3)), [[1.0, 0, 0]], [[0, 1.0, 0]]])
    chosen = farthest_point_indices(points, 3, rng)
    assert {1000, 1001} <= set(chosen.tolist())


def test_knn_matches_brute_force():
    rng = np.random.default_rng(1)
    reference, queries = rng.random((300, 3)), rng.random((20, 3))
    distances, indices = knn(reference, queries, 4)
    all_distances = np.linalg.norm(queries[:, None] - reference[None], axis=2)
    brute = np.argsort(all_distances, axis=1)[:, :4]
    np.testing.assert_array_equal(indices, brute)
    np.testing.assert_allclose(distances, np.take_along_axis(all_distances, brute, axis=1))


def test_normals_face_the_camera():
    xs, ys = np.meshgrid(np.linspace(-0.05, 0.05, 30), np.linspace(-0.05, 0.05, 30))
    plane = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.6)], axis=1)
    cloud = estimate_normals(Cloud(plane), radius=0.01)
    np.testing.assert_allclose(cloud.normals, np.tile([0, 0, -1.0], (len(plane), 1)), atol=1e-6)
