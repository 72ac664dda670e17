"""What both trainers share: reading a training config from JSON into its dataclass, and the
command-line options for what their bins hold (`--catalogue`, `--bin`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def config_from_json(cls: type, path: Path, sections: dict[str, type]) -> Any:
    """`cls(**raw)` with each key of `sections` built as its own dataclass (lists in them read as
    tuples); keys starting with '_' are comments."""
    raw = json.loads(Path(path).read_text())
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        if key.startswith("_"):
            continue
        if key in sections:
            kwargs[key] = sections[key](
                **{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
            )
        else:
            kwargs[key] = value
    return cls(**kwargs)


def add_training_data_arguments(parser: argparse.ArgumentParser) -> None:
    """The trainers' shared options for what their bins hold: `--catalogue` and `--bin`."""
    parser.add_argument(
        "--catalogue",
        default=None,
        help="train on bins of your own parts (a mesh folder, .toml/.json or bop:DIR) instead of the train "
        "split; parts of the test or validation split are refused",
    )
    parser.add_argument(
        "--bin",
        default=None,
        help="render the training bins in this preset (tray, tote; the segmenter also takes 'tray,tote': "
        "each scene draws one)",
    )


def with_training_data_arguments(data: Any, args: argparse.Namespace) -> Any:
    """A trainer's data config with `--catalogue` / `--bin` applied (a frozen dataclass: a copy)."""
    from dataclasses import replace

    if args.catalogue is not None:
        data = replace(data, catalogue=args.catalogue)
    if args.bin is not None:
        data = replace(data, bin=args.bin)
    return data
