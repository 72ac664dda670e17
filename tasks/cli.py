"""The `binpick` command: one entry point, sub-commands contributed by each package."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence


def build_parser() -> argparse.ArgumentParser:
    from binpick.perception import cli as perception_cli
    from binpick.perception.matchu import cli as matchu_cli
    from binpick.perception.segmentation import cli as segmentation_cli
    from binpick.sim import cli as sim_cli
    from binpick.tasks import bench, demo, objects_cli, tolerance
    from binpick.tasks.campaign import cli as campaign_cli
    from binpick.tasks.campaign import compare, replay

    parser = argparse.ArgumentParser(
        prog="binpick",
        description="Simulated bin picking: unseen objects in MuJoCo bins, RGB-D, 6D pose estimation, grasping.",
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log more, and show the traceback of an error"
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    objects_cli.add_parser(subparsers)
    sim_cli.add_parsers(subparsers)
    perception_cli.add_parsers(subparsers)
    matchu_cli.add_parser(subparsers)
    segmentation_cli.add_parser(subparsers)
    campaign_cli.add_parser(subparsers)
    compare.add_parser(subparsers)
    replay.add_parser(subparsers)
    demo.add_parser(subparsers)
    bench.add_parser(subparsers)
    tolerance.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    from binpick.objects.errors import BinpickError

    try:
        return int(args.func(args) or 0)
    except BinpickError as error:  # a user's error: the message says what and what is expected
        if args.verbose:
            raise
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
