"""Depth sensor noise: axial noise growing with depth squared, dropout at edges and grazing angles,
random dropout and quantisation, all drawn from the caller's generator."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from sim.config import DepthNoiseConfig


def surface_cosines(depth: np.ndarray, K: np.ndarray) -> np.ndarray:  # noqa: N803
    """|cos| of the angle between each pixel's viewing ray and the surface normal from depth gradients."""
    height, width = depth.shape
    cols, rows = np.meshgrid(np.arange(width), np.arange(height))
    x = (cols - K[0, 2]) * depth / K[0, 0]
    y = (rows - K[1, 2]) * depth / K[1, 1]
    points = np.stack([x, y, depth], axis=-1)
    du = np.gradient(points, axis=1)
    dv = np.gradient(points, axis=0)
    normals = np.cross(du, dv)
    norm = np.linalg.norm(normals, axis=-1)
    ray_norm = np.linalg.norm(points, axis=-1)
    dot = np.abs(np.sum(normals * points, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = dot / (norm * ray_norm)
    return np.nan_to_num(cosine, nan=1.0)


def apply_depth_noise(
    depth: np.ndarray,
    K: np.ndarray,  # noqa: N803
    rng: np.random.Generator,
    config: DepthNoiseConfig,
) -> np.ndarray:
    """A noisy copy of a clean depth image (float32 metres, 0 = no reading)."""
    valid = depth > 0
    noisy = depth.astype(np.float64).copy()
    sigma = config.axial_base + config.axial_quadratic * noisy**2
    noisy += rng.normal(size=depth.shape) * sigma
    drop = np.zeros(depth.shape, dtype=bool)
    if config.edge_dropout > 0 and config.edge_threshold > 0:
        spread = ndimage.maximum_filter(noisy, size=3) - ndimage.minimum_filter(noisy, size=3)
        edges = ndimage.binary_dilation(spread > config.edge_threshold)
        drop |= edges & (rng.random(depth.shape) < config.edge_dropout)
    if config.grazing_dropout > 0:
        grazing = surface_cosines(depth.astype(np.float64), K) < np.cos(np.radians(config.grazing_angle_deg))
        drop |= grazing & (rng.random(depth.shape) < config.grazing_dropout)
    if config.random_dropout > 0:
        drop |= rng.random(depth.shape) < config.random_dropout
    if config.quantization > 0:
        noisy = np.round(noisy / config.quantization) * config.quantization
    noisy[~valid | drop] = 0.0
    noisy[noisy < 0] = 0.0
    return noisy.astype(np.float32)
