"""Symmetry transforms in the BOP models_info convention."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from objects.model import ContinuousSymmetry


def rotation_about(axis: Sequence[float], angle: float, offset: Sequence[float] = (0, 0, 0)) -> np.ndarray:
    """4x4 rotation by `angle` about the line through `offset` along `axis`."""
    axis_arr = np.asarray(axis, dtype=np.float64)
    axis_arr = axis_arr / np.linalg.norm(axis_arr)
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_rotvec(axis_arr * angle).as_matrix()
    offset_arr = np.asarray(offset, dtype=np.float64)
    transform[:3, 3] = offset_arr - transform[:3, :3] @ offset_arr
    return transform


def symmetry_transforms(
    discrete: np.ndarray, continuous: Sequence[ContinuousSymmetry], continuous_steps: int = 36
) -> np.ndarray:
    """Identity, the discrete symmetries, and each discretised continuous rotation composed with them."""
    discrete_set = [np.eye(4)] + [np.asarray(t, dtype=np.float64) for t in discrete]
    if not continuous:
        return np.stack(discrete_set)
    result = []
    # BOP allows at most one continuous axis in practice; compose all listed ones in order.
    rotations = [np.eye(4)]
    for sym in continuous:
        angles = np.arange(continuous_steps) * (2 * np.pi / continuous_steps)
        rotations = [r @ rotation_about(sym.axis, a, sym.offset) for r in rotations for a in angles]
    for rot in rotations:
        for disc in discrete_set:
            result.append(rot @ disc)
    return np.stack(result)
