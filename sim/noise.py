"""Depth sensor noise: axial noise growing with depth squared, dropout at edges and grazing angles,
random dropout and quantisation, all drawn from the caller's generator."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from binpick.sim.config import DepthNoiseConfig


def surface_cosines(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| of the angle between each pixel's viewing ray and the surface normal, from depth gradients.

    With P(u, v) = z(u, v) * r(u, v), r = ((u - cx) / fx, (v - cy) / fy, 1), the tangents are
    dP/du = z_u r + z (1/fx, 0, 0) and dP/dv = z_v r + z (0, 1/fy, 0); the normal is their cross product.
    """
    z = depth.astype(np.float32)
    height, width = z.shape
    rx = ((np.arange(width, dtype=np.float32) - K[0, 2]) / K[0, 0])[None, :]
    ry = ((np.arange(height, dtype=np.float32) - K[1, 2]) / K[1, 1])[:, None]
    zv, zu = np.gradient(z)
    a = z / np.float32(K[0, 0])  # dP/du = (zu*rx + a, zu*ry, zu)
    b = z / np.float32(K[1, 1])  # dP/dv = (zv*rx, zv*ry + b, zv)
    nx = -b * zu
    ny = -a * zv
    nz = a * b + a * zv * ry + b * zu * rx - (zu * rx) * (zv * ry) + (zv * rx) * (zu * ry)
    dot = np.abs(nx * rx + ny * ry + nz)
    norm = np.sqrt(nx**2 + ny**2 + nz**2) * np.sqrt(rx**2 + ry**2 + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = dot / norm
    return np.nan_to_num(cosine, nan=1.0)


def apply_depth_noise(
    depth: np.ndarray,
    K: np.ndarray,
    rng: np.random.Generator,
    config: DepthNoiseConfig,
) -> np.ndarray:
    """A noisy copy of a clean depth image (float32 metres, 0 = no reading)."""
    valid = depth > 0
    noisy = depth.astype(np.float32)
    sigma = np.float32(config.axial_base) + np.float32(config.axial_quadratic) * noisy**2
    noisy = noisy + rng.standard_normal(size=depth.shape, dtype=np.float32) * sigma
    drop = np.zeros(depth.shape, dtype=bool)
    if config.edge_dropout > 0 and config.edge_threshold > 0:
        spread = ndimage.maximum_filter(noisy, size=3) - ndimage.minimum_filter(noisy, size=3)
        edges = ndimage.binary_dilation(spread > config.edge_threshold)
        drop |= edges & (rng.random(depth.shape, dtype=np.float32) < config.edge_dropout)
    if config.grazing_dropout > 0:
        grazing = surface_cosines(depth, K) < np.cos(np.radians(config.grazing_angle_deg))
        drop |= grazing & (rng.random(depth.shape, dtype=np.float32) < config.grazing_dropout)
    if config.random_dropout > 0:
        drop |= rng.random(depth.shape, dtype=np.float32) < config.random_dropout
    if config.quantization > 0:
        step = np.float32(config.quantization)
        noisy = np.round(noisy / step) * step
    noisy[~valid | drop] = 0.0
    noisy[noisy < 0] = 0.0
    return noisy.astype(np.float32)
