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


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--estimators", default="fpfh,ppf")
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1000, help="first scene seed of the held-out export")
    parser.add_argument(
        "--split", choices=("test", "val", "val-near-symmetric"), default="test", help="objects of the export"
    )
    parser.add_argument("--segmenter", default="gt", help="where targets come from (gt: ground-truth masks)")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_est"))
    parser.add_argument("--results", type=Path, default=None, help="a results file to write (JSON)")
    args = parser.parse_args()

    from binpick.perception import create
    from binpick.perception.estimator import parse_spec
    from binpick.perception.runner import read_results, run_on_dataset, write_results
    from binpick.perception.scoring import score_results
    from binpick.sim.bop import held_out_export

    dataset = held_out_export(args.out, args.split, args.scenes, args.seed, args.objects)
    root = dataset.root
    segmenter = None
    if args.segmenter != "gt":
        from binpick.perception.segmentation.segmenter import create as create_segmenter

        segmenter = create_segmenter(args.segmenter)
    reports = {}
    for spec in args.estimators.split(","):
        name, options = parse_spec(spec)
        estimator = create(name, **options)
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in spec)
        csv_path = args.out / f"{safe}_on_{args.segmenter.replace(':', '_')}.csv"
        write_results(run_on_dataset(estimator, dataset, segmenter=segmenter), csv_path)
        reports[spec] = score_results(dataset, read_results(csv_path), progress=False)
    names = list(reports)
    print(
        f"\nheld-out {args.split} export: {args.scenes} scenes x {args.objects} objects (seed {args.seed}), {root}; "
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
    (args.out / f"summary_{args.segmenter.replace(':', '_')}.json").write_text(json.dumps(summary, indent=1))
    if args.results is not None:
        from binpick.tasks.provenance import provenance

        settings = {k: args.__dict__[k] for k in ("split", "scenes", "objects", "seed", "segmenter")}
        record = {"provenance": provenance(), "settings": settings, "estimators": summary}
        args.results.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
