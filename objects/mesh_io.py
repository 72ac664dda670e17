"""Loading a user's mesh file (OBJ, PLY, STL, GLB, ...) into an ObjectModel through trimesh.

Units are declared (`units="mm"`) or detected from the size; a detected unit is logged, never guessed
silently, and a size that fits no unit is an error.
"""

from __future__ import annotations

import logging
import os
import re
import struct
from pathlib import Path

import numpy as np
import trimesh

from binpick.objects import texture as tex
from binpick.objects.errors import ObjectLoadError
from binpick.objects.model import ObjectModel

logger = logging.getLogger(__name__)

SUPPORTED_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# An object the testbed can drop in a bin: its largest extent in metres must lie in this range.
MIN_EXTENT_M = 0.01
MAX_EXTENT_M = 0.5
DEFAULT_DENSITY = 300.0  # kg/m^3 over the convex hull volume: light household goods
# The most faces a part's mesh may have (the largest shipped scan has about 18,000): a bigger mesh is
# refused before it is read, as far as its header tells (binary STL, PLY), else by its file size, and
# after reading. BINPICK_MAX_MESH_FACES raises (or lowers) the limit.
DEFAULT_MAX_FACES = 500_000
MAX_FACES_VARIABLE = "BINPICK_MAX_MESH_FACES"
BYTES_PER_FACE_AT_MOST = 1024  # more than any mesh format spends per face, its vertices included


def max_faces() -> int:
    """The face limit in force: BINPICK_MAX_MESH_FACES, else DEFAULT_MAX_FACES."""
    text = os.environ.get(MAX_FACES_VARIABLE, "").strip()
    if not text:
        return DEFAULT_MAX_FACES
    try:
        limit = int(text)
    except ValueError:
        raise ObjectLoadError(f"{MAX_FACES_VARIABLE}={text!r} is not a whole number of faces") from None
    if limit < 1:
        raise ObjectLoadError(f"{MAX_FACES_VARIABLE}={text!r} must be at least 1")
    return limit


def declared_faces(path: Path) -> int | None:
    """The face count a mesh file's header declares (binary STL, PLY), without reading the rest."""
    suffix = path.suffix.lower()
    with open(path, "rb") as handle:
        head = handle.read(4096)
    if suffix == ".stl" and not head.lstrip().lower().startswith(b"solid") and len(head) >= 84:
        return int(struct.unpack("<I", head[80:84])[0])
    if suffix == ".ply":
        match = re.search(rb"element\s+face\s+(\d+)", head)
        return int(match.group(1)) if match else None
    return None


def check_size(path: Path) -> None:
    """Raise ObjectLoadError for a mesh file with more faces than the limit, before it is read."""
    limit = max_faces()
    declared = declared_faces(path)
    if declared is not None and declared > limit:
        raise ObjectLoadError(
            f"mesh file '{path.name}' declares {declared:,} faces, more than the limit of {limit:,}; "
            f"simplify it (e.g. trimesh's simplify_quadric_decimation) or raise {MAX_FACES_VARIABLE}"
        )
    size = path.stat().st_size
    if size > limit * BYTES_PER_FACE_AT_MOST:
        raise ObjectLoadError(
            f"mesh file '{path.name}' is {size:,} bytes, more than a mesh of {limit:,} faces can be; "
            f"simplify it or raise {MAX_FACES_VARIABLE}"
        )


def detect_units(max_extent: float) -> str:
    """The unit in which a mesh of this raw size is a plausible bin-picking object."""
    for unit in ("m", "mm", "cm"):
        size_m = max_extent * UNIT_SCALE[unit]
        if MIN_EXTENT_M <= size_m <= MAX_EXTENT_M:
            return unit
    raise ObjectLoadError(
        f"mesh size {max_extent:g} (largest extent, file units) fits no unit: in metres, centimetres "
        f"or millimetres it is not between {MIN_EXTENT_M} and {MAX_EXTENT_M} m; pass units= explicitly"
    )


def _as_single_mesh(loaded: trimesh.Trimesh | trimesh.Scene, path: Path) -> list[trimesh.Trimesh]:
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
    elif isinstance(loaded, trimesh.Trimesh):
        meshes = [loaded]
    elif isinstance(loaded, trimesh.PointCloud):
        raise ObjectLoadError(f"mesh '{path.name}' has 0 faces (only {len(loaded.vertices)} points)")
    else:
        raise ObjectLoadError(f"'{path}' holds a {type(loaded).__name__}, not a triangle mesh")
    if not meshes:
        raise ObjectLoadError(f"mesh '{path.name}' has 0 faces")
    return meshes


