"""Run-folder files written whole or not at all: a temporary file beside the target, fsynced, then
renamed over it, so a kill at any moment leaves either the old file or the new one, never a part."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_text_atomically(path: Path, text: str) -> Path:
    """Write `text` to `path` atomically (the same folder holds the temporary file).

    Args:
        path: the file to replace or create.
        text: its whole new content.

    Returns:
        `path`.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
