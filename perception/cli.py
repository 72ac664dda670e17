"""`binpick estimate` (run an estimator on a BOP dataset) and `binpick score` (BOP metrics of results)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _parse_options(items: list[str]) -> dict:
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--option expects key=value, got '{item}'")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return options


def add_parsers(subparsers: argparse._SubParsersAction) -> None:
    estimate = subparsers.add_parser(
        "estimate", help="run a pose estimator on a BOP dataset and write BOP results CSV"
    )
    estimate.add_argument(
        "--estimator", required=True, help="registered name (fpfh, ppf, oracle, ...) or package.module:Class"
    )
    estimate.add_argument(
        "--dataset", type=Path, required=True, help="BOP dataset root (models/, test/000000/, ...)"
    )
    estimate.add_argument("--split", default="test", help="dataset split folder (default test)")
    estimate.add_argument(
        "--out", type=Path, required=True, help="results CSV (failures go beside it as .failures.jsonl)"
    )
    estimate.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="estimator option (repeatable)"
    )
    estimate.add_argument("--limit", type=int, default=None, help="only the first N images")
    estimate.add_argument(
        "--segmenter",
        default="learned",
        help="where the targets come from: 'learned' (default: the trained segmenter; every detection is "
        "estimated as the object it was identified as among the image's objects), 'gt' (BOP's ground-truth "
        "mask of every target with >= 10 %% visible: perfect localisation), or 'package.module:Class'",
    )
    estimate.set_defaults(func=run_estimate)

    score = subparsers.add_parser(
        "score", help="BOP metrics (AR_VSD, AR_MSSD, AR_MSPD, AR, ADD-0.1d) of a results CSV"
    )
    score.add_argument("--dataset", type=Path, required=True)
    score.add_argument("--split", default="test")
    score.add_argument("--results", type=Path, required=True)
    score.add_argument("--json", type=Path, default=None, help="also write the scores as JSON here")
    score.set_defaults(func=run_score)


def run_estimate(args: argparse.Namespace) -> int:
    from binpick.perception.estimator import EstimatorError, create
    from binpick.perception.runner import failures_path, run_on_dataset, write_results
    from binpick.sim.bop import BopDataset

    try:
        estimator = create(args.estimator, **_parse_options(args.option))
        dataset = BopDataset(args.dataset, split=args.split)
    except (EstimatorError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    segmenter = None
    if args.segmenter != "gt":
        from binpick.perception.segmentation.segmenter import create as create_segmenter

        segmenter = create_segmenter(args.segmenter)
    results = run_on_dataset(estimator, dataset, limit=args.limit, segmenter=segmenter)
    estimated, failed = write_results(results, args.out)
    print(f"{estimator.name}: {estimated} estimated, {failed} not estimated -> {args.out}")
    if failed:
        print(f"reasons: {failures_path(args.out)}")
    return 0


def run_score(args: argparse.Namespace) -> int:
    from binpick.perception.runner import read_results
    from binpick.perception.scoring import format_report, score_results
    from binpick.sim.bop import BopDataset

    try:
        dataset = BopDataset(args.dataset, split=args.split)
        rows = read_results(args.results)
    except (FileNotFoundError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    report = score_results(dataset, rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report.as_dict(), indent=1))
    print(format_report(report))
    return 0
