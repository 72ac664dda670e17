"""Write a validation catalogue of parts that nothing in binpick was tuned on when they were made: six
STL meshes in metres with no density given (the catalogue's default applies), as a user's first
catalogue would be. The grasp stack is tuned on these and on the example parts; its figures are then
checked on other parts.

Run: .venv/bin/python scripts/make_validation_parts.py [--out runs/validation_parts]
Then: binpick eval --catalogue runs/validation_parts/catalogue.toml --estimators oracle --segmenter gt ...
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh


def parts() -> dict[str, trimesh.Trimesh]:
    tube = trimesh.creation.annulus(r_min=0.015, r_max=0.02, height=0.10, sections=40)
    wedge = trimesh.Trimesh(
        vertices=np.array(
            [[0, 0, 0], [0.08, 0, 0], [0, 0.06, 0], [0, 0, 0.04], [0.08, 0, 0.04], [0, 0.06, 0.04]],
            dtype=np.float64,
        ),
        faces=np.array(
            [[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]]
        ),
    )
    wedge.fix_normals()
    return {
        "flat_box": trimesh.creation.box(extents=(0.12, 0.08, 0.03)),  # 30 mm thick, wider than the hand
        "carton": trimesh.creation.box(extents=(0.16, 0.10, 0.07)),
        "bottle": trimesh.creation.cylinder(radius=0.035, height=0.16, sections=48),
        "tube": tube,
        "wedge": wedge,
        "disc": trimesh.creation.cylinder(radius=0.04, height=0.012, sections=48),  # thin and flat
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("runs/validation_parts"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    lines = ["# Validation parts (scripts/make_validation_parts.py): metres, default density.", ""]
    for name, mesh in parts().items():
        mesh.export(args.out / f"{name}.stl")
        lines += ["[[object]]", f'name = "{name}"', f'mesh = "{name}.stl"', 'units = "m"', ""]
    (args.out / "catalogue.toml").write_text("\n".join(lines))
    print(f"wrote {len(parts())} parts and catalogue.toml to {args.out}")


if __name__ == "__main__":
    main()
