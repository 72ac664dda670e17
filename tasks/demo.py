"""`binpick demo`: the main job. Renders a seeded bin of unseen test objects, writes the images, then
picks the objects closed-loop (estimate -> grasp -> execute) with each estimator in turn, on the same
scene, and prints what happened to every attempt."""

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
    parser.add_argument(
        "--estimators",
        default="matchu,oracle",
        help="comma-separated estimators, each run on the same scene (default matchu,oracle)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.set_defaults(func=run)


def _pick_episode(env, seed: int) -> tuple[int, int, list[dict]]:
    env.reset(seed=seed)
    tried: dict[int, int] = {}
    infos, picked, done = [], 0, False
    while not done:
        remaining = env.unwrapped.remaining()
        instance = min(remaining, key=lambda i: tried.get(i, 0))
        tried[instance] = tried.get(instance, 0) + 1
        _, reward, terminated, truncated, info = env.step(instance - 1)
        infos.append(info)
        picked += int(reward)
        done = terminated or truncated
    return picked, len(infos), infos


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import tasks  # noqa: F401
    from perception.estimator import EstimatorError
    from sim.export import write_scene_files

    start = time.perf_counter()
    print(f"building a bin of {args.objects} unseen test objects (seed {args.seed}) ...", flush=True)
    summary = []
    for index, name in enumerate(args.estimators.split(",")):
        try:
            env = gym.make(
                "binpick/BinPick-v0",
                split="test",
                num_objects=args.objects,
                estimator=name,
                max_attempts=2 * args.objects,
            )
            if index == 0:
                env.reset(seed=args.seed)
                scene = env.unwrapped.scene
                paths = write_scene_files(scene, scene.capture(noise=True), args.out)
                print(f"images in {args.out}/: " + ", ".join(p.name for p in paths.values()))
            picked, attempts, infos = _pick_episode(env, args.seed)
        except EstimatorError as error:
            print(f"error: {error}")
            return 2
        env.close()
        print(f"\n'{name}' in the loop (pose errors against ground truth):")
        print(
            f"{'#':>2s} {'object':22s} {'outcome':20s} {'rot deg':>7s} {'trans mm':>8s} {'ADD-S mm':>8s} {'est s':>6s}"
        )
        for attempt, info in enumerate(infos, start=1):
            errors = info.get("pose_errors") or {}
            cells = [
                f"{errors[k]:7.1f}" if k in errors else "      -"
                for k in ("rotation_deg", "translation_mm", "adds_mm")
            ]
            print(
                f"{attempt:2d} {info.get('object', '?'):22s} {info['reason']:20s} {cells[0]} {cells[1]:>8s} "
                f"{cells[2]:>8s} {info.get('estimator_runtime', 0):6.2f}"
            )
        summary.append((name, picked, attempts))
    print()
    for name, picked, attempts in summary:
        print(f"{name:12s} picked {picked} of {args.objects} objects in {attempts} attempts")
    print(f"done in {time.perf_counter() - start:.0f} s; images in {args.out}/")
    return 0
