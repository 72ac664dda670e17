"""On-disk cache of expensive per-mesh results, keyed by content; safe for concurrent writers.

The folder is `$BINPICK_CACHE_DIR` if set, else `~/.cache/binpick`. Entries are `.npz` files written to
a temporary name and renamed into place, so a reader never sees half a file and two processes filling
the same entry at once both succeed (the last rename wins with identical content).
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_ENV = "BINPICK_CACHE_DIR"


def cache_dir() -> Path:
    """The cache folder (created on first use)."""
    root = os.environ.get(CACHE_ENV) or os.path.join(os.path.expanduser("~"), ".cache", "binpick")
    path = Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


def entry_path(kind: str, key: str) -> Path:
    """Path of the cache entry `kind/key.npz`."""
    folder = cache_dir() / kind
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{key}.npz"


def load(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """Arrays of a cache entry, or None if it is missing or unreadable (a corrupt entry is recomputed)."""
    path = entry_path(kind, key)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):  # e.g. a truncated zip
        return None


def store(kind: str, key: str, arrays: dict[str, np.ndarray]) -> Path:
    """Write a cache entry atomically."""
    path = entry_path(kind, key)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{key}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def cached(kind: str, key: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The cached entry, computing and storing it on a miss."""
    found = load(kind, key)
    if found is not None:
        return found
    arrays = compute()
    store(kind, key, arrays)
    return arrays
