"""The segmentation network's input: an RGB-D frame at half resolution as colour, depth and normals.

Depth is given relative to the frame's median reading (the network sees shape, not the camera height),
with a validity channel for missing readings; normals come from the depth's finite differences in the
camera frame. Everything here is shared by training and inference, so both see the same tensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from binpick.sim.observation import Observation

CHANNELS = 8  # rgb 3, relative depth 1, valid 1, normals 3
DEPTH_SCALE = 0.1  # metres of relative depth per unit of input


@dataclass(frozen=True)
class FrameSize:
    """The network's working resolution: the camera image divided by `stride` on each axis."""

    stride: int = 2

    def shape(self, height: int, width: int) -> tuple[int, int]:
        return height // self.stride, width // self.stride


def downsample(obs: Observation, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb, depth, K) at 1/stride: colour area-averaged, depth subsampled (a mean would invent readings
    between an object and the floor behind it), intrinsics rescaled to the pixel centres kept."""
    h, w = obs.height // stride, obs.width // stride
    rgb = cv2.resize(obs.rgb, (w, h), interpolation=cv2.INTER_AREA)
    depth = np.ascontiguousarray(obs.depth[: h * stride : stride, : w * stride : stride], dtype=np.float32)
    K = obs.K.astype(np.float64).copy()
    K[0, 0] /= stride
    K[1, 1] /= stride
    K[0, 2] /= stride
    K[1, 2] /= stride
    return rgb, depth, K


def resample(obs: Observation, stride: int, zoom: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb, depth, K) at `zoom` / `stride` of the camera's resolution: `downsample` when `zoom` is 1,
    else colour resized (area-averaged when shrinking, bilinear when enlarging), depth by its nearest
    reading (never a mix of an object and the floor behind it), intrinsics scaled to the new pixels."""
    if zoom == 1.0:
        return downsample(obs, stride)
    w, h = max(1, round(obs.width * zoom / stride)), max(1, round(obs.height * zoom / stride))
    sx, sy = w / obs.width, h / obs.height
    shrink = sx < 1.0
    rgb = cv2.resize(obs.rgb, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    depth = cv2.resize(obs.depth.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
    K = obs.K.astype(np.float64).copy()
    K[0, 0] *= sx
    K[1, 1] *= sy
    K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return rgb, np.ascontiguousarray(depth), K


def depth_normals(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) unit normals (camera frame, towards the camera) from a depth map; zero where a
    neighbour has no reading."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    points = np.stack([x, y, depth], axis=-1)
    du = np.zeros_like(points)
    dv = np.zeros_like(points)
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    dv[1:-1] = points[2:] - points[:-2]
    normals = np.cross(du, dv)
    norm = np.linalg.norm(normals, axis=-1, keepdims=True)
    valid = depth > 0
    neighbours = valid.copy()
    neighbours[:, 1:-1] &= valid[:, 2:] & valid[:, :-2]
    neighbours[1:-1] &= valid[2:] & valid[:-2]
    normals = np.divide(normals, norm, out=np.zeros_like(normals), where=norm > 1e-12)
    normals[~neighbours] = 0.0
    flip = normals[..., 2] > 0  # face the camera (-z)
    normals[flip] *= -1
    return normals.astype(np.float32)


def network_input(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(CHANNELS, H, W) float32 from a half-resolution frame."""
    valid = depth > 0
    reference = float(np.median(depth[valid])) if valid.any() else 1.0
    relative = np.where(valid, (depth - reference) / DEPTH_SCALE, 0.0).astype(np.float32)
    colour = rgb.astype(np.float32) / 255.0 - 0.5
    normals = depth_normals(depth, K)
    stacked = np.concatenate(
        [colour, relative[..., None], valid[..., None].astype(np.float32), normals], axis=-1
    )
    return np.ascontiguousarray(stacked.transpose(2, 0, 1))
