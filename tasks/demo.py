"""`binpick demo`: the main job. Renders a seeded bin of unseen test objects, writes the images, then
picks the objects closed-loop (estimate -> grasp -> execute) and prints what happened to each attempt."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="the main job: render a bin of unseen test objects and pick them"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--estimator", default="matchu", help="pose estimator in the loop (default matchu)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import tasks  # noqa: F401
    from perception.estimator import EstimatorError
    from sim.export import write_scene_files

    start = time.perf_counter()
    print(f"building a bin of {args.objects} unseen test objects (seed {args.seed}) ...", flush=True)
    try:
        env = gym.make(
            "binpick/BinPick-v0",
            split="test",
            num_objects=args.objects,
            estimator=args.estimator,
            max_attempts=2 * args.objects,
        )
        env.reset(seed=args.seed)
    except EstimatorError as error:
        print(f"error: {error}")
        return 2
    scene = env.unwrapped.scene
    paths = write_scene_files(scene, scene.capture(noise=True), args.out)
    print(f"images in {args.out}/: " + ", ".join(p.name for p in paths.values()))
    print(f"\npicking with '{args.estimator}' (pose errors against ground truth):")
    print(
        f"{'#':>2s} {'object':22s} {'outcome':20s} {'rot deg':>7s} {'trans mm':>8s} {'ADD-S mm':>8s} {'est s':>6s}"
    )
    tried: dict[int, int] = {}
    done, attempt, picked = False, 0, 0
    while not done:
        remaining = env.unwrapped.remaining()
        instance = min(remaining, key=lambda i: tried.get(i, 0))
        tried[instance] = tried.get(instance, 0) + 1
        _, reward, terminated, truncated, info = env.step(instance - 1)
        attempt += 1
        picked += int(reward)
        errors = info.get("pose_errors") or {}
        cells = [
            f"{errors[k]:7.1f}" if k in errors else "      -"
            for k in ("rotation_deg", "translation_mm", "adds_mm")
        ]
        print(
            f"{attempt:2d} {info['object']:22s} {info['reason']:20s} {cells[0]} {cells[1]:>8s} {cells[2]:>8s} "
            f"{info.get('estimator_runtime', 0):6.2f}"
        )
        done = terminated or truncated
    env.close()
    print(
        f"\npicked {picked} of {args.objects} objects in {attempt} attempts; {time.perf_counter() - start:.0f} s"
    )
    return 0
