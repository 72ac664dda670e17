"""`binpick train`: train MatchU on rendered training-split scenes."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

DEFAULT_CONFIG = Path(__file__).with_name("configs") / "cpu.json"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="train MatchU on rendered training-split scenes (resumes from OUT/checkpoint.pt)"
    )
    parser.add_argument(
        "--config", type=Path, default=DEFAULT_CONFIG, help=f"JSON config (default {DEFAULT_CONFIG.name})"
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="run folder: cache/, checkpoint.pt, train_log.jsonl, ..."
    )
    parser.add_argument("--steps", type=int, default=None, help="override the number of optimiser steps")
    parser.add_argument(
        "--max-hours", type=float, default=None, help="stop after this much wall time (checkpointed)"
    )
    parser.add_argument(
        "--export", type=Path, default=None, help="where to write the weights-only checkpoint"
    )
    parser.add_argument(
        "--init-weights",
        type=Path,
        default=None,
        help="start from these weights when OUT has no checkpoint (e.g. the shipped matchu.pt)",
    )
    parser.add_argument(
        "--render-only", action="store_true", help="only render the training data (e.g. in parallel)"
    )
    parser.add_argument(
        "--catalogue",
        default=None,
        help="train on bins of your own parts (a mesh folder, .toml/.json or bop:DIR) instead of the train "
        "split; parts of the test or validation split are refused",
    )
    parser.add_argument("--bin", default=None, help="render the training bins in this preset (tray, tote)")
    parser.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from perception.matchu.train import TrainConfig, render_only, train

    config = TrainConfig.from_json(args.config)
    if args.steps is not None:
        config.steps = args.steps
    if args.max_hours is not None:
        config.max_hours = args.max_hours
    if args.catalogue is not None:
        config.data = replace(config.data, catalogue=args.catalogue)
    if args.bin is not None:
        config.data = replace(config.data, bin=args.bin)
    if args.render_only:
        render_only(config, args.out)
        return 0
    path = train(config, args.out, export=args.export, init_weights=args.init_weights, device=args.device)
    print(f"weights: {path}")
    return 0
