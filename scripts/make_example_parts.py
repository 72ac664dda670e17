"""Write the example catalogue's parts (objects/examples/parts/*.stl, millimetres): industrial-style
parts made here from profiles, so that "bring your own parts" has parts to bring.

Run: .venv/bin/python scripts/make_example_parts.py   (rewrites the STL files; the catalogue.toml beside
them is written by hand)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts"


def revolved(profile: list[tuple[float, float]], sections: int = 48) -> trimesh.Trimesh:
    """A solid of revolution about z from a (radius, z) profile that starts and ends on the axis."""
    return trimesh.creation.revolve(np.array(profile, dtype=np.float64), sections=sections)


def extruded(outline: list[tuple[float, float]], height: float) -> trimesh.Trimesh:
    """A prism: a simple polygon (counter-clockwise, mm) in the xy-plane extruded along z by `height`."""
    ring = np.array(outline, dtype=np.float64)
    n = len(ring)
    bottom = np.column_stack([ring, np.zeros(n)])
    top = np.column_stack([ring, np.full(n, height)])
    vertices = np.vstack([bottom, top])
    triangles = _ear_clip(ring)
    faces = [t[::-1] for t in triangles] + [[a + n, b + n, c + n] for a, b, c in triangles]
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, j + n], [i, j + n, i + n]]
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=True)
    mesh.fix_normals()
    return mesh


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _ear_clip(ring: np.ndarray) -> list[list[int]]:
    """Triangles of a simple counter-clockwise polygon (ear clipping; the outlines here are small)."""
    index = list(range(len(ring)))
    triangles = []

    def inside(p, a, b, c) -> bool:
        d1 = _cross(b - a, p - a)
        d2 = _cross(c - b, p - b)
        d3 = _cross(a - c, p - c)
        return d1 >= 0 and d2 >= 0 and d3 >= 0

    while len(index) > 3:
        for k in range(len(index)):
            i, j, m = index[k - 1], index[k], index[(k + 1) % len(index)]
            a, b, c = ring[i], ring[j], ring[m]
            if _cross(b - a, c - b) <= 0:
                continue  # reflex corner
            if any(inside(ring[q], a, b, c) for q in index if q not in (i, j, m)):
                continue
            triangles.append([i, j, m])
            index.pop(k)
            break
    triangles.append(index)
    return triangles


def parts() -> dict[str, trimesh.Trimesh]:
    return {
        # an L bracket: 50 x 35 mm legs, 6 mm thick, 30 mm wide
        "bracket": extruded([(0, 0), (50, 0), (50, 6), (6, 6), (6, 35), (0, 35)], 30.0),
        # a flange: 64 mm disc, 8 mm thick, with a 32 mm hub 22 mm high
        "flange": revolved([(0, 0), (32, 0), (32, 8), (16, 8), (16, 30), (0, 30)]),
        # a pin: 12 mm shaft, 60 mm long, with an 18 mm head
        "pin": revolved([(0, 0), (6, 0), (6, 52), (9, 52), (9, 60), (0, 60)], sections=32),
        # a hexagonal spacer: 30 mm across corners, 40 mm long
        "hex_spacer": trimesh.creation.cylinder(radius=15.0, height=40.0, sections=6),
        # a T-slot block: 40 x 40 mm T profile, 24 mm thick
        "t_block": extruded(
            [(0, 0), (14, 0), (14, 26), (40, 26), (40, 40), (-26, 40), (-26, 26), (0, 26)], 24.0
        ),
    }


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, mesh in parts().items():
        assert mesh.is_watertight, name
        path = OUT / f"{name}.stl"
        mesh.export(path)
        print(f"{path}: {len(mesh.faces)} faces, extents {np.round(mesh.extents, 1)} mm")


if __name__ == "__main__":
    main()
