"""Convex collision parts by V-HACD (vhacdx), cached by mesh content; convex hull as the fallback."""

from __future__ import annotations

import logging
import warnings
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from binpick.objects import cache

if TYPE_CHECKING:
    from binpick.objects.model import ObjectModel

logger = logging.getLogger(__name__)

# Bump when the parameters change: it is part of the cache key.
DECOMPOSITION_VERSION = "vhacd-v1"
VHACD_PARAMS = {
    "maxConvexHulls": 12,
    "resolution": 40_000,
    "maxNumVerticesPerCH": 48,
    "minimumVolumePercentErrorAllowed": 2.0,
    "maxRecursionDepth": 8,
}


class DecompositionWarning(UserWarning):
    """Convex decomposition failed and the convex hull is used instead."""


def _convex_hull(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hull = trimesh.Trimesh(vertices, process=False).convex_hull
    return np.asarray(hull.vertices), np.asarray(hull.faces)


def decompose(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Convex parts of a mesh; falls back to its convex hull (with a warning) if V-HACD fails."""
    from vhacdx import compute_vhacd

    try:
        flat_faces = np.column_stack((np.full(len(faces), 3), faces)).ravel().astype(np.uint32)
        parts = compute_vhacd(np.asarray(vertices, dtype=np.float64), flat_faces, **VHACD_PARAMS)
        parts = [
            (np.asarray(v), np.asarray(f, dtype=np.int64).reshape(-1, 3)) for v, f in parts if len(v) >= 4
        ]
        if not parts:
            raise RuntimeError("V-HACD returned no part with at least 4 vertices")
        return parts
    except Exception as error:
        warnings.warn(
            f"convex decomposition failed ({error}); using the convex hull",
            DecompositionWarning,
            stacklevel=2,
        )
        return [_convex_hull(vertices)]


def _pack(parts: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    counts = np.array([[len(v), len(f)] for v, f in parts], dtype=np.int64)
    return {
        "counts": counts,
        "vertices": np.concatenate([v for v, _ in parts]).astype(np.float64),
        "faces": np.concatenate([f for _, f in parts]).astype(np.int64),
    }


def _unpack(data: dict[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    parts, v0, f0 = [], 0, 0
    for nv, nf in data["counts"]:
        parts.append((data["vertices"][v0 : v0 + nv], data["faces"][f0 : f0 + nf]))
        v0, f0 = v0 + nv, f0 + nf
    return parts


def nearly_convex(vertices: np.ndarray, faces: np.ndarray, tolerance: float = 0.03) -> bool:
    """A closed mesh whose volume is within `tolerance` of its convex hull's: the hull is exact enough."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if not mesh.is_watertight:
        return False
    hull_volume = mesh.convex_hull.volume
    return hull_volume > 0 and abs(mesh.volume) >= (1 - tolerance) * hull_volume


def convex_parts(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The convex hull for (nearly) convex closed meshes, else a V-HACD decomposition."""
    if nearly_convex(vertices, faces):
        return [_convex_hull(vertices)]
    return decompose(vertices, faces)


def collision_parts(model: ObjectModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cached convex parts of `model` (object frame, metres)."""
    key = f"{model.mesh_hash}-{DECOMPOSITION_VERSION}"
    data = cache.cached("collision", key, lambda: _pack(convex_parts(model.vertices, model.faces)))
    parts = [part for part in _unpack(data) if _solid(part[0])]
    return parts or [_convex_hull(model.vertices)]


def _solid(vertices: np.ndarray, min_thickness: float = 1e-5) -> bool:
    """Whether a part spans three dimensions (MuJoCo cannot build the hull of a flat one): its thinnest
    principal extent is at least `min_thickness` metres."""
    centred = vertices - vertices.mean(axis=0)
    return bool(
        len(vertices) >= 4
        and np.linalg.svd(centred, compute_uv=False)[-1] / np.sqrt(len(vertices)) >= min_thickness
    )
