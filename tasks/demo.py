"""`binpick demo`: the main job."""

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    return None
