"""MkDocs hook: the command-line reference page is `binpick --help` and every subcommand's help, taken
from the argparse parsers when the site is built (so it cannot drift from the code)."""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- binpick-help -->"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse keeps subcommands only here
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _sections(parser: argparse.ArgumentParser, name: str, depth: int) -> list[str]:
    out = [f"{'#' * depth} `{name}`", "", "```text", parser.format_help().rstrip(), "```", ""]
    for child, sub in _subparsers(parser).items():
        out += _sections(sub, f"{name} {child}", min(depth + 1, 4))
    return out


def on_page_markdown(markdown: str, page: object, config: object, files: object) -> str:
    """MkDocs' page hook: the marker on the reference page becomes every command's help."""
    if MARKER not in markdown:
        return markdown
    os.environ.setdefault("COLUMNS", "100")  # argparse wraps to the terminal: a fixed width here
    from binpick.tasks.cli import build_parser

    return markdown.replace(MARKER, "\n".join(_sections(build_parser(), "binpick", 2)))
