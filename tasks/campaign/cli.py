"""`binpick eval`: a campaign from the command line."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from binpick.tasks.campaign.config import CampaignConfig


def add_arguments(parser: argparse.ArgumentParser, defaults: dict | None = None) -> None:
    """The campaign's flags: estimators, episodes, seed, overlays, workers and the run folder, and one flag
    per pick setting (`tasks.settings.add_arguments`). `defaults` override any of their defaults."""
    from binpick.tasks import settings

    d = {"estimators": None, "episodes": 10, "out": None, **(defaults or {})}
    parser.add_argument(
        "--estimators",
        required=d["estimators"] is None,
        default=d["estimators"],
        help="comma-separated registry names or package.module:Class paths, options as "
        "'name?key=value&key2=value' (e.g. matchu,fpfh,oracle-noisy?rotation_deg=10)",
    )
    parser.add_argument("--episodes", type=int, default=d["episodes"], help="seeded bins per estimator")
    parser.add_argument("--seed", type=int, default=0, help="episode e uses seed + e, for every estimator")
    parser.add_argument(
        "--overlay-episodes", type=int, default=2, help="episodes per estimator with overlays"
    )
    settings.add_arguments(parser, **{k: v for k, v in d.items() if k in settings.NAMES})
    parser.add_argument(
        "--workers",
        type=int,
        default=min(4, os.cpu_count() or 1),
        help="parallel worker processes (0: run in this process, for debugging)",
    )
    parser.add_argument(
        "--backend", choices=("process", "ray"), default="process", help="worker processes, or Ray tasks"
    )
    parser.add_argument("--ray-address", default=None, help="a Ray cluster to join (default: local Ray)")
    parser.add_argument("--out", type=Path, required=d["out"] is None, default=d["out"], help="run folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="closed-loop pick campaign: estimators x seeded bins, in parallel, resumable, with a report",
        description="Run seeded pick episodes for each estimator (all estimators see the same bins) and "
        "write a run folder: config.json, episodes.jsonl (one line per attempt, appended as episodes "
        "finish), summary.json/.md, plots, overlays and report.html. Killed at any point, --resume "
        "continues it.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_arguments(parser)
    parser.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    parser.add_argument(
        "--other-environment",
        action="store_true",
        help="with --resume: continue even on another CPU level or other package versions than the run "
        "started with (rows may then differ; provenance.json records both)",
    )
    parser.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> CampaignConfig:
    from binpick.tasks import settings
    from binpick.tasks.campaign.config import CampaignConfig

    return CampaignConfig(
        estimators=tuple(s.strip() for s in args.estimators.split(",") if s.strip()),
        episodes=args.episodes,
        seed=args.seed,
        overlay_episodes=args.overlay_episodes,
        settings=settings.from_arguments(args),
    )


def run_and_report(config: CampaignConfig, args: argparse.Namespace, resume: bool = False) -> int:
    """Run the campaign the arguments describe, print the summary table and the report's path; exit
    status 2 with the reason when it cannot run."""
    import shlex
    import sys

    from binpick.tasks.campaign import CampaignError, run_campaign
    from binpick.tasks.campaign.summary import table
    from binpick.tasks.errors import CampaignInterrupted

    try:
        result = run_campaign(
            config,
            args.out,
            workers=args.workers,
            backend=args.backend,
            resume=resume,
            progress=not args.no_progress,
            ray_address=args.ray_address,
            other_environment=getattr(args, "other_environment", False),
        )
    except CampaignInterrupted as error:
        print(f"\n{error}")
        command = [arg for arg in sys.argv if arg != "--resume"]
        if command and command[0].endswith(("binpick", "cli.py")) and "eval" in command:
            print(f"  {shlex.join(['binpick', *command[command.index('eval') :], '--resume'])}")
        return 128 + error.signal_number
    except CampaignError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print()
    print(table(result.summary))
    print(f"\nreport: {result.report.resolve()}")
    return 0


def run(args: argparse.Namespace) -> int:
    return run_and_report(config_from_args(args), args, resume=args.resume)  # bad settings: tasks.cli
