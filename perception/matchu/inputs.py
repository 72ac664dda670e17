"""MatchU inputs: the CAD cloud P, the observed cloud Q and the RGB crop, prepared the same way for
training samples and at inference.

All distances given to the network are divided by the object's diameter, so objects of every size look
alike; point pair features and neighbourhoods depend only on distances and angles (rotation invariant).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
from scipy.spatial import cKDTree

from binpick.objects.model import ObjectModel
from binpick.perception.pointcloud import Cloud, estimate_normals, farthest_point_indices, lift_masked_depth

CROP_SIZE = 128
CROP_MARGIN = 1.2


@dataclass(frozen=True)
class InputConfig:
    n_points: int = 1024  # points per cloud
    n_superpoints: int = 128
    k_point: int = 16  # neighbours for per-point PPF features
    k_patch: int = 32  # fine points grouped under a superpoint (local attention)
    k_fine: int = 16  # fine points per superpoint used for fine matching
    crop_size: int = CROP_SIZE


@dataclass
class CloudInputs:
    """One cloud with its neighbourhood structure (indices are into `points`)."""

    points: np.ndarray  # (N, 3) metres, own frame
    normals: np.ndarray  # (N, 3)
    colors: np.ndarray  # (N, 3) in [0, 1]
    knn: np.ndarray  # (N, k_point) point neighbours
    superpoints: np.ndarray  # (M,) indices of superpoints
    patches: np.ndarray  # (M, k_patch) nearest points of each superpoint
    node: np.ndarray  # (N,) nearest superpoint of each point

    @cached_property
    def tree(self) -> cKDTree:
        """A KD-tree of `points` (built once: every hypothesis is verified against it)."""
        return cKDTree(self.points)


@dataclass
class MatchUInputs:
    """Everything the network and the pose solver need for one target."""

    model: CloudInputs  # P, object frame
    scene: CloudInputs  # Q, camera frame
    crop: np.ndarray  # (S, S, 4) uint8: RGB x mask, mask
    crop_K: np.ndarray  # (3, 3) intrinsics of the crop
    diameter: float
    scene_full: Cloud  # all lifted points (for hypothesis verification)
    # The model's visible surface (`ObjectModel.visible_surface`, model frame) that verification projects
    # and a KD-tree of its dense samples that it measures 3D agreement against; None: `model` for both.
    surface: Cloud | None = None
    surface_tree: cKDTree | None = None


def cloud_inputs(cloud: Cloud, config: InputConfig, rng: np.random.Generator) -> CloudInputs:
    """Resample to exactly n_points, then kNN, FPS superpoints, patches and point-to-node assignment."""
    n = config.n_points
    index = rng.choice(len(cloud), size=n, replace=len(cloud) < n)
    if len(cloud) >= n:
        index = np.sort(index)
    points, normals, colors = cloud.points[index], cloud.normals[index], cloud.colors[index]
    tree = cKDTree(points)
    knn = tree.query(points, k=config.k_point + 1)[1][:, 1:]
    superpoints = farthest_point_indices(points, config.n_superpoints)  # start at index 0: order-invariant
    patches = tree.query(points[superpoints], k=config.k_patch)[1]
    node = cKDTree(points[superpoints]).query(points, k=1)[1]
    return CloudInputs(
        points,
        normals,
        colors,
        knn.astype(np.int64),
        superpoints.astype(np.int64),
        patches.astype(np.int64),
        node.astype(np.int64),
    )


def model_cloud(model: ObjectModel, n: int, rng: np.random.Generator) -> Cloud:
    sample = model.sample_surface(n, rng)
    return Cloud(sample.points, sample.normals, sample.colors)


def crop_around_mask(
    rgb: np.ndarray, mask: np.ndarray, K: np.ndarray, size: int = CROP_SIZE
) -> tuple[np.ndarray, np.ndarray]:
    """Square crop of the mask's bounding box (enlarged), as RGB x mask plus mask, and its intrinsics."""
    rows, cols = np.nonzero(mask)
    cy, cx = (rows.min() + rows.max()) / 2, (cols.min() + cols.max()) / 2
    half = max(rows.max() - rows.min(), cols.max() - cols.min(), 8) * CROP_MARGIN / 2
    scale = size / (2 * half)
    # affine map from image pixels to crop pixels: x' = (x - (cx - half)) * scale
    affine = np.array([[scale, 0, -(cx - half) * scale], [0, scale, -(cy - half) * scale]])
    image = np.dstack([rgb * mask[..., None], mask.astype(np.uint8) * 255]).astype(np.uint8)
    crop = cv2.warpAffine(image, affine, (size, size), flags=cv2.INTER_LINEAR, borderValue=0)
    crop_K = np.vstack([affine, [0, 0, 1]]) @ K
    return crop, crop_K


def observed_cloud(obs, mask: np.ndarray, diameter: float) -> Cloud:
    """Masked depth (eroded by one pixel against mixed edge pixels) with camera-facing normals,
    with points far from the cloud's median (more than one diameter) dropped as outliers."""
    cloud = lift_masked_depth(obs, mask, erode=1)
    if len(cloud) < 32:
        cloud = lift_masked_depth(obs, mask)
    if len(cloud) == 0:
        return cloud
    centre = np.median(cloud.points, axis=0)
    cloud = cloud.select(np.linalg.norm(cloud.points - centre, axis=1) < diameter)
    return estimate_normals(cloud, radius=max(diameter * 0.06, 0.004), max_nn=20)


def prepare_inputs(
    obs,
    mask: np.ndarray,
    model: ObjectModel,
    config: InputConfig,
    rng: np.random.Generator,
    model_inputs: CloudInputs | None = None,
) -> MatchUInputs | None:
    """Inputs for one target, or None when the mask holds too little depth. `model_inputs` (the CAD
    cloud already resampled, prepared once per model) skips preparing P again."""
    diameter = model.diameter
    scene = observed_cloud(obs, mask, diameter)
    if len(scene) < 32:
        return None
    if model_inputs is None:
        model_inputs = cloud_inputs(model_cloud(model, config.n_points * 2, rng), config, rng)
    crop, crop_K = crop_around_mask(obs.rgb, mask, obs.K, config.crop_size)
    return MatchUInputs(
        model=model_inputs,
        scene=cloud_inputs(scene, config, rng),
        crop=crop,
        crop_K=crop_K,
        diameter=diameter,
        scene_full=scene,
    )
