"""Benchmark: dense bins picked to empty with the true pose (the oracle) and the renderer's masks
(`gt`): the grasp stack's own ceiling on 20 mixed example parts and on 20 copies of one grocery box,
in the tray and the tote, for each tool and the ambidextrous cell (parallel+suction). Per bin and
gripper: pick rate, clearance, the longest failure run, pushes, parts set aside and tool use.

Run: .venv/bin/python scripts/bench_dense.py [--episodes 2] [--seed 9400] [--workers 2]
     [--only parts-tote-parallel+suction,...] [--out scripts/results/bench_dense.json]

Every campaign keeps its run folder under --runs (an interrupted benchmark resumes with the same
arguments); the results file records where each case was measured (its provenance). With --only, the
other cases already in --out are kept as they were measured.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

CATALOGUE = Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts" / "catalogue.toml"
# (bin contents, bin, gripper)
CASES = [
    ("parts", "tray", "parallel"),
    ("parts", "tray", "suction"),
    ("parts", "tote", "parallel"),
    ("parts", "tote", "suction"),
    ("parts", "tote", "parallel+suction"),
    ("parts", "tray", "suction+suction16+suction10"),
    ("parts", "tote", "parallel+suction+suction16"),
    ("parts", "tote", "parallel+suction+suction16+suction10"),
    ("cream_cheese", "tray", "parallel"),
    ("cream_cheese", "tray", "suction"),
    ("cream_cheese", "tote", "parallel+suction"),
    ("cream_cheese", "tote", "parallel+suction+suction16+suction10"),
]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--max-attempts", type=int, default=30)
    parser.add_argument("--seed", type=int, default=9400)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", default=None, help="comma-separated cases as contents-bin-gripper")
    parser.add_argument("--runs", type=Path, default=Path("runs/bench_dense"))
    parser.add_argument("--out", type=Path, default=Path("scripts/results/bench_dense.json"))
    args = parser.parse_args()

    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.runner import run_campaign
    from binpick.tasks.campaign.summary import headline
    from binpick.tasks.provenance import provenance

    chosen = set(args.only.split(",")) if args.only else None
    kept = json.loads(args.out.read_text())["bins"] if chosen and args.out.exists() else {}
    results: dict[str, dict] = {}
    for contents, bin_name, gripper in CASES:
        case = f"{contents}-{bin_name}-{gripper}"
        if chosen is not None and case not in chosen:
            continue
        parts = contents == "parts"
        config = CampaignConfig.of(
            estimators=("oracle",),
            episodes=args.episodes,
            seed=args.seed,
            objects=args.objects,
            max_attempts=args.max_attempts,
            segmenter="gt",
            catalogue=str(CATALOGUE) if parts else None,
            object_names=None if parts else (contents,) * args.objects,
            bin=bin_name,
            gripper=gripper,
            overlay_episodes=0,
            stir=True,  # dense bins are where a dead end is stirred
        )
        folder = args.runs / case
        resume = (folder / "episodes.jsonl").exists()
        summary = run_campaign(config, folder, workers=args.workers, resume=resume, progress=False).summary
        figures = results[case] = {**headline(summary, "oracle"), "provenance": provenance()}
        print(
            f"{case:36s} {figures['success_rate']:6.1%} of {figures['attempts']:3d}, clearance "
            f"{figures['clearance_rate']:.0%}, longest failure run {figures['longest_failure_run']}, "
            f"{figures['reasons']}",
            flush=True,
        )
    names = [f"{c}-{b}-{g}" for c, b, g in CASES]
    ordered = {name: results.get(name, kept.get(name)) for name in names if name in results or name in kept}
    settings = {k: str(v) for k, v in vars(args).items() if k != "only"}
    record = {"provenance": provenance(), "settings": settings, "bins": ordered}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
