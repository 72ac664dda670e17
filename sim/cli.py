"""`binpick scene` (render one scene to files) and `binpick dataset` (export a BOP dataset)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from binpick.sim.config import BIN_PRESETS, BinConfig, SceneConfig


def add_parsers(subparsers: argparse._SubParsersAction) -> None:
    scene = subparsers.add_parser(
        "scene", help="render one seeded bin scene: rgb.png, depth.png, mask.png, scene.json, overview.png"
    )
    scene.add_argument("--seed", type=int, default=0)
    scene.add_argument("--objects", type=int, default=5, help="number of objects, 1..30 (default 5)")
    scene.add_argument("--split", choices=["train", "val", "test"], default="test")
    scene.add_argument(
        "--catalogue", default=None, help="your parts instead of --split (mesh folder, .toml/.json, bop:DIR)"
    )
    scene.add_argument(
        "--bin", choices=sorted(BIN_PRESETS), default="tray", help="the bin preset (default tray)"
    )
    scene.add_argument(
        "--out", type=Path, default=Path("runs/scene"), help="output folder (default runs/scene)"
    )
    scene.add_argument("--no-noise", action="store_true", help="write clean depth (noise is on by default)")
    scene.add_argument(
        "--randomize", action="store_true", help="domain randomisation (lights, textures, camera)"
    )
    scene.set_defaults(func=run_scene)

    dataset = subparsers.add_parser("dataset", help="render N seeded scenes into a BOP-format dataset")
    dataset.add_argument(
        "--split", choices=["train", "val", "test"], default="test", help="object split (default test)"
    )
    dataset.add_argument(
        "--catalogue", default=None, help="your parts instead of --split (mesh folder, .toml/.json, bop:DIR)"
    )
    dataset.add_argument(
        "--bin", choices=sorted(BIN_PRESETS), default="tray", help="the bin preset (default tray)"
    )
    dataset.add_argument("--scenes", type=int, default=10)
    dataset.add_argument("--seed", type=int, default=0, help="scene i uses seed + i")
    dataset.add_argument("--objects", type=int, default=5)
    dataset.add_argument("--out", type=Path, required=True, help="dataset root (models/, test/000000/, ...)")
    dataset.add_argument("--no-noise", action="store_true")
    dataset.add_argument("--randomize", action="store_true")
    dataset.set_defaults(func=run_dataset)


def _config(args: argparse.Namespace) -> SceneConfig:
    from binpick.sim.config import RandomizationConfig

    config = SceneConfig(
        num_objects=args.objects, split=args.split, catalogue=args.catalogue, bin=BinConfig.preset(args.bin)
    )
    if args.no_noise:
        config = replace(config, depth_noise=None)
    if args.randomize:
        config = replace(config, randomization=RandomizationConfig())
    return config


def run_scene(args: argparse.Namespace) -> int:
    from binpick.sim.export import write_scene_files
    from binpick.sim.scene import BinScene

    config = _config(args)
    with BinScene(config, seed=args.seed) as scene:
        obs = scene.capture()
        paths = write_scene_files(scene, obs, args.out)
    for name, path in paths.items():
        print(f"{name:9s} {path}")
    return 0


def run_dataset(args: argparse.Namespace) -> int:
    from binpick.sim.bop import export_dataset

    summary = export_dataset(
        args.out,
        split=args.split,
        n_scenes=args.scenes,
        seed=args.seed,
        config=_config(args),
        progress=True,
    )
    for scene_index, reason in summary.failed:
        print(f"scene {scene_index} skipped: {reason}", file=sys.stderr)
    print(
        json.dumps(
            {
                "root": str(summary.root),
                "scenes": summary.scenes,
                "objects": summary.objects,
                "failed": len(summary.failed),
            }
        )
    )
    return 0 if summary.scenes > 0 else 1
