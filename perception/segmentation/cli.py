"""`binpick segmenter ...`: train the segmenter, and measure segmenters on rendered bins."""

from __future__ import annotations

import argparse
from pathlib import Path

from binpick.perception.config_json import add_training_data_arguments, with_training_data_arguments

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
    train.add_argument(
        "--init-weights",
        type=Path,
        default=None,
        help="start from these weights when OUT has no checkpoint (e.g. the shipped segmenter.pt, to "
        "fine-tune it for another bin: --bin tray,tote)",
    )
    add_training_data_arguments(train)
    train.set_defaults(func=run_train)

    score = commands.add_parser(
        "score",
        help="AP50, mean IoU, identification accuracy and time per frame of segmenters on seeded bins",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    score.add_argument("--segmenters", default="learned,gt", help="comma-separated names or import paths")
    score.add_argument("--split", default="test", help="objects of this split (tune on 'val', report 'test')")
    score.add_argument("--scenes", type=int, default=20, help="seeded bins")
    score.add_argument("--objects", type=int, default=5, help="objects per bin")
    score.add_argument("--seed", type=int, default=4000, help="seed of the first bin")
    score.add_argument("--bin", default="tray", help="the bin preset: tray or tote")
    score.add_argument(
        "--catalogue",
        default=None,
        help="score on bins of your own parts (a mesh folder, .toml/.json or bop:DIR)",
    )
    score.add_argument(
        "--object-names",
        default=None,
        help="comma-separated: exactly these parts in every bin, copies by repeating a name (e.g. pin,pin,pin)",
    )
    score.add_argument(
        "--json", type=Path, default=None, help="also write the figures (with provenance) here"
    )
    score.set_defaults(func=run_score)


def run_train(args: argparse.Namespace) -> int:
    from binpick.perception.segmentation.train import SegTrainConfig, render_only, train

    config = SegTrainConfig.from_json(args.config)
    if args.steps is not None:
        config.steps = args.steps
    if args.max_hours is not None:
        config.max_hours = args.max_hours
    config.data = with_training_data_arguments(config.data, args)
    if args.render_only:
        render_only(config, args.out)
        return 0
    print(f"best weights: {train(config, args.out, init_weights=args.init_weights)}")
    return 0


def run_score(args: argparse.Namespace) -> int:
    import json

    from binpick.perception.segmentation.evaluate import BinSet, score_segmenter
    from binpick.perception.segmentation.segmenter import create
    from binpick.tasks.provenance import provenance

    started = provenance()  # the code and machine the figures come from, taken before they are measured
    names = tuple(n.strip() for n in args.object_names.split(",") if n.strip()) if args.object_names else None
    bins = BinSet(
        args.split,
        args.scenes,
        len(names) if names else args.objects,
        args.seed,
        args.bin,
        catalogue=args.catalogue,
        object_names=names,
    )
    results = {}
    print("| segmenter | AP50 | mean IoU | recall | identification | median s/frame |")
    print("|---|---|---|---|---|---|")
    for spec in filter(None, (s.strip() for s in args.segmenters.split(","))):
        segmenter = create(spec)
        r = score_segmenter(segmenter, bins)
        results[spec] = r
        mark = " (ground truth)" if r["uses_ground_truth"] else ""
        print(
            f"| {spec}{mark} | {r['ap50']:.3f} | {r['mean_iou']:.3f} | {r['recall']:.3f} | "
            f"{r['identification']:.3f} | {r['median_frame_s']:.3f} |",
            flush=True,
        )
    for spec, r in results.items():
        if r["confusions"]:
            taken = ", ".join(f"{c['object']} as {c['identified_as']} x{c['count']}" for c in r["confusions"])
            print(f"\n{spec} took {taken}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"provenance": started, "segmenters": results}, indent=1) + "\n")
    return 0
