"""`binpick scene` and `binpick dataset` (filled in by the simulated-bins work)."""

import argparse


def add_parsers(subparsers: argparse._SubParsersAction) -> None:
    return None