def _textured_part(mesh: trimesh.Trimesh) -> tex.TexturedPart:
    """Colour of one trimesh as a TexturedPart (texture, vertex colours, face colours or grey)."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.TextureVisuals) and visual.uv is not None:
        image = getattr(visual.material, "image", None)
        if image is None and hasattr(visual.material, "baseColorTexture"):
            image = visual.material.baseColorTexture
        if image is not None:
            texture = np.asarray(image.convert("RGB"))
            uv = np.asarray(visual.uv, dtype=np.float32)[faces]
            uv[..., 1] = 1.0 - uv[..., 1]  # OBJ/glTF-style v (up) -> row from the top
            return tex.TexturedPart(vertices, faces, uv, texture)
        colour = np.asarray(getattr(visual.material, "main_color", [180, 180, 180, 255]))
        return tex.TexturedPart(vertices, faces, tex.uniform_uvs(len(faces)), tex.solid_texture(colour))
    if isinstance(visual, trimesh.visual.ColorVisuals) and visual.defined:
        face_colors = np.asarray(visual.face_colors)[:, :3]
        if len(np.unique(face_colors, axis=0)) == 1:
            return tex.TexturedPart(
                vertices, faces, tex.uniform_uvs(len(faces)), tex.solid_texture(face_colors[0])
            )
        texture, uvs = tex.bake_face_colors(face_colors)
        return tex.TexturedPart(vertices, faces, uvs, texture)
    return tex.TexturedPart(vertices, faces, tex.uniform_uvs(len(faces)), tex.solid_texture([0.7, 0.7, 0.7]))


def validate_geometry(vertices: np.ndarray, faces: np.ndarray, label: str) -> None:
    """Raise ObjectLoadError for empty, non-finite or flat meshes."""
    if len(faces) == 0 or len(vertices) == 0:
        raise ObjectLoadError(f"mesh '{label}' has 0 faces")
    if not np.all(np.isfinite(vertices)):
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise ObjectLoadError(f"mesh '{label}' has {bad} vertices with NaN or infinite coordinates")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectLoadError(f"mesh '{label}' has face indices outside its {len(vertices)} vertices")
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    if np.sort(extent)[0] <= 1e-9 * max(float(extent.max()), 1e-12):
        raise ObjectLoadError(
            f"mesh '{label}' has zero volume (flat: extents {np.round(extent, 6).tolist()}); "
            "a rigid object needs thickness in all three axes"
        )


def check_extent(vertices_m: np.ndarray, label: str) -> None:
    """Raise ObjectLoadError when the size in metres is outside what a bin holds and a hand grasps."""
    largest = float((vertices_m.max(axis=0) - vertices_m.min(axis=0)).max())
    if not MIN_EXTENT_M <= largest <= MAX_EXTENT_M:
        raise ObjectLoadError(
            f"mesh '{label}' is {largest:.4g} m across after unit conversion; expected "
            f"{MIN_EXTENT_M} to {MAX_EXTENT_M} m (wrong units? pass units='mm', 'cm' or 'm')"
        )


def hull_mass(vertices: np.ndarray, density: float = DEFAULT_DENSITY) -> float:
    """Mass estimate from the convex hull volume, clamped to 20 g .. 1.5 kg."""
    try:
        volume = float(trimesh.Trimesh(vertices, process=False).convex_hull.volume)
    except Exception:
        volume = 0.0
    return float(np.clip(volume * density, 0.02, 1.5))


def model_from_part(
    part: tex.TexturedPart, name: str, source: str, recentre: bool = True, **kwargs: object
) -> ObjectModel:
    """ObjectModel from a merged textured part: merges duplicate vertices and centres on the bounding box."""
    vertices = np.asarray(part.vertices, dtype=np.float64)
    faces = np.asarray(part.faces, dtype=np.int64)
    # Merge duplicate positions (scans arrive as unshared face corners); UVs stay per face corner.
    unique, inverse = np.unique(np.round(vertices, 9), axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces, face_uvs = faces[keep], part.face_uvs[keep]
    vertices = unique
    if recentre:
        vertices = vertices - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    kwargs.setdefault("mass", hull_mass(vertices))
    return ObjectModel(
        name=name,
        source=source,
        vertices=vertices,
        faces=faces,
        face_uvs=np.asarray(face_uvs, dtype=np.float32),
        texture=np.ascontiguousarray(part.texture[..., :3]),
        **kwargs,  # type: ignore[arg-type]
    )


def load_mesh_file(
    path: str | Path, units: str | None = None, name: str | None = None, recentre: bool = True
) -> ObjectModel:
    """Load a mesh file as an ObjectModel in metres.

    Args:
        path: an STL, OBJ, PLY, GLB/GLTF or OFF file (`SUPPORTED_SUFFIXES`).
        units: "m", "cm" or "mm"; None detects it from the size and logs what it chose.
        name: the object's name (default: the file's stem).
        recentre: move the object frame to the bounding-box centre; keep the file's frame (False) when
            poses given in it must stay valid, as for BOP models.

    Raises:
        ObjectLoadError: a missing, unsupported, malformed or oversized file.
    """
    path = Path(path)
    if not path.exists():
        raise ObjectLoadError(f"mesh file '{path}' does not exist")
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise ObjectLoadError(
            f"mesh file '{path.name}' has unsupported format '{path.suffix}'; "
            f"supported: {', '.join(SUPPORTED_SUFFIXES)}"
        )
    if units is not None and units not in UNIT_SCALE:
        raise ObjectLoadError(f"units '{units}' unknown; use one of {sorted(UNIT_SCALE)}")
    check_size(path)
    try:
        loaded = trimesh.load(path, process=False)
    except Exception as error:
        raise ObjectLoadError(f"mesh file '{path.name}' could not be read: {error}") from error
    meshes = _as_single_mesh(loaded, path)
    faces = sum(len(m.faces) for m in meshes)
    if faces > max_faces():
        raise ObjectLoadError(
            f"mesh '{path.name}' has {faces:,} faces, more than the limit of {max_faces():,}; simplify it or "
            f"raise {MAX_FACES_VARIABLE}"
        )
    parts = [_textured_part(m) for m in meshes if len(m.faces) > 0]
    if not parts:
        raise ObjectLoadError(f"mesh '{path.name}' has 0 faces")
    merged = tex.merge_parts(parts)
    validate_geometry(merged.vertices, merged.faces, path.name)
    raw_extent = float((merged.vertices.max(axis=0) - merged.vertices.min(axis=0)).max())
    if units is None:
        units = detect_units(raw_extent)
        logger.info("mesh '%s': units detected as '%s' (largest extent %g)", path.name, units, raw_extent)
    merged.vertices = merged.vertices * UNIT_SCALE[units]
    check_extent(merged.vertices, path.name)
    return model_from_part(
        merged,
        name=name or path.stem,
        source="file",
        recentre=recentre,
        metadata={"path": str(path), "units": units},
    )
