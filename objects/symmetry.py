"""Symmetry transforms in the BOP models_info convention."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.objects import cache, geometry


@dataclass(frozen=True)
class ContinuousSymmetry:
    """Rotational symmetry about `axis` through `offset` (BOP models_info convention).

    Attributes:
        axis: the direction of the axis in the object frame.
        offset: a point on it, metres.
    """

    axis: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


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


# ---- symmetries detected from the shape ---------------------------------------------------------------
SYMMETRY_TOLERANCE = 0.004  # mean surface deviation allowed beyond the sampling's own, x the diameter
_ORDERS = (2, 3, 4, 6)


def _deviation(points: np.ndarray, tree, rotated: np.ndarray) -> float:
    distances, _ = tree.query(rotated, k=1)
    return float(distances.mean())


def _candidate_axes(points: np.ndarray) -> list[np.ndarray]:
    """The axes of the surface's minimum-volume oriented box (they align with the faces of prisms, where
    the principal axes are degenerate, and are exact where a sample's principal axes tilt), then its
    principal axes."""
    import trimesh

    axes: list[np.ndarray] = []
    try:
        box = trimesh.points.PointCloud(points).bounding_box_oriented
        axes += list(np.asarray(box.primitive.transform)[:3, :3].T)
    except Exception:  # a degenerate cloud: the principal axes alone
        pass
    centred = points - points.mean(axis=0)
    axes += list(np.linalg.svd(centred, full_matrices=False)[2])
    unique: list[np.ndarray] = []
    for axis in axes:
        axis = axis / np.linalg.norm(axis)
        if all(abs(float(axis @ u)) < 0.999 for u in unique):
            unique.append(axis)
    return unique


def detect_symmetries(
    vertices: np.ndarray, faces: np.ndarray, tolerance: float = SYMMETRY_TOLERANCE, seed: int = 0
) -> tuple[np.ndarray, tuple[ContinuousSymmetry, ...]]:
    """The shape's own rotational symmetries (discrete as BOP 4x4 transforms, continuous as axes), found by
    rotating a surface sample about candidate axes through its centroid and keeping the rotations that
    map the surface onto itself within `tolerance` x diameter. Geometry only: a texture that breaks a
    symmetry is not seen here (what a grasp cares about)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    reference, _, _ = geometry.sample_surface(vertices, faces, 20000, rng)
    probe = reference[rng.choice(len(reference), 2000, replace=False)]
    centre = reference.mean(axis=0)
    diameter = geometry.diameter(vertices)
    tree = cKDTree(reference)
    # What an independent sample of the same surface deviates by: the sampling's own noise floor.
    fresh, _, _ = geometry.sample_surface(vertices, faces, 2000, rng)
    limit = 1.5 * _deviation(reference, tree, fresh) + tolerance * diameter

    def fits(axis: np.ndarray, angle: float) -> bool:
        T = rotation_about(axis, angle, centre)
        return _deviation(reference, tree, probe @ T[:3, :3].T + T[:3, 3]) < limit

    continuous: list[ContinuousSymmetry] = []
    discrete: list[np.ndarray] = []
    for axis in _candidate_axes(reference):
        if all(fits(axis, a) for a in (0.37, 1.1, 2.3, 3.9)):  # odd angles: only a surface of revolution
            if not any(abs(float(axis @ np.asarray(c.axis))) > 0.999 for c in continuous):
                continuous.append(
                    ContinuousSymmetry(tuple(float(x) for x in axis), tuple(float(x) for x in centre))
                )
            continue
        for order in _ORDERS:
            if fits(axis, 2 * np.pi / order):
                discrete += [rotation_about(axis, 2 * np.pi * k / order, centre) for k in range(1, order)]
    if len(continuous) > 1:  # a sphere-like shape: BOP has no such entry; keep one axis
        continuous = continuous[:1]
    if continuous:  # one flip perpendicular to the axis at most (BOP's cylinder): the rest is continuous
        axis = np.asarray(continuous[0].axis)
        flips = [T for T in discrete if abs(float(_rotation_axis(T[:3, :3]) @ axis)) < 0.1]
        return np.array(flips[:1]).reshape(-1, 4, 4), tuple(continuous)
    return _closed(discrete), tuple(continuous)


def _rotation_axis(rotation: np.ndarray) -> np.ndarray:
    rotvec = Rotation.from_matrix(rotation).as_rotvec()
    norm = np.linalg.norm(rotvec)
    return rotvec / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])


def _closed(transforms: list[np.ndarray]) -> np.ndarray:
    """The group the transforms generate, identity left out, duplicates (within ~3 deg) merged."""

    def known(T: np.ndarray, found: list[np.ndarray]) -> bool:
        return any(np.abs(T - F).max() < 0.06 for F in found)

    found: list[np.ndarray] = []
    for T in transforms:
        if not known(T, found):
            found.append(T)
    direct = list(found)
    for _ in range(3):  # a finite rotation group of a rigid shape closes in a few rounds
        products = [A @ B for A in found for B in found]
        new = [C for C in products if not known(C, found) and not known(C, [np.eye(4)])]
        if not new:
            break
        for C in new:
            if not known(C, found):
                found.append(C)
        if len(found) > 24:  # no rigid part has more: near-fits that do not close, keep what was seen
            return np.array(direct).reshape(-1, 4, 4)
    return np.array(found).reshape(-1, 4, 4)


GEOMETRIC_SYMMETRY_VERSION = 1  # bump when detect_symmetries changes what it finds


def geometric_symmetry_transforms(
    vertices: np.ndarray, faces: np.ndarray, mesh_hash: str, continuous_steps: int = 36
) -> np.ndarray:
    """The shape's own symmetries (`detect_symmetries`) as (K, 4, 4) transforms, identity first, continuous
    axes in `continuous_steps` steps; cached on disk by mesh content (detection takes 0.7-2.5 s an
    object)."""

    def compute() -> dict[str, np.ndarray]:
        discrete, continuous = detect_symmetries(vertices, faces)
        return {
            "discrete": np.asarray(discrete, dtype=np.float64).reshape(-1, 4, 4),
            "axes": np.array([c.axis for c in continuous], dtype=np.float64).reshape(-1, 3),
            "offsets": np.array([c.offset for c in continuous], dtype=np.float64).reshape(-1, 3),
        }

    data = cache.cached("symmetries", f"{mesh_hash}-{GEOMETRIC_SYMMETRY_VERSION}", compute)
    continuous = [
        ContinuousSymmetry(tuple(a), tuple(o)) for a, o in zip(data["axes"], data["offsets"], strict=True)
    ]
    return symmetry_transforms(data["discrete"], continuous, continuous_steps)
