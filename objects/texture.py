"""Turning the many ways meshes carry colour into the one the testbed uses: a texture with face UVs."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MAX_TEXTURE_SIZE = 1024


@dataclass
class TexturedPart:
    """A piece of mesh with its own texture (UVs in MuJoCo's convention, row 0 at the top)."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    face_uvs: np.ndarray  # (F, 3, 2)
    texture: np.ndarray  # (H, W, 3) uint8


def limit_size(texture: np.ndarray, max_size: int = MAX_TEXTURE_SIZE) -> np.ndarray:
    """Downscale a texture so its longer side is at most `max_size` (area interpolation)."""
    height, width = texture.shape[:2]
    scale = max_size / max(height, width)
    if scale >= 1:
        return texture
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    return cv2.resize(texture, size, interpolation=cv2.INTER_AREA)


def solid_texture(rgb: np.ndarray, size: int = 4) -> np.ndarray:
    """A tiny uniform texture of colour `rgb` (floats in [0, 1] or uint8)."""
    colour = np.asarray(rgb, dtype=np.float64)
    if colour.max() > 1.0:
        colour = colour / 255.0
    return np.full((size, size, 3), np.round(colour[:3] * 255), dtype=np.uint8)


def uniform_uvs(n_faces: int) -> np.ndarray:
    """Face UVs that all sit in the middle of the texture."""
    return np.full((n_faces, 3, 2), 0.5, dtype=np.float32)


def box_projection_uvs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face UVs that project an image onto each face along its dominant normal axis, the bounding box's
    side mapped to the whole image: a decal on every side, for meshes (STL) that carry no UVs."""
    corners = vertices[faces]  # (F, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    axis = np.argmax(np.abs(normals), axis=1)
    low, span = vertices.min(axis=0), np.maximum(np.ptp(vertices, axis=0), 1e-9)
    unit = (corners - low) / span  # (F, 3, 3) in [0, 1]
    other = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # the two axes of each face's projection plane
    uvs = np.take_along_axis(unit, np.broadcast_to(other[:, None, :], (len(faces), 3, 2)), axis=2)
    uvs[..., 1] = 1.0 - uvs[..., 1]  # the image upright (row 0 at the top) on the upward axis
    return uvs.astype(np.float32)


def read_texture_image(path) -> np.ndarray:
    """An image file as an RGB uint8 texture (at most MAX_TEXTURE_SIZE a side); ValueError if unreadable."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"'{path}' is not an image OpenCV can read (PNG, JPEG, BMP, TIFF, ...)")
    return limit_size(np.ascontiguousarray(image[..., ::-1]))


def bake_face_colors(face_colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A texture with one flat cell per face and UVs pointing into each face's cell.

    Used for vertex- or face-coloured meshes, which MuJoCo cannot render directly.
    """
    n_faces = len(face_colors)
    side = int(np.ceil(np.sqrt(n_faces)))
    cell = 4 if side * 4 <= 2048 else 2
    grid = np.zeros((side * side, 3), dtype=np.uint8)
    grid[:n_faces] = face_colors[:, :3]
    texture = np.repeat(np.repeat(grid.reshape(side, side, 3), cell, axis=0), cell, axis=1)
    index = np.arange(n_faces)
    centre = np.stack([(index % side + 0.5) / side, (index // side + 0.5) / side], axis=1)
    return texture, np.repeat(centre[:, None, :], 3, axis=1).astype(np.float32)


def merge_parts(parts: list[TexturedPart]) -> TexturedPart:
    """One mesh with one texture atlas: part textures stacked vertically, UVs remapped into their rows.

    UVs are wrapped into [0, 1) first; atlas rows share a common width.
    """
    if len(parts) == 1:
        part = parts[0]
        return TexturedPart(part.vertices, part.faces, part.face_uvs, limit_size(part.texture))
    width = min(MAX_TEXTURE_SIZE, max(p.texture.shape[1] for p in parts))
    per_part = max(8, MAX_TEXTURE_SIZE // len(parts)) if len(parts) > 2 else width
    tiles = [cv2.resize(p.texture, (width, per_part), interpolation=cv2.INTER_AREA) for p in parts]
    atlas = np.concatenate(tiles, axis=0)
    vertices, faces, uvs, offset = [], [], [], 0
    for i, part in enumerate(parts):
        uv = part.face_uvs.astype(np.float64)
        # wrap into [0,1): keep 1.0 itself (a common edge value) at the tile's last row
        uv = np.where((uv >= 0) & (uv <= 1), uv, np.mod(uv, 1.0))
        uv[..., 1] = (np.clip(uv[..., 1], 0, 1) * (per_part - 1) + 0.5 + i * per_part) / atlas.shape[0]
        uvs.append(uv.astype(np.float32))
        vertices.append(part.vertices)
        faces.append(part.faces + offset)
        offset += len(part.vertices)
    return TexturedPart(np.concatenate(vertices), np.concatenate(faces), np.concatenate(uvs), atlas)
