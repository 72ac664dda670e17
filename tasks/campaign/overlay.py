"""Overlay images: the object's model points at the true pose (green) and the estimate (magenta)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from objects.model import ObjectModel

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
    n_points: int = 400,
) -> None:
    """Write `path` (PNG): the RGB with model points at both poses; no estimate draws the truth only."""
    import cv2

    points = model.sample_surface(n_points, np.random.default_rng(0)).points
    image = np.ascontiguousarray(rgb.copy())
    poses = [(T_true, TRUE_COLOUR)] + ([(T_estimate, ESTIMATE_COLOUR)] if T_estimate is not None else [])
    for pose, colour in poses:
        for u, v in project(points, K, np.asarray(pose)).round().astype(int):
            if 0 <= u < image.shape[1] and 0 <= v < image.shape[0]:
                cv2.circle(image, (int(u), int(v)), 1, colour, -1)
    label = (
        "green: true pose, magenta: estimate" if T_estimate is not None else "green: true pose, no estimate"
    )
    cv2.putText(image, label, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
