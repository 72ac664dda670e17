"""Benchmark: pose estimators side by side on the same held-out BOP export (same scenes, same masks).

Run: .venv/bin/python scripts/bench_estimators.py [--estimators fpfh,ppf] [--scenes 20] [--split val]
     [--segmenter gt|learned] [--out runs/bench_est] [--results scripts/results/bench_estimators_test.json]
`--split val` measures on the validation objects (for choosing models and settings); the default `test`
export is for final figures only. Compare checkpoints with specs like 'matchu?checkpoint=PATH'.
`--segmenter gt` (default) estimates every target in its ground-truth mask (BOP's perfect localisation);
`--segmenter learned` estimates every detection of the trained segmenter as the object it identified.
Prints AR, AR_VSD/MSSD/MSPD, ADD(-S)-0.1d, median and p90 latency per object, per estimator; with
`--results` also writes them with the export's settings and where they were measured (provenance), the
file the docs' tables are rendered from (scripts/render_tables.py).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

SPLITS = ("test", "val", "val-near-symmetric")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--estimators", default="fpfh,ppf")
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1000, help="first scene seed of the held-out export")
    parser.add_argument("--split", choices=SPLITS, default="test", help="objects of the export")
    parser.add_argument(
        "--exports",
        default=None,
        help="several exports, pooled: 'split:seed:scenes,...' (e.g. the pooled validation set: "
        "val:3000:10,val:5000:20,val-near-symmetric:7000:16); overrides --split/--seed/--scenes",
    )
    parser.add_argument("--segmenter", default="gt", help="where targets come from (gt: ground-truth masks)")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_est"))
    parser.add_argument("--results", type=Path, default=None, help="a results file to write (JSON)")
    args = parser.parse_args()

    from binpick.sim.bop import held_out_export

    exports = _exports(args)
    measured = {}
    for split, seed, scenes in exports:
        dataset = held_out_export(args.out, split, scenes, seed, args.objects)
        measured[dataset.root.name] = _measure(args, dataset, split, seed, scenes)
    if args.results is None:
        return
    from binpick.tasks.provenance import provenance

    if len(exports) == 1:  # one export: its settings and figures
        split, seed, scenes = exports[0]
        settings = {
            "split": split,
            "scenes": scenes,
            "objects": args.objects,
            "seed": seed,
            "segmenter": args.segmenter,
        }
        record = {
            "provenance": provenance(),
            "settings": settings,
            "estimators": next(iter(measured.values())),
        }
    else:  # several: each export's figures and the targets pooled
        settings = {"exports": args.exports, "objects": args.objects, "segmenter": args.segmenter}
        record = {
            "provenance": provenance(),
            "settings": settings,
            "exports": measured,
            "pooled": pooled(measured),
        }
    args.results.write_text(json.dumps(record, indent=1) + "\n")


def _exports(args: argparse.Namespace) -> list[tuple[str, int, int]]:
    """(split, first seed, scenes) of each export: `--exports` or the one of --split/--seed/--scenes."""
    if not args.exports:
        return [(args.split, args.seed, args.scenes)]
    exports = []
    for item in args.exports.split(","):
        split, seed, scenes = item.strip().split(":")
        if split not in SPLITS:
            raise SystemExit(f"--exports: unknown split {split!r} (known: {', '.join(SPLITS)})")
        exports.append((split, int(seed), int(scenes)))
    return exports


def pooled(measured: dict[str, dict]) -> dict[str, dict]:
    """Every figure of each estimator over all the exports' targets (each export weighted by its targets)."""
    out: dict[str, dict] = {}
    for name in next(iter(measured.values())):
        parts = [summary[name] for summary in measured.values()]
        targets = sum(p["targets"] for p in parts)
        out[name] = {"targets": targets}
        for key in ("ar", "ar_vsd", "ar_mssd", "ar_mspd", "add_01d"):
            out[name][key] = sum(p[key] * p["targets"] for p in parts) / targets
        out[name]["median_time_range"] = [
            min(p["median_time"] or 0 for p in parts),
            max(p["median_time"] or 0 for p in parts),
        ]
    return out


def _measure(args: argparse.Namespace, dataset, split: str, seed: int, scenes: int) -> dict:
    """Every estimator on one export: prints its per-object and overall figures, returns the overall."""
    from binpick.perception import create
    from binpick.perception.estimator import parse_spec
    from binpick.perception.runner import read_results, run_on_dataset, write_results
    from binpick.perception.scoring import score_results

    root = dataset.root
    out = args.out / f"estimates_{root.name}"  # beside the export, one folder of CSVs per export
    out.mkdir(parents=True, exist_ok=True)
    segmenter = None
    if args.segmenter != "gt":
        from binpick.perception.segmentation.segmenter import create as create_segmenter

        segmenter = create_segmenter(args.segmenter)
    reports = {}
    for spec in args.estimators.split(","):
        name, options = parse_spec(spec)
        estimator = create(name, **options)
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in spec)
        csv_path = out / f"{safe}_on_{args.segmenter.replace(':', '_')}.csv"
        write_results(run_on_dataset(estimator, dataset, segmenter=segmenter), csv_path)
        reports[spec] = score_results(dataset, read_results(csv_path), progress=False)
    names = list(reports)
    print(
        f"\nheld-out {split} export: {scenes} scenes x {args.objects} objects (seed {seed}), {root}; "
        f"targets from the {args.segmenter} segmenter"
    )
    print(f"{'object':24s} " + " ".join(f"{n[:22]:>22s}" for n in names) + "   (AR / ADD-0.1d / median s)")
    obj_ids = sorted({k for r in reports.values() for k in r.per_object})
    for obj_id in obj_ids:
        cells = []
        for n in names:
            score = reports[n].per_object.get(obj_id)
            cells.append(
                f"{score.ar:5.3f} {score.add_01d:5.3f} {score.median_time or 0:6.3f}" if score else " " * 18
            )
        label = next(r.per_object[obj_id].name for r in reports.values() if obj_id in r.per_object)
        print(f"{label[:24]:24s} " + " ".join(f"{c:>22s}" for c in cells))
    print()
    heads = [
        ("estimator", -24),
        ("AR", 6),
        ("AR_VSD", 7),
        ("AR_MSSD", 7),
        ("AR_MSPD", 7),
        ("ADD.1d", 6),
        ("med s", 6),
        ("p90 s", 6),
        ("n", 4),
    ]
    print(" ".join(f"{h:<{-w}s}" if w < 0 else f"{h:>{w}s}" for h, w in heads))
    summary = {}
    for n in names:
        o = reports[n].overall
        summary[n] = o.as_dict()
        print(
            f"{n[:24]:24s} {o.ar:6.3f} {o.ar_vsd:7.3f} {o.ar_mssd:7.3f} {o.ar_mspd:7.3f} {o.add_01d:6.3f} "
            f"{o.median_time or 0:6.3f} {o.p90_time or 0:6.3f} {o.targets:4d}"
        )
    (out / f"summary_{args.segmenter.replace(':', '_')}.json").write_text(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
