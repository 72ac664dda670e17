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


DEMO_MARKER = ".binpick-demo"  # written into the folder a demo runs in: only such a folder is emptied


def clear_previous_demo(out: Path) -> None:
    """Empty `out` for a fresh demo, but only when an earlier demo wrote it, and under the run lock.

    Raises:
        CampaignError: `out` holds files no demo wrote (another command's run, the user's files), or a
            campaign is writing it now.
    """
    from binpick.tasks.campaign.lock import LOCK_FILE, RunLock
    from binpick.tasks.errors import CampaignError

    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return
    if not out.is_dir() or not (out / DEMO_MARKER).is_file():
        raise CampaignError(
            f"{out} holds files that `binpick demo` did not write; the demo empties only its own folder: "
            "pass another --out, or remove that folder yourself"
        )
    with RunLock(out):
        for child in out.iterdir():
            if child.name == LOCK_FILE:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()


def run(args: argparse.Namespace) -> int:
    from binpick.sim.export import write_scene_files
    from binpick.sim.scene import BinScene
    from binpick.tasks.campaign.cli import config_from_args, run_and_report
    from binpick.tasks.cell import scene_config, scene_seed

    start = time.perf_counter()
    config = config_from_args(args)
    clear_previous_demo(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / DEMO_MARKER).write_text("a binpick demo run folder: the next `binpick demo` empties it\n")
    # episode 0's bin, as every estimator will see it
    with BinScene(scene_config(config.settings), seed=scene_seed(config.seed)) as scene:
        paths = write_scene_files(scene, scene.capture(noise=True), args.out / "episode0_scene")
    print(f"episode 0's bin of unseen test objects: {paths['overview']}")
    print(
        f"picking: {len(config.estimators)} estimators x {config.episodes} seeded bins of {config.settings.objects} "
        f"objects, {args.workers} workers ...",
        flush=True,
    )
    status = run_and_report(config, args)
    if status == 0:
        print(f"done in {time.perf_counter() - start:.0f} s")
    return status
