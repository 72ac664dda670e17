"""Point-cloud helpers shared by the estimators: lifting masked depth, normals, downsampling, FPS, kNN."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from binpick.sim.camera import backproject
from binpick.sim.observation import Observation


@dataclass
class Cloud:
    """Points with optional normals and colours (float RGB in [0, 1]), in one frame."""

    points: np.ndarray  # (N, 3)
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    pixels: np.ndarray | None = None  # (N, 2) row, col of each point when lifted from an image

    def __len__(self) -> int:
        return len(self.points)

    def select(self, index: np.ndarray) -> Cloud:
        return Cloud(
            self.points[index],
            None if self.normals is None else self.normals[index],
            None if self.colors is None else self.colors[index],
            None if self.pixels is None else self.pixels[index],
        )

    def transformed(self, T: np.ndarray) -> Cloud:
        normals = None if self.normals is None else self.normals @ T[:3, :3].T
        return Cloud(self.points @ T[:3, :3].T + T[:3, 3], normals, self.colors, self.pixels)

    def to_open3d(self) -> o3d.geometry.PointCloud:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        if self.normals is not None:
            cloud.normals = o3d.utility.Vector3dVector(self.normals)
        if self.colors is not None:
            cloud.colors = o3d.utility.Vector3dVector(self.colors)
        return cloud


def lift_masked_depth(obs: Observation, mask: np.ndarray, erode: int = 0) -> Cloud:
    """Camera-frame points (with colours and pixel indices) of valid depth inside `mask`."""
    if erode > 0:
        import cv2

        mask = cv2.erode(mask.astype(np.uint8), np.ones((2 * erode + 1,) * 2, np.uint8)) > 0
    points, pixels = backproject(obs.depth, obs.K, mask)
    colors = obs.rgb[pixels[:, 0], pixels[:, 1]].astype(np.float64) / 255.0
    return Cloud(points, None, colors, pixels)


def estimate_normals(
    cloud: Cloud, radius: float, max_nn: int = 30, toward: np.ndarray | None = None
) -> Cloud:
    """Normals by local PCA (open3d), oriented toward `toward` (default: the camera at the origin)."""
    o3d_cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    o3d_cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    normals = np.asarray(o3d_cloud.normals)
    viewpoint = np.zeros(3) if toward is None else toward
    flip = np.sum(normals * (viewpoint - cloud.points), axis=1) < 0
    normals[flip] *= -1
    return Cloud(cloud.points, normals, cloud.colors, cloud.pixels)


def voxel_downsample(cloud: Cloud, voxel: float) -> Cloud:
    """One point per voxel: the input point nearest to each voxel's centroid (keeps normals and colours)."""
    if len(cloud) == 0:
        return cloud
    keys = np.floor(cloud.points / voxel).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    centroids = np.zeros((len(counts), 3))
    np.add.at(centroids, inverse, cloud.points)
    centroids /= counts[:, None]
    distance = np.linalg.norm(cloud.points - centroids[inverse], axis=1)
    order = np.lexsort((distance, inverse))
    first = np.ones(len(order), dtype=bool)
    first[1:] = inverse[order[1:]] != inverse[order[:-1]]
    return cloud.select(np.sort(order[first]))


def evenly_spaced(cloud: Cloud, limit: int | None) -> Cloud:
    """At most `limit` points of the cloud, evenly spaced in its order (all of them for None)."""
    if limit is None or len(cloud) <= limit:
        return cloud
    return cloud.select(np.linspace(0, len(cloud) - 1, limit).round().astype(np.int64))


def farthest_point_indices(points: np.ndarray, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """Indices of `n` points by farthest point sampling (seeded start point)."""
    count = len(points)
    if n >= count:
        return np.arange(count)
    start = int(rng.integers(count)) if rng is not None else 0
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = start
    distance = np.linalg.norm(points - points[start], axis=1)
    for i in range(1, n):
        chosen[i] = int(np.argmax(distance))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[i]], axis=1))
    return chosen


def knn(reference: np.ndarray, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Distances and indices of the k nearest reference points of each query (scipy KD-tree)."""
    distances, indices = cKDTree(reference).query(queries, k=k)
    return distances, indices
