"""Reading a training config from JSON into its dataclass: the one loader both trainers use."""

from __future__ import annotations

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
