"""`binpick demo`: the main job. Today it renders a seeded test-split bin scene and says where the
images are; it becomes the closed-loop pick evaluation once grasping lands."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="the main job: render a bin of unseen test objects")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", type=int, default=6)
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sim.config import SceneConfig
    from sim.export import write_scene_files
    from sim.scene import BinScene

    start = time.perf_counter()
    print(f"building a bin of {args.objects} unseen test objects (seed {args.seed}) ...", flush=True)
    with BinScene(SceneConfig(num_objects=args.objects, split="test"), seed=args.seed) as scene:
        obs = scene.capture()
        paths = write_scene_files(scene, obs, args.out)
    print(f"{'id':>3s}  {'object':24s} {'visible':>7s}  position (m)")
    for inst in scene.instances:
        x, y, z = inst.T_world_obj[:3, 3]
        print(
            f"{inst.instance_id:3d}  {inst.name:24s} {inst.visib_fract.get('overhead', 0):7.0%}  ({x:.3f}, {y:.3f}, {z:.3f})"
        )
    print(f"done in {time.perf_counter() - start:.1f} s; images in {args.out}/:")
    for name, path in paths.items():
        print(f"  {name:9s} {path}")
    return 0
