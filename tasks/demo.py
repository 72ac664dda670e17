"""`binpick demo`: the main job. A short pick campaign on unseen test objects with MatchU, the PPF
baseline it must beat and the oracle in the loop (the same seeded bins for all), then the summary table
and the report's path."""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from binpick.tasks.campaign.cli import add_arguments

    parser = subparsers.add_parser(
        "demo",
        help="the main job: a short closed-loop pick campaign with matchu, ppf and the oracle, with a report",
        description="Render seeded bins of unseen test objects, estimate poses, pick from the estimates, "
        "and write a campaign run folder (report.html). Starts afresh in --out each time; `binpick eval` "
        "takes the same options for longer campaigns.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_arguments(
        parser, {"estimators": "matchu,ppf,oracle", "episodes": 4, "objects": 3, "out": Path("runs/demo")}
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from binpick.sim.export import write_scene_files
    from binpick.tasks.campaign.cli import config_from_args, run_and_report
    from binpick.tasks.campaign.config import CONFIG_FILE

    start = time.perf_counter()
    config = config_from_args(args)
    if (args.out / CONFIG_FILE).exists():  # a previous demo: start afresh
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    env = gym.make(
        "binpick/BinPick-v0",
        split=config.split,
        num_objects=config.objects,
        estimator="oracle",
        segmenter="gt",
    )  # only to draw the bin
    env.reset(seed=config.seed)  # episode 0's bin, as every estimator will see it
    scene = env.unwrapped.scene
    paths = write_scene_files(scene, scene.capture(noise=True), args.out / "episode0_scene")
    env.close()
    print(f"episode 0's bin of unseen test objects: {paths['overview']}")
    print(
        f"picking: {len(config.estimators)} estimators x {config.episodes} seeded bins of {config.objects} "
        f"objects, {args.workers} workers ...",
        flush=True,
    )
    status = run_and_report(config, args)
    if status == 0:
        print(f"done in {time.perf_counter() - start:.0f} s")
    return status
