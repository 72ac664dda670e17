"""ObjectModel: one rigid object as the rest of the testbed sees it (mesh in metres, texture, metadata)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from binpick.objects import geometry
from binpick.objects.collision import collision_parts
from binpick.objects.surface import SurfaceSample, visible_surface
from binpick.objects.symmetry import ContinuousSymmetry, symmetry_transforms

if TYPE_CHECKING:
    import trimesh


@dataclass(eq=False)
class ObjectModel:
    """A rigid object: textured triangle mesh in metres, in an object frame centred on its bounding box.

    Texture coordinates follow MuJoCo's convention: u -> column, v -> row counted from the top row of
    `texture`. Every object has exactly one texture (vertex colours and multi-material meshes are baked
    into one at load), so the renderer and the CAD cloud always agree on colour.

    Attributes:
        name: the object's name (a catalogue's, a split's, or `proc-N`).
        source: where it came from (a mesh file, a package, `procedural`).
        vertices: (V, 3) float64, metres.
        faces: (F, 3) int64.
        face_uvs: (F, 3, 2) float32 texture coordinates of each face's corners.
        texture: (H, W, 3) uint8.
        mass: kg.
        symmetries_discrete: (K, 4, 4) the discrete symmetries (BOP models_info).
        symmetries_continuous: the continuous ones (an axis through an offset).
        friction: the sliding friction coefficient the physics uses.
        metadata: anything else the loader knew (units, the catalogue entry, its suction cup).
    """

    name: str
    source: str
    vertices: np.ndarray  # (V, 3) float64, metres
    faces: np.ndarray  # (F, 3) int64
    face_uvs: np.ndarray  # (F, 3, 2) float32
    texture: np.ndarray  # (H, W, 3) uint8
    mass: float = 0.2  # kg
    symmetries_discrete: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    symmetries_continuous: tuple[ContinuousSymmetry, ...] = ()
    friction: float = 0.9
    metadata: dict = field(default_factory=dict)

    # ---- geometry -------------------------------------------------------------------------------
    @cached_property
    def mesh_hash(self) -> str:
        """Content hash of the geometry: keys the collision and grasp caches, proves split disjointness."""
        return geometry.mesh_hash(self.vertices, self.faces)

    @cached_property
    def diameter(self) -> float:
        """Largest vertex-to-vertex distance in metres (BOP diameter)."""
        return geometry.diameter(self.vertices)

    @property
    def bbox_min(self) -> np.ndarray:
        """(3,) the corner of the bounding box with the smallest coordinates, metres."""
        return self.vertices.min(axis=0)

    @property
    def bbox_size(self) -> np.ndarray:
        """(3,) the bounding box's extents, metres."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(F, 3) unit face normals."""
        return geometry.face_areas_normals(self.vertices, self.faces)[1]

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """Area-weighted vertex normals."""
        areas, normals = geometry.face_areas_normals(self.vertices, self.faces)
        acc = np.zeros_like(self.vertices)
        for corner in range(3):
            np.add.at(acc, self.faces[:, corner], normals * areas[:, None])
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 0)

    def sample_surface(self, n: int, rng: np.random.Generator) -> SurfaceSample:
        """Area-uniform surface points with their normals and texture colours.

        Args:
            n: how many.
            rng: the generator they are drawn from.
        """
        points, normals, colors = geometry.sample_surface(
            self.vertices, self.faces, n, rng, self.face_uvs, self.texture
        )
        assert colors is not None
        return SurfaceSample(points=points, normals=normals, colors=colors)

    def to_trimesh(self) -> trimesh.Trimesh:
        """Untextured trimesh copy of the geometry (for ray casts, containment, export)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    # ---- symmetries -----------------------------------------------------------------------------
    def symmetry_transforms(self, continuous_steps: int = 36) -> np.ndarray:
        """All symmetry transforms as (K, 4, 4), identity first; continuous axes discretised.

        Follows BOP: every combination of a discretised continuous rotation with each discrete
        symmetry (and the identity).

        Args:
            continuous_steps: the rotations each continuous axis is discretised into.
        """
        return symmetry_transforms(self.symmetries_discrete, self.symmetries_continuous, continuous_steps)

    # ---- annotations computed once and cached on disk -------------------------------------------
    @cached_property
    def collision_parts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Convex parts (vertices, faces) approximating the object, for physics."""
        return collision_parts(self)

    @cached_property
    def visible_surface(self) -> SurfaceSample:
        """Dense samples of the surface a camera can see (`objects.surface.visible_surface`), for pose
        verification."""
        return visible_surface(self)

    def __repr__(self) -> str:
        return (
            f"ObjectModel({self.name!r}, source={self.source!r}, faces={len(self.faces)}, "
            f"diameter={self.diameter * 1000:.1f} mm)"
        )
