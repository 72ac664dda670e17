"""Run-folder files written whole or not at all: a temporary file beside the target, fsynced, then
renamed over it, so a kill at any moment leaves either the old file or the new one, never a part."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def write_atomically(path: Path, write: Callable[[Path], None]) -> Path:
    """Have `write` write a file whole at a temporary path beside `path` (with the same suffix, so that
    writers that pick the format by it, matplotlib's and OpenCV's, pick the same), then fsync it and
    rename it over `path`.

    Args:
        path: the file to replace or create.
        write: writes the whole content to the path it is given.

    Returns:
        `path`.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)  # mkstemp's file is private; the file it replaces is the user's
        with tmp.open("rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomically(path: Path, text: str) -> Path:
    """Write `text` to `path` atomically (the same folder holds the temporary file).

    Args:
        path: the file to replace or create.
        text: its whole new content.

    Returns:
        `path`.
    """
    return write_atomically(path, lambda tmp: tmp.write_text(text))
