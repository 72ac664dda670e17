"""A user's catalogue of parts: a folder of meshes, a TOML or JSON file that describes each part, or the
models of a BOP dataset (`bop:DIR`). Catalogues are used wherever a split is: scenes draw their objects
from one, and every other part of the testbed takes the `ObjectModel`s it gives.

A catalogue file lists one table per part (TOML `[[object]]`, or a JSON list under "objects"):

    [[object]]
    name = "bracket"          # unique: letters, digits, _ - . (no leading dot); defaults to the file's stem
    mesh = "bracket.stl"      # relative to the catalogue file, inside its folder
    units = "mm"              # "m", "cm" or "mm"; detected from the size when left out
    color = [180, 185, 190]   # RGB 0-255 for a mesh without texture (default: its own colour, or grey)
    texture = "label.png"     # or an image file, projected onto each side of the part's bounding box
                              # (a mesh file with its own textured UVs, OBJ+MTL or glTF, keeps them)
    symmetries = "auto"       # "auto" (from the shape), "none" (default), or BOP-style tables:
                              # {discrete = [[16 numbers, mm], ...], continuous = [{axis = [0,0,1], offset = [0,0,0]}]}
    density = 2700            # kg/m^3 over the convex hull (or mass = 0.12 in kg)
    copies = 4                # exactly this many in every bin (optional) ...
    weight = 1.0              # ... or the relative weight of random draws (default 1)

Mesh and texture files must lie inside the catalogue's folder (symbolic links resolved); set
BINPICK_CATALOGUE_FILES=anywhere to allow absolute paths and files outside it. A part's name becomes
a folder name (`binpick tolerance`), so it is a safe file name.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from binpick.objects.errors import CatalogueError, ObjectLoadError
from binpick.objects.model import ContinuousSymmetry, ObjectModel

BOP_PREFIX = "bop:"
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}")
FILES_ANYWHERE_VARIABLE = "BINPICK_CATALOGUE_FILES"  # "anywhere": files outside the catalogue's folder
CATALOGUE_SUFFIXES = (".toml", ".json")
_KNOWN_KEYS = {
    "name",
    "mesh",
    "units",
    "color",
    "texture",
    "symmetries",
    "density",
    "mass",
    "copies",
    "weight",
}


@dataclass(frozen=True)
class CatalogueEntry:
    """One part: where its mesh is and how to make an ObjectModel of it."""

    name: str
    mesh: Path
    units: str | None = None
    color: tuple[int, int, int] | None = None
    texture: Path | None = None  # an image file projected onto the part (box projection)
    symmetries: str | dict = "none"  # "none", "auto", or BOP-style {"discrete": [...], "continuous": [...]}
    density: float | None = None
    mass: float | None = None
    copies: int | None = None
    weight: float = 1.0
    bop_info: dict | None = None  # the models_info.json entry of a BOP model (millimetres)


@dataclass
class Catalogue:
    """Parts by name, in the order given; `model(name)` loads (and memoises) one."""

    source: str
    entries: dict[str, CatalogueEntry]
    _models: dict[str, ObjectModel] = field(default_factory=dict, repr=False)

    @property
    def names(self) -> list[str]:
        return list(self.entries)

    def model(self, name: str) -> ObjectModel:
        if name not in self.entries:
            raise CatalogueError(f"catalogue {self.source} has no part '{name}'; it has {self.names}")
        if name not in self._models:
            self._models[name] = build_model(self.entries[name], self.source)
        return self._models[name]

    def draw(self, n: int, rng: np.random.Generator) -> list[str]:
        """The names of one bin of `n` objects: every entry's fixed `copies`, then weighted draws (with
        repetition: many copies of one part is the usual bin) for the rest."""
        fixed = [name for name, e in self.entries.items() for _ in range(e.copies or 0)]
        if len(fixed) > n:
            raise CatalogueError(
                f"catalogue {self.source} asks for {len(fixed)} fixed copies per bin, more than the {n} objects"
            )
        free = [name for name, e in self.entries.items() if e.copies is None and e.weight > 0]
        rest = n - len(fixed)
        if rest and not free:
            raise CatalogueError(
                f"catalogue {self.source}: {rest} more objects per bin, but every part has fixed copies"
            )
        drawn: list[str] = []
        if rest:
            weights = np.array([self.entries[name].weight for name in free], dtype=np.float64)
            drawn = [free[int(i)] for i in rng.choice(len(free), size=rest, p=weights / weights.sum())]
        return fixed + drawn


# ---- reading --------------------------------------------------------------------------------------
def is_catalogue_spec(spec: str) -> bool:
    return (
        spec.startswith(BOP_PREFIX) or Path(spec).suffix.lower() in CATALOGUE_SUFFIXES or Path(spec).is_dir()
    )


@cache
def load_catalogue(spec: str) -> Catalogue:
    """The catalogue a path names: `bop:DIR` (a BOP dataset's models/), a folder of mesh files, or a
    `.toml` / `.json` catalogue file. Memoised per process (campaign workers each read it once)."""
    from binpick.objects.mesh_io import SUPPORTED_SUFFIXES

    if spec.startswith(BOP_PREFIX):
        return _bop_catalogue(Path(spec[len(BOP_PREFIX) :]))
    path = Path(spec)
    if not path.exists():
        raise CatalogueError(
            f"catalogue '{spec}' does not exist (a folder of meshes, a .toml or .json file, or bop:DIR)"
        )
    if path.is_dir():
        meshes = sorted(p for p in path.iterdir() if p.suffix.lower() in SUPPORTED_SUFFIXES)
        if not meshes:
            raise CatalogueError(
                f"catalogue folder '{spec}' holds no mesh files ({', '.join(SUPPORTED_SUFFIXES)})"
            )
        return _checked(
            spec,
            [
                CatalogueEntry(
                    p.stem, _contained(Path(p.name), path, f"catalogue '{spec}', part '{p.stem}'", "mesh")
                )
                for p in meshes
            ],
        )
    try:
        raw = (
            tomllib.loads(path.read_text())
            if path.suffix.lower() == ".toml"
            else json.loads(path.read_text())
        )
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CatalogueError(f"catalogue '{spec}' is not valid {path.suffix[1:].upper()}: {error}") from error
    items = raw.get("object", raw.get("objects")) if isinstance(raw, dict) else raw
    if not isinstance(items, list) or not items:
        raise CatalogueError(
            f"catalogue '{spec}' lists no parts: expected [[object]] tables (TOML) or a list under \"objects\" (JSON)"
        )
    return _checked(spec, [_entry(item, k, path.parent, spec) for k, item in enumerate(items)])


def _entry(item: object, index: int, folder: Path, spec: str) -> CatalogueEntry:
    where = f"catalogue '{spec}', entry {index + 1}"
    if not isinstance(item, dict) or "mesh" not in item:
        raise CatalogueError(f'{where}: expected a table with at least `mesh = "file.stl"`, got {item!r}')
    if not isinstance(item["mesh"], str):
        raise CatalogueError(f"{where}: mesh must be a file name, got {item['mesh']!r}")
    unknown = set(item) - _KNOWN_KEYS
    name = str(item.get("name") or Path(item["mesh"]).stem)
    where = f"catalogue '{spec}', part '{name}'"
    if unknown:
        raise CatalogueError(
            f"{where}: unknown keys {sorted(unknown)}; expected some of {sorted(_KNOWN_KEYS)}"
        )
    color = item.get("color")
    if color is not None and (
        not isinstance(color, list)
        or len(color) != 3
        or not all(isinstance(c, int) and 0 <= c <= 255 for c in color)
    ):
        raise CatalogueError(f"{where}: color must be three integers 0-255, got {color!r}")
    texture = item.get("texture")
    if texture is not None and color is not None:
        raise CatalogueError(f"{where}: give a color or a texture, not both")
    if texture is not None:
        if not isinstance(texture, str):
            raise CatalogueError(f"{where}: texture must be an image file name, got {texture!r}")
        texture = _contained(Path(texture), folder, where, "texture")
        if not texture.is_file():
            raise CatalogueError(f"{where}: texture file '{texture}' does not exist")
    symmetries = item.get("symmetries", "none")
    if not (symmetries in ("none", "auto") or isinstance(symmetries, dict)):
        raise CatalogueError(
            f'{where}: symmetries must be "none", "auto" or a BOP-style table, got {symmetries!r}'
        )
    if isinstance(symmetries, dict):
        _check_symmetry_table(symmetries, where)
    copies = item.get("copies")
    if copies is not None and (isinstance(copies, bool) or not isinstance(copies, int) or copies < 0):
        raise CatalogueError(f"{where}: copies must be a whole number >= 0, got {copies!r}")
    weight = item.get("weight", 1.0)
    if not _is_number(weight) or weight < 0:
        raise CatalogueError(f"{where}: weight must be a finite number >= 0, got {weight!r}")
    for key in ("density", "mass"):
        value = item.get(key)
        if value is not None and (not _is_number(value) or value <= 0):
            raise CatalogueError(f"{where}: {key} must be a finite positive number, got {value!r}")
    mesh = _contained(Path(item["mesh"]), folder, where, "mesh")
    return CatalogueEntry(
        name=name,
        mesh=mesh,
        units=item.get("units"),
        color=tuple(color) if color else None,
        texture=texture,
        symmetries=symmetries,
        density=item.get("density"),
        mass=item.get("mass"),
        copies=copies,
        weight=float(weight),
    )


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _contained(path: Path, folder: Path, where: str, what: str) -> Path:
    """`path` (relative to the catalogue's folder) as a file inside that folder, symbolic links
    resolved; anywhere when the user set BINPICK_CATALOGUE_FILES=anywhere."""
    full = path if path.is_absolute() else folder / path
    if os.environ.get(FILES_ANYWHERE_VARIABLE, "").strip().lower() == "anywhere":
        return full
    base = folder.resolve()
    if path.is_absolute() or not full.resolve().is_relative_to(base):
        raise CatalogueError(
            f"{where}: {what} file '{path}' lies outside the catalogue's folder {base} (an absolute path, "
            f"'..' or a symbolic link out of it); set {FILES_ANYWHERE_VARIABLE}=anywhere to allow that"
        )
    return full


def _check_symmetry_table(table: dict, where: str) -> None:
    """A BOP-style symmetry table: `discrete` 4x4 transforms (16 numbers, mm), `continuous` axes."""
    unknown = set(table) - {"discrete", "continuous"}
    if unknown:
        raise CatalogueError(
            f"{where}: symmetries table has unknown keys {sorted(unknown)}; expected discrete, continuous"
        )
    discrete, continuous = table.get("discrete", []), table.get("continuous", [])
    if not isinstance(discrete, list) or not all(
        isinstance(t, list) and len(t) == 16 and all(_is_number(v) for v in t) for t in discrete
    ):
        raise CatalogueError(
            f"{where}: symmetries.discrete must be a list of 4x4 transforms, 16 finite numbers each"
        )
    for transform in discrete:
        rotation = np.asarray(transform, dtype=np.float64).reshape(4, 4)[:3, :3]
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or np.linalg.det(rotation) < 0:
            raise CatalogueError(
                f"{where}: symmetries.discrete holds a transform whose rotation is not a rotation"
            )
    if not isinstance(continuous, list):
        raise CatalogueError(f"{where}: symmetries.continuous must be a list of {{axis, offset}} tables")
    for axis_table in continuous:
        axis = axis_table.get("axis") if isinstance(axis_table, dict) else None
        offset = axis_table.get("offset", [0, 0, 0]) if isinstance(axis_table, dict) else None
        if not (
            isinstance(axis, list)
            and isinstance(offset, list)
            and len(axis) == len(offset) == 3
            and all(_is_number(v) for v in (*axis, *offset))
            and np.linalg.norm(axis) > 1e-9
            and set(axis_table) <= {"axis", "offset"}
        ):
            raise CatalogueError(
                f"{where}: symmetries.continuous entries are {{axis = [x, y, z], offset = [x, y, z]}} "
                f"(finite numbers, a non-zero axis), got {axis_table!r}"
            )


def _checked(spec: str, entries: Sequence[CatalogueEntry]) -> Catalogue:
    by_name: dict[str, CatalogueEntry] = {}
    for entry in entries:
        if not SAFE_NAME.fullmatch(entry.name):
            raise CatalogueError(
                f"catalogue '{spec}': part name '{entry.name}' is not a safe name (letters, digits, _ - . up "
                "to 100 characters, not starting with a dot; it names folders); rename the part or its file"
            )
        if entry.name in by_name:
            raise CatalogueError(
                f"catalogue '{spec}': the name '{entry.name}' is used twice; names must be unique"
            )
        if not entry.mesh.exists():
            raise CatalogueError(
                f"catalogue '{spec}', part '{entry.name}': mesh file '{entry.mesh}' does not exist"
            )
        by_name[entry.name] = entry
    return Catalogue(spec, by_name)


def _bop_catalogue(root: Path) -> Catalogue:
    """Parts from a BOP dataset's `models/`: obj_XXXXXX.ply in millimetres with models_info.json."""
    models = root / "models"
    info_path = models / "models_info.json"
    if not info_path.exists():
        raise CatalogueError(f"bop:{root} has no models/models_info.json: not a BOP dataset root")
    info = {int(k): v for k, v in json.loads(info_path.read_text()).items()}
    names_path = models / "models_names.json"
    names = {int(k): v for k, v in json.loads(names_path.read_text()).items()} if names_path.exists() else {}
    entries = [
        CatalogueEntry(
            names.get(obj_id, f"obj_{obj_id:06d}"),
            models / f"obj_{obj_id:06d}.ply",
            units="mm",
            symmetries="bop",
            bop_info=entry,
        )
        for obj_id, entry in sorted(info.items())
    ]
    return _checked(f"bop:{root}", entries)


# ---- building -------------------------------------------------------------------------------------
def bop_symmetries(info: dict) -> tuple[np.ndarray, tuple[ContinuousSymmetry, ...]]:
    """Symmetries of a models_info.json entry (millimetres) in metres."""
    discrete = []
    for flat in info.get("symmetries_discrete", []):
        transform = np.asarray(flat, dtype=np.float64).reshape(4, 4)
        transform[:3, 3] /= 1000
        discrete.append(transform)
    continuous = tuple(
        ContinuousSymmetry(tuple(s["axis"]), tuple(o / 1000 for o in s.get("offset", [0, 0, 0])))
        for s in info.get("symmetries_continuous", [])
    )
    return np.array(discrete).reshape(-1, 4, 4), continuous


def build_model(entry: CatalogueEntry, source: str) -> ObjectModel:
    """The part as an ObjectModel: the mesh in metres (BOP models keep their own frame, so that their
    symmetries stay valid; others are centred on their bounding box), colour, symmetries and mass."""
    from binpick.objects import texture as tex
    from binpick.objects.mesh_io import DEFAULT_DENSITY, hull_mass, load_mesh_file
    from binpick.objects.symmetry import detect_symmetries

    try:
        model = load_mesh_file(
            entry.mesh, units=entry.units, name=entry.name, recentre=entry.bop_info is None
        )
    except ObjectLoadError as error:
        raise CatalogueError(f"catalogue '{source}', part '{entry.name}': {error}") from error
    model.source = "bop" if entry.bop_info is not None else "catalogue"
    model.metadata.update({"catalogue": source})
    if entry.color is not None:
        model.texture = tex.solid_texture(np.array(entry.color, dtype=np.float64) / 255.0)
        model.face_uvs = tex.uniform_uvs(len(model.faces))
    if entry.texture is not None:
        try:
            model.texture = tex.read_texture_image(entry.texture)
        except ValueError as error:
            raise CatalogueError(f"catalogue '{source}', part '{entry.name}': texture {error}") from error
        model.face_uvs = tex.box_projection_uvs(model.vertices, model.faces)
    if entry.bop_info is not None:
        model.symmetries_discrete, model.symmetries_continuous = bop_symmetries(entry.bop_info)
    elif entry.symmetries == "auto":
        model.symmetries_discrete, model.symmetries_continuous = detect_symmetries(
            model.vertices, model.faces
        )
    elif isinstance(entry.symmetries, dict):
        model.symmetries_discrete, model.symmetries_continuous = bop_symmetries(
            {
                "symmetries_discrete": entry.symmetries.get("discrete", []),
                "symmetries_continuous": entry.symmetries.get("continuous", []),
            }
        )
    if entry.mass is not None:
        model.mass = float(entry.mass)
    elif entry.density is not None:
        model.mass = hull_mass(model.vertices, float(entry.density))
    else:
        model.mass = hull_mass(model.vertices, DEFAULT_DENSITY)
    return model


# ---- training guard -------------------------------------------------------------------------------
def refuse_held_out_parts(spec: str, purpose: str) -> None:
    """Refuse a catalogue for training (`purpose`, e.g. "MatchU training") when one of its parts is a
    test- or validation-split scan of the shipped library, by name or by shape (the same mesh under
    another name, file format or unit): a network must never train on what it is evaluated on."""
    from binpick.objects.geometry import same_shape
    from binpick.objects.library import load_object, split_names

    catalogue = load_catalogue(spec)
    held_out = {
        n: split for split in ("test", "val") for n in split_names(split) if not n.startswith("proc-")
    }
    advice = "train on parts outside the test and validation splits"
    for name in catalogue.names:
        if name in held_out:
            raise CatalogueError(
                f"catalogue '{spec}', part '{name}': {purpose} refuses it, it is a {held_out[name]}-split "
                f"object of the shipped library; {advice}"
            )
        vertices = catalogue.model(name).vertices
        for other, split in held_out.items():
            if same_shape(vertices, load_object(other).vertices):
                raise CatalogueError(
                    f"catalogue '{spec}', part '{name}': {purpose} refuses it, its mesh is the {split}-split "
                    f"object '{other}' of the shipped library; {advice}"
                )
