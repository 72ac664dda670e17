"""A part's visible surface, sampled densely once and cached on disk: what pose verification compares
a posed model with (MatchU's 3D, colour and free-space terms and its ICP)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from binpick.objects import cache, geometry

if TYPE_CHECKING:
    from binpick.objects.model import ObjectModel


@dataclass(frozen=True)
class SurfaceSample:
    """Points on the object surface in the object frame: the CAD cloud P of MatchU.

    Attributes:
        points: (N, 3) metres.
        normals: (N, 3) unit, outward for consistently wound meshes.
        colors: (N, 3) float in [0, 1], from the texture.
    """

    points: np.ndarray  # (N, 3) metres
    normals: np.ndarray  # (N, 3) unit, outward for consistently wound meshes
    colors: np.ndarray  # (N, 3) float in [0, 1]


VISIBLE_SURFACE_POINTS = 16384
VISIBLE_SURFACE_VERSION = 1  # bump when the sampling changes what it returns


def appearance_key(model: ObjectModel) -> str:
    """Content hash of the geometry and the texture as mapped onto it (ketchup and green_ketchup share
    a mesh, not their colours)."""
    digest = hashlib.sha256(model.mesh_hash.encode())
    digest.update(np.ascontiguousarray(model.face_uvs, dtype=np.float32).tobytes())
    digest.update(np.ascontiguousarray(model.texture, dtype=np.uint8).tobytes())
    return digest.hexdigest()[:40]


def _sample_outside(
    model: ObjectModel, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-uniform samples kept where `seen_from_outside`, drawn until there are `n` (up to four
    rounds, each at most 16 n: a part seen from almost nowhere ends with fewer)."""
    scene = geometry.raycasting_scene(model.vertices, model.faces, model.mesh_hash)
    size = float(np.ptp(model.vertices, axis=0).max())
    kept: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    have, draw = 0, n
    for _ in range(4):
        sample = model.sample_surface(draw, rng)
        seen = geometry.seen_from_outside(scene, size, sample.points, sample.normals, rng)
        kept.append((sample.points[seen], sample.normals[seen], sample.colors[seen]))
        have += int(seen.sum())
        if have >= n:
            break
        # enough for what is missing at the share seen so far
        draw = int(min(np.ceil((n - have) * draw / max(int(seen.sum()), 1) * 1.2), 16 * n))
    points, normals, colors = (np.concatenate(column)[:n] for column in zip(*kept, strict=True))
    return points, normals, colors


def visible_surface(model: ObjectModel, n: int = VISIBLE_SURFACE_POINTS) -> SurfaceSample:
    """`n` area-uniform samples (points, normals, colours) of the surface a camera outside the part can
    see, in random order (any first k of them are a uniform sample too); seeded by the content, so every
    machine draws the same ones. A CAD model's inside (a book's pages) is left out: no depth image shows
    it, and a verification that counts it rewards poses that put observed points on it."""
    key = f"{appearance_key(model)}-{n}-{VISIBLE_SURFACE_VERSION}"

    def compute() -> dict[str, np.ndarray]:
        rng = np.random.default_rng(int(model.mesh_hash[:12], 16))
        points, normals, colors = _sample_outside(model, n, rng)
        return {"points": points, "normals": normals, "colors": colors}

    data = cache.cached("surface", key, compute)
    return SurfaceSample(points=data["points"], normals=data["normals"], colors=data["colors"])
