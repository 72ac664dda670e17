"""`binpick train`: train MatchU on rendered training-split scenes."""

from __future__ import annotations

import argparse
from pathlib import Path

from binpick.perception.config_json import add_training_data_arguments, with_training_data_arguments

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
        help=(
            "start from these weights when OUT has no checkpoint (e.g. the shipped matchu_lft.pt, the default); every "
            "tensor whose name and shape match is copied, the rest start fresh (the counts are printed)"
        ),
    )
    parser.add_argument(
        "--render-only", action="store_true", help="only render the training data (e.g. in parallel)"
    )
    add_training_data_arguments(parser)
    parser.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from binpick.perception.matchu.train import TrainConfig, render_only, train

    config = TrainConfig.from_json(args.config)
    if args.steps is not None:
        config.steps = args.steps
    if args.max_hours is not None:
        config.max_hours = args.max_hours
    config.data = with_training_data_arguments(config.data, args)
    if args.render_only:
        render_only(config, args.out)
        return 0
    path = train(config, args.out, export=args.export, init_weights=args.init_weights, device=args.device)
    print(f"weights: {path}")
    return 0
