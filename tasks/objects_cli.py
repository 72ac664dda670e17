"""`binpick objects ...`: list the library, check a user's mesh (with the Panda hand's grasps on it), rewrite the
split file."""

from __future__ import annotations

import argparse
import json
import sys

from tqdm import tqdm

from binpick.objects.errors import ObjectLoadError
from binpick.tasks.grasping.jaw_grasps import jaw_graspable, jaw_grasps, why_not_pickable


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("objects", help="list the object library, check a mesh file")
    sub = parser.add_subparsers(dest="objects_command", required=True)

    list_parser = sub.add_parser(
        "list", help="name, source, split, diameter (mm) and number of grasps of each object"
    )
    list_parser.add_argument("--split", choices=["train", "val", "test", "all"], default="all")
    list_parser.add_argument(
        "--procedural",
        type=int,
        default=0,
        metavar="N",
        help="also list the first N procedural training objects (default 0; 500+ are available)",
    )
    list_parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    list_parser.add_argument(
        "--catalogue",
        default=None,
        help="list a catalogue instead: a folder of meshes, a .toml/.json file, or bop:DIR",
    )
    list_parser.set_defaults(func=run_list)

    check = sub.add_parser(
        "check",
        help="validate a mesh file or every part of a catalogue (exit 0 with a summary, 2 with the reason)",
    )
    check.add_argument("path", nargs="?", default=None, help="a mesh file (or use --catalogue)")
    check.add_argument("--catalogue", default=None, help="check every part of this catalogue")
    check.add_argument("--units", choices=["m", "cm", "mm"], default=None, help="declare the file's units")
    check.add_argument("--no-grasps", action="store_true", help="skip grasp sampling")
    check.set_defaults(func=run_check)

    splits = sub.add_parser("splits", help="recompute objects/splits.json from the installed assets")
    splits.add_argument("--write", action="store_true", help="write the file (default: print it)")
    splits.set_defaults(func=run_splits)


def _row(model, split: str) -> dict:
    return {
        "name": model.name,
        "source": model.source,
        "split": split,
        "diameter_mm": round(model.diameter * 1000, 1),
        "grasps": len(jaw_grasps(model)),
        "graspable": jaw_graspable(model),
        "textured": model.texture.shape[0] > 4,
        "mesh_hash": model.mesh_hash[:16],
    }


def run_list(args: argparse.Namespace) -> int:
    from binpick.objects.library import load_object, split_names, split_of

    if args.catalogue:
        from binpick.objects.catalogue import load_catalogue

        catalogue = load_catalogue(args.catalogue)
        names = catalogue.names
        rows = []
        for name in tqdm(
            names, desc="parts", unit="part", disable=args.json or len(names) < 5, file=sys.stderr
        ):
            entry = catalogue.entries[name]
            row = _row(catalogue.model(name), "catalogue")
            row["copies"] = entry.copies
            row["weight"] = entry.weight
            rows.append(row)
    else:
        names = split_names(args.split, n_procedural=args.procedural)
        rows = []
        for name in tqdm(
            names, desc="objects", unit="obj", disable=args.json or len(names) < 5, file=sys.stderr
        ):
            rows.append(_row(load_object(name), split_of(name)))
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'name':28s} {'source':11s} {'split':6s} {'diam mm':>8s} {'grasps':>6s}")
    for row in rows:
        print(
            f"{row['name']:28s} {row['source']:11s} {row['split']:6s} {row['diameter_mm']:8.1f} {row['grasps']:6d}"
        )
    print(f"{len(rows)} objects")
    return 0


def run_check(args: argparse.Namespace) -> int:
    from binpick.objects.mesh_io import load_mesh_file

    if args.catalogue:
        return _check_catalogue(args)
    if args.path is None:
        print("error: give a mesh file or --catalogue PATH", file=sys.stderr)
        return 2
    try:
        model = load_mesh_file(args.path, units=args.units)
        summary = _check_summary(model, args.no_grasps)
    except ObjectLoadError as error:
        print(f"ObjectLoadError: {error}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0


def _check_catalogue(args: argparse.Namespace) -> int:
    """Every part with the same rules as a single mesh; exit 2 naming each part that fails."""
    from binpick.objects.catalogue import load_catalogue
    from binpick.objects.errors import CatalogueError

    try:
        catalogue = load_catalogue(args.catalogue)
    except CatalogueError as error:
        print(f"CatalogueError: {error}", file=sys.stderr)
        return 2
    results, failed = {}, []
    for name in catalogue.names:
        try:
            results[name] = _check_summary(catalogue.model(name), args.no_grasps)
        except (ObjectLoadError, CatalogueError) as error:
            results[name] = {"error": str(error)}
            failed.append(name)
    print(json.dumps(results, indent=2))
    if failed:
        print(f"{len(failed)} of {len(results)} parts failed: {', '.join(failed)}", file=sys.stderr)
        return 2
    return 0


def _check_summary(model, no_grasps: bool) -> dict:
    """What `objects check` prints of one object."""
    summary = {
        "name": model.name,
        "units": model.metadata.get("units"),
        "vertices": len(model.vertices),
        "faces": len(model.faces),
        "extent_mm": [round(float(x) * 1000, 1) for x in model.bbox_size],
        "diameter_mm": round(model.diameter * 1000, 1),
        "mass_kg": round(model.mass, 3),
        "collision_parts": len(model.collision_parts),
        "symmetries": {
            "discrete": len(model.symmetries_discrete),
            "continuous": [list(s.axis) for s in model.symmetries_continuous],
        },
    }
    if not no_grasps:
        summary["grasps"] = len(jaw_grasps(model))
        if not jaw_graspable(model):
            summary["warning"] = "not graspable: no feasible parallel-jaw grasp for the Panda hand"
    return summary


def run_splits(args: argparse.Namespace) -> int:
    from binpick.objects.library import SPLITS_FILE, build_split_file

    data = build_split_file(why_not_pickable)
    text = json.dumps(data, indent=2) + "\n"
    if args.write:
        SPLITS_FILE.write_text(text)
        print(
            f"wrote {SPLITS_FILE}: {len(data['test'])} test, {len(data['train_shipped'])} shipped train objects"
        )
    else:
        print(text)
    return 0
