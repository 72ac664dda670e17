"""`binpick segmenter ...`: train the segmenter, and measure segmenters on rendered bins."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_CONFIG = Path(__file__).with_name("configs") / "cpu.json"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "segmenter", help="train the instance segmenter; score segmenters and identification on bins"
    )
    commands = parser.add_subparsers(dest="segmenter_command", required=True, metavar="ACTION")
    train = commands.add_parser(
        "train", help="train the segmenter on rendered training-split bins (resumes from OUT/checkpoint.pt)"
    )
    train.add_argument(
        "--config", type=Path, default=DEFAULT_CONFIG, help=f"JSON config (default {DEFAULT_CONFIG.name})"
    )
    train.add_argument(
        "--out", type=Path, required=True, help="run folder: cache/, checkpoint.pt, best.pt, train_log.jsonl"
    )
    train.add_argument("--steps", type=int, default=None, help="override the number of optimiser steps")
    train.add_argument("--max-hours", type=float, default=None, help="stop after this much wall time")
    train.add_argument(
        "--render-only", action="store_true", help="only render the training frames (e.g. in parallel)"
    )
    train.set_defaults(func=run_train)


def run_train(args: argparse.Namespace) -> int:
    from perception.segmentation.train import SegTrainConfig, render_only, train

    config = SegTrainConfig.from_json(args.config)
    if args.steps is not None:
        config.steps = args.steps
    if args.max_hours is not None:
        config.max_hours = args.max_hours
    if args.render_only:
        render_only(config, args.out)
        return 0
    print(f"best weights: {train(config, args.out)}")
    return 0
