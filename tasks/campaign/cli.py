"""`binpick eval`: a campaign from the command line."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from binpick.tasks.campaign.config import CampaignConfig


def add_arguments(parser: argparse.ArgumentParser, defaults: dict | None = None) -> None:
    d = {"estimators": None, "episodes": 10, "objects": 3, "out": None, **(defaults or {})}
    parser.add_argument(
        "--estimators",
        required=d["estimators"] is None,
        default=d["estimators"],
        help="comma-separated registry names or package.module:Class paths, options as "
        "'name?key=value&key2=value' (e.g. matchu,fpfh,oracle-noisy?rotation_deg=10)",
    )
    parser.add_argument("--episodes", type=int, default=d["episodes"], help="seeded bins per estimator")
    parser.add_argument("--seed", type=int, default=0, help="episode e uses seed + e, for every estimator")
    parser.add_argument("--objects", type=int, default=d["objects"], help="objects per bin")
    parser.add_argument("--split", default="test", choices=("test", "val", "train"), help="object split")
    parser.add_argument(
        "--max-attempts", type=int, default=None, help="pick attempts per episode (default 2 x objects)"
    )
    parser.add_argument(
        "--overlay-episodes", type=int, default=2, help="episodes per estimator with overlays"
    )
    parser.add_argument("--no-depth-noise", action="store_true", help="perfect depth instead of sensor noise")
    parser.add_argument(
        "--attempt-timeout",
        type=float,
        default=120.0,
        help="seconds allowed for estimation and for planning in one attempt (0: no limit); past it the "
        "attempt is recorded as 'timeout' and a worker that does not respond is replaced",
    )
    parser.add_argument(
        "--planner",
        choices=("sensed", "privileged"),
        default="sensed",
        help="what the hand is checked against: the depth image (sensed) or the other objects' true "
        "geometry (privileged: ground truth, marked in the report)",
    )
    parser.add_argument(
        "--no-push",
        action="store_true",
        help="parallel jaw: refuse a target no grasp reaches (no_reachable_grasp) instead of pushing it "
        "into free space first (a 'pushed' row, counted apart from pick attempts)",
    )
    parser.add_argument(
        "--no-pass-over",
        action="store_true",
        help="act on the chosen target even when no grasp reaches it (push or refuse it) instead of "
        "first picking another detection a grasp reaches (by default a cell plans its parts before it "
        "moves; a row's 'passed_over' lists the detections left)",
    )
    parser.add_argument(
        "--catalogue",
        default=None,
        help="bins of your own parts instead of --split: a folder of meshes, a .toml/.json catalogue "
        "(objects/examples/parts/catalogue.toml) or bop:DIR (a BOP dataset's models/)",
    )
    parser.add_argument(
        "--bin",
        default="tray",
        help="the bin: 'tray' (0.44 x 0.34 x 0.05 m inside) or 'tote' (0.40 x 0.30 x 0.20 m inside)",
    )
    parser.add_argument(
        "--gripper",
        default="parallel",
        help="the end effector: 'parallel' (the Franka hand), 'suction' (a 22 mm cup on a 0.2 m tool, "
        "with a seal model and the vacuum's force limits; 'suction10', 'suction16', 'suction32', "
        "'suction40': other cups), or several joined by '+' on a tool changer ('parallel+suction', "
        "'suction+suction10'): the first mounted, another when only it reaches a part or the mounted one "
        "failed on it; a tool change counts 4 s, a cup change 2 s",
    )
    parser.add_argument(
        "--object-names",
        default=None,
        help="the same objects in every bin instead of a draw: comma-separated names, 'name*N' for N copies "
        "(e.g. 'cream_cheese*20'; from --catalogue when given); sets --objects",
    )
    parser.add_argument(
        "--segmenter",
        default="learned",
        help="what finds and identifies the objects: 'learned' (the trained segmenter and template "
        "identification: the camera only), 'gt' (the renderer's masks and identities: ground truth, "
        "marked in the report), or 'package.module:Class'",
    )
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


def parse_object_names(text: str | None) -> tuple[str, ...] | None:
    """'a*2,b' -> ('a', 'a', 'b')."""
    if not text:
        return None
    names: list[str] = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, count = item.partition("*")
        names += [name.strip()] * (int(count) if count else 1)
    return tuple(names)


def config_from_args(args: argparse.Namespace) -> CampaignConfig:
    from binpick.tasks.campaign.config import CampaignConfig

    object_names = parse_object_names(getattr(args, "object_names", None))
    return CampaignConfig(
        estimators=tuple(s.strip() for s in args.estimators.split(",") if s.strip()),
        episodes=args.episodes,
        seed=args.seed,
        objects=len(object_names) if object_names else args.objects,
        split=args.split,
        max_attempts=args.max_attempts,
        depth_noise=not args.no_depth_noise,
        overlay_episodes=args.overlay_episodes,
        planner=args.planner,
        attempt_timeout=args.attempt_timeout,
        segmenter=args.segmenter,
        catalogue=args.catalogue,
        object_names=object_names,
        bin=args.bin,
        gripper=args.gripper,
        push=not getattr(args, "no_push", False),
        pass_over=not getattr(args, "no_pass_over", False),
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
