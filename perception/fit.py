"""How well a CAD model at a pose explains a segment's depth, whatever estimated the pose: the share of
the segment's observed points on the posed model's surface, less the share of the model's camera-facing
surface the camera saw through (it saw something behind it, so the model is not there). One score for
every estimator and every model, so estimates of one segment with different identities compare: a
plain part's identity is then decided by which CAD model fits what the camera saw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from binpick.objects.model import ObjectModel
from binpick.perception.pointcloud import lift_masked_depth
from binpick.sim.camera import project
from binpick.sim.observation import Observation

FIT_TOLERANCE = 0.005  # m: three sigma of the depth noise at 0.65 m, plus the mask's edge pixels
FIT_POINTS = 2000  # observed points compared at most (evenly strided over the segment)


@dataclass(frozen=True)
class DepthFit:
    """A posed model against a segment's depth.

    Attributes:
        explained: share of the segment's observed points within FIT_TOLERANCE of the model's surface.
        seen_through: share of the model's camera-facing surface (in the image, with a depth reading)
            where the camera saw something more than FIT_TOLERANCE behind it.
    """

    explained: float
    seen_through: float

    @property
    def score(self) -> float:
        """explained x (1 - seen_through): 1 for the right model at the right pose."""
        return self.explained * (1.0 - self.seen_through)


def facing_pixels(
    points: np.ndarray, normals: np.ndarray, K: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera-facing ones of a posed surface's points (camera frame) that project into an image of
    `shape`: their pixels (u, v), depths, and indices among `points`."""
    facing = np.nonzero(np.sum(normals * points, axis=1) < 0)[0]
    facing = facing[points[facing, 2] > 1e-6]
    uv = np.round(project(points[facing], K)).astype(int)
    height, width = shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)
    return uv[inside], points[facing[inside], 2], facing[inside]


def in_front(depth: np.ndarray, z: np.ndarray, tolerance: float) -> tuple[float, float]:
    """(fraction, median excess) of model depths `z` more than `tolerance` in front of the observed
    `depth` at their pixels (valid readings only; (0, 0) without any)."""
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return 0.0, 0.0
    ahead = depth[valid] - z[valid]
    front = ahead > tolerance
    return float(front.mean()), float(np.median(ahead[front])) if front.any() else 0.0


def depth_fit(
    observation: Observation, mask: np.ndarray, model: ObjectModel, T_cam_obj: np.ndarray
) -> DepthFit:
    """How well `model` at `T_cam_obj` explains the depth inside `mask` (see the module docstring).

    Args:
        observation: the sensor view (depth in metres, intrinsics `K`).
        mask: (H, W) bool, the segment.
        model: the CAD model; its visible surface (`ObjectModel.visible_surface`) is compared.
        T_cam_obj: (4, 4) the model's pose in the camera frame.

    Returns:
        The fit; (0, 1) when the segment has no depth or the model faces the camera nowhere.
    """
    observed = lift_masked_depth(observation, np.asarray(mask, dtype=bool)).points
    if len(observed) == 0:
        return DepthFit(0.0, 1.0)
    observed = observed[:: max(1, len(observed) // FIT_POINTS)]
    surface = model.visible_surface
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    points = surface.points @ R.T + t
    distance, _ = cKDTree(points).query(observed, k=1, distance_upper_bound=FIT_TOLERANCE)
    explained = float(np.isfinite(distance).mean())
    K = np.asarray(observation.K, dtype=np.float64)
    uv, z, _ = facing_pixels(points, surface.normals @ R.T, K, observation.depth.shape)
    depth = observation.depth[uv[:, 1], uv[:, 0]]
    if not np.any(np.isfinite(depth) & (depth > 0)):
        return DepthFit(explained, 1.0)
    return DepthFit(explained, in_front(depth, z, FIT_TOLERANCE)[0])
