"""Binary PLY writer for textured models in the BOP layout (millimetres, per-corner UVs, colours)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from binpick.objects.geometry import sample_texture
from binpick.objects.model import ObjectModel


def write_textured_ply(model: ObjectModel, path: Path, scale: float = 1000.0) -> Path:
    """Write `model` as a binary PLY with vertices split per face corner, normals, texture UVs and colours.

    Vertices are multiplied by `scale` (metres -> millimetres by default). The texture goes beside the
    PLY as a PNG named in a `TextureFile` comment; UVs use the OpenGL convention (v up), as BOP does.
    """
    import cv2

    path = Path(path)
    texture_name = path.with_suffix(".png").name
    cv2.imwrite(str(path.with_suffix(".png")), model.texture[..., ::-1])
    corners = model.faces.reshape(-1)
    n = len(corners)
    uv = model.face_uvs.reshape(-1, 2).astype(np.float64)
    colours = np.round(sample_texture(model.texture, uv) * 255).astype(np.uint8)
    normals = np.repeat(model.face_normals, 3, axis=0)
    vertex = np.zeros(
        n,
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("nx", "<f4"),
            ("ny", "<f4"),
            ("nz", "<f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("texture_u", "<f4"),
            ("texture_v", "<f4"),
        ],
    )
    positions = model.vertices[corners] * scale
    vertex["x"], vertex["y"], vertex["z"] = positions.T
    vertex["nx"], vertex["ny"], vertex["nz"] = normals.T
    vertex["red"], vertex["green"], vertex["blue"] = colours.T
    vertex["texture_u"], vertex["texture_v"] = uv[:, 0], 1.0 - uv[:, 1]
    face = np.zeros(len(model.faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face["n"] = 3
    face["v"] = np.arange(n, dtype=np.int32).reshape(-1, 3)
    header = (
        "\n".join(
            [
                "ply",
                "format binary_little_endian 1.0",
                f"comment TextureFile {texture_name}",
                f"element vertex {n}",
                *[f"property float {p}" for p in ("x", "y", "z", "nx", "ny", "nz")],
                *[f"property uchar {p}" for p in ("red", "green", "blue")],
                "property float texture_u",
                "property float texture_v",
                f"element face {len(model.faces)}",
                "property list uchar int vertex_indices",
                "end_header",
            ]
        )
        + "\n"
    )
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(vertex.tobytes())
        handle.write(face.tobytes())
    return path
