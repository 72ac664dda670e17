"""Every `binpick` command explains itself: `--help` of the command and of each sub-command (nested
ones too) prints without an error."""

from __future__ import annotations

import argparse

import pytest

from binpick.tasks.cli import build_parser


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


def test_every_command_prints_its_help(capsys):
    commands = list(_parsers(build_parser()))
    assert len(commands) > 10
    for path, parser in commands:
        with pytest.raises(SystemExit) as done:
            build_parser().parse_args([*path, "--help"])
        assert done.value.code == 0, path
        text = capsys.readouterr().out
        assert text.startswith("usage: binpick"), path
        assert parser.prog.split() == ["binpick", *path]
