"""Pinhole cameras in the OpenCV convention, and the one place that converts from MuJoCo's cameras.

OpenCV camera frame: x right, y down, z forward (along the optical axis). MuJoCo cameras look along
their -z with y up, so R_world_cvcam = R_world_mjcam @ diag(1, -1, -1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Rotation taking OpenCV camera axes to MuJoCo camera axes (it is its own inverse).
CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics; MuJoCo renders square pixels with the principal point at the image centre.

    Attributes:
        width: pixels.
        height: pixels.
        fx: the focal length along x, pixels.
        fy: the focal length along y, pixels (equal to `fx`: square pixels).
    """

    width: int = 640
    height: int = 480
    fx: float = 615.0
    fy: float = 615.0

    @property
    def cx(self) -> float:
        """The principal point's x, pixels (the image centre)."""
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        """The principal point's y, pixels (the image centre)."""
        return (self.height - 1) / 2.0

    @property
    def K(self) -> np.ndarray:
        """(3, 3) the intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """MuJoCo's vertical field of view for these intrinsics."""
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fy))))

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not np.isclose(self.fx, self.fy):
            raise ValueError(f"MuJoCo renders square pixels: fx ({self.fx}) must equal fy ({self.fy})")


def pose_from_mujoco(cam_xpos: np.ndarray, cam_xmat: np.ndarray) -> np.ndarray:
    """T_world_cam (OpenCV) from MuJoCo's camera position and 3x3 (or flat 9) orientation."""
    transform = np.eye(4)
    transform[:3, :3] = np.asarray(cam_xmat, dtype=np.float64).reshape(3, 3) @ CV_FROM_MJ
    transform[:3, 3] = cam_xpos
    return transform


def mujoco_quat(T_world_cam: np.ndarray) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z) for an OpenCV pose."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(T_world_cam[:3, :3] @ CV_FROM_MJ).as_quat()
    return np.array([w, x, y, z])


def look_at(eye: np.ndarray, target: np.ndarray, image_right: np.ndarray) -> np.ndarray:
    """T_world_cam (OpenCV) at `eye` looking at `target`, with image x as close to `image_right` as possible."""
    forward = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.asarray(image_right, dtype=np.float64)
    right = right - forward * (right @ forward)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("image_right is parallel to the viewing direction")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    transform = np.eye(4)
    transform[:3, :3] = np.stack([right, down, forward], axis=1)
    transform[:3, 3] = eye
    return transform


def project(points_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates (u = column, v = row) of camera-frame points."""
    uvw = points_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def backproject(
    depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points of valid depth pixels (inside `mask` if given) and their (row, col) indices."""
    valid = depth > 0
    if mask is not None:
        valid &= mask
    rows, cols = np.nonzero(valid)
    z = depth[rows, cols].astype(np.float64)
    x = (cols - K[0, 2]) * z / K[0, 0]
    y = (rows - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1), np.stack([rows, cols], axis=1)
