"""Benchmark: the headline figures of the README, in one results file.

Picks on held-out bins of unseen HOPE test objects, each estimator on the same bins, every object found
and identified by the trained segmenter: the tray with the parallel jaw and the deep tote with the
suction cup. Beside them, each estimator's AR on the held-out test export, copied with its provenance
from a `scripts/bench_estimators.py --results` file. `scripts/render_tables.py` renders the README's
table from the output (`headline`). With `--cells` (bin-gripper pairs) and `--segmenter gt` the same
script measures the docs' bin x gripper table (`bench_cells`).

Run: .venv/bin/python scripts/bench_headline.py [--estimators matchu,ppf,oracle] [--episodes 10]
     [--objects 5] [--seed 73000] [--workers 2] [--pose-results scripts/results/bench_estimators_test.json]
     [--cells tray-parallel,tote-suction] [--segmenter learned]
     [--runs runs/bench_headline] [--out scripts/results/headline.json]

Every campaign keeps its run folder under --runs: an interrupted benchmark resumes with the same
arguments.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--estimators", default="matchu,ppf,oracle")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=73000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--segmenter", default="learned")
    parser.add_argument("--cells", default="tray-parallel,tote-suction", help="bin-gripper pairs")
    parser.add_argument(
        "--pose-results", type=Path, default=Path("scripts/results/bench_estimators_test.json")
    )
    parser.add_argument("--runs", type=Path, default=Path("runs/bench_headline"))
    parser.add_argument("--out", type=Path, default=Path("scripts/results/headline.json"))
    args = parser.parse_args()

    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.runner import run_campaign
    from binpick.tasks.campaign.summary import headline
    from binpick.tasks.provenance import provenance

    estimators = tuple(args.estimators.split(","))
    picks: dict[str, dict] = {}
    for bin_name, gripper in (cell.split("-", 1) for cell in args.cells.split(",")):
        config = CampaignConfig.of(
            estimators=estimators,
            episodes=args.episodes,
            seed=args.seed,
            objects=args.objects,
            split="test",
            segmenter=args.segmenter,
            bin=bin_name,
            gripper=gripper,
            overlay_episodes=0,
        )
        folder = args.runs / f"{bin_name}-{gripper}"
        resume = (folder / "episodes.jsonl").exists()
        summary = run_campaign(config, folder, workers=args.workers, resume=resume, progress=False).summary
        cell = picks[f"{bin_name}-{gripper}"] = {name: headline(summary, name) for name in estimators}
        rates = {name: round(cell[name]["success_rate"], 3) for name in estimators}
        cell["ground_truth"] = [
            name for name in estimators if summary["estimators"][name].get("uses_ground_truth")
        ]
        print(bin_name, gripper, rates)
    poses = json.loads(args.pose_results.read_text()) if args.pose_results.exists() else None
    settings = {k: v for k, v in vars(args).items() if k not in ("runs", "out", "pose_results")}
    record = {"provenance": provenance(), "settings": settings, "picks": picks, "poses": poses}
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
