"""Benchmark: the grasp stack's own ceiling on the example parts: each part alone (3 copies a bin), with
the true pose (the oracle) and the renderer's masks (`gt`), for every tool; per part and tool the pick
rate, clearance, failure reasons and the longest failure run, and for each part the best tool's figure.

Run: .venv/bin/python scripts/bench_parts.py [--episodes 10] [--seed 9100] [--parts pin,flange]
     [--grippers parallel,suction] [--bin tray] [--workers 2] [--out scripts/results/bench_parts.json]

Every campaign keeps its run folder under --runs (resumable: an interrupted benchmark continues where
it stopped with the same arguments). The results file records where each figure was measured (its
provenance); with --parts or --grippers, the other figures already in --out are kept.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

CATALOGUE = Path(__file__).resolve().parents[1] / "objects" / "examples" / "parts" / "catalogue.toml"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--catalogue", default=str(CATALOGUE))
    parser.add_argument("--parts", default=None, help="comma-separated part names (default: every part)")
    parser.add_argument("--grippers", default="parallel,suction")
    parser.add_argument("--bin", default="tray")
    parser.add_argument("--copies", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=9100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=Path, default=Path("runs/bench_parts"))
    parser.add_argument("--out", type=Path, default=Path("scripts/results/bench_parts.json"))
    args = parser.parse_args()

    from binpick.objects.catalogue import load_catalogue
    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.runner import run_campaign
    from binpick.tasks.campaign.summary import headline
    from binpick.tasks.provenance import provenance

    names = args.parts.split(",") if args.parts else load_catalogue(args.catalogue).names
    results: dict[str, dict] = {}
    for name in names:
        results[name] = {}
        for gripper in args.grippers.split(","):
            config = CampaignConfig.of(
                estimators=("oracle",),
                episodes=args.episodes,
                seed=args.seed,
                objects=args.copies,
                segmenter="gt",
                catalogue=args.catalogue,
                object_names=(name,) * args.copies,
                bin=args.bin,
                gripper=gripper,
                overlay_episodes=0,
            )
            folder = args.runs / f"{name}-{args.bin}-{gripper}"
            resume = (folder / "episodes.jsonl").exists()
            summary = run_campaign(
                config, folder, workers=args.workers, resume=resume, progress=False
            ).summary
            figures = results[name][gripper] = {**headline(summary, "oracle"), "provenance": provenance()}
            print(
                f"{name:12s} {gripper:9s} {figures['success_rate']:6.1%} of {figures['attempts']:3d}, "
                f"clearance {figures['clearance_rate']:.0%}, {figures['reasons']}",
                flush=True,
            )
        best = max(results[name], key=lambda g: (results[name][g]["success_rate"], g))
        results[name]["best"] = {"gripper": best, "success_rate": results[name][best]["success_rate"]}
    if args.out.exists() and (args.parts or args.grippers != "parallel,suction"):  # keep the rest
        kept = json.loads(args.out.read_text())["parts"]
        for name, tools in results.items():
            kept.setdefault(name, {}).update(tools)
            measured = {g: f for g, f in kept[name].items() if g != "best"}
            best = max(measured, key=lambda g: (measured[g]["success_rate"], g))
            kept[name]["best"] = {"gripper": best, "success_rate": measured[best]["success_rate"]}
        results = kept
    settings = {k: str(v) for k, v in vars(args).items() if k not in ("parts", "grippers")}
    record = {"provenance": provenance(), "settings": settings, "parts": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
