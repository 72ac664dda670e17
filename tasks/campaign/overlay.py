"""Overlay images: the object's model points at the true pose (green) and the estimate (magenta), on a
crop of the RGB around the object."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.tasks.campaign.atomic import write_atomically

TRUE_COLOUR = (0, 220, 0)
ESTIMATE_COLOUR = (255, 0, 255)


def project(points: np.ndarray, K: np.ndarray, T_cam_obj: np.ndarray) -> np.ndarray:
    """(N, 3) object-frame points -> (M, 2) pixel coordinates of those in front of the camera."""
    cam = points @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    cam = cam[cam[:, 2] > 1e-3]
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:3]


def draw_overlay(
    rgb: np.ndarray,
    K: np.ndarray,
    model: ObjectModel,
    T_true: np.ndarray,
    T_estimate: np.ndarray | None,
    path: Path,
    n_points: int = 600,
    size: int = 320,
) -> None:
    """Write `path` (PNG): a square crop around the object, scaled to `size` pixels, with the model points
    at both poses; no estimate draws the truth only."""
    import cv2

    points = model.sample_surface(n_points, np.random.default_rng(0)).points
    height, width = rgb.shape[:2]
    poses = [(T_true, TRUE_COLOUR)] + (
        [(np.asarray(T_estimate), ESTIMATE_COLOUR)] if T_estimate is not None else []
    )
    projected = [(project(points, K, pose), colour) for pose, colour in poses]
    inside = np.concatenate([uv for uv, _ in projected])
    inside = inside[
        (inside[:, 0] >= 0) & (inside[:, 0] < width) & (inside[:, 1] >= 0) & (inside[:, 1] < height)
    ]
    if len(inside) == 0:
        inside = np.array([[width / 2, height / 2]])
    (u0, v0), (u1, v1) = inside.min(axis=0), inside.max(axis=0)
    half = max(u1 - u0, v1 - v0) / 2 + 30
    cu, cv = (u0 + u1) / 2, (v0 + v1) / 2
    left, top = int(np.clip(cu - half, 0, width - 1)), int(np.clip(cv - half, 0, height - 1))
    right, bottom = int(np.clip(cu + half, left + 1, width)), int(np.clip(cv + half, top + 1, height))
    scale = size / max(right - left, bottom - top)
    crop = cv2.resize(
        np.ascontiguousarray(rgb[top:bottom, left:right]),
        (round((right - left) * scale), round((bottom - top) * scale)),
        interpolation=cv2.INTER_LINEAR,
    )
    for uv, colour in projected:
        for u, v in ((uv - [left, top]) * scale).round().astype(int):
            if 0 <= u < crop.shape[1] and 0 <= v < crop.shape[0]:
                cv2.circle(crop, (int(u), int(v)), 1, colour, -1)
    path.parent.mkdir(parents=True, exist_ok=True)
    image = cv2.cvtColor(crop, cv2.COLOR_RGB2BGR)
    write_atomically(path, lambda tmp: _write_image(tmp, image))


def _write_image(path: Path, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write the overlay image {path}")
