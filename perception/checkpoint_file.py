"""Reading a checkpoint file a user names: tensors and plain containers only, never code.

`torch.load` with `weights_only=True` unpickles nothing but tensors, numbers, strings and the built-in
containers, so a crafted file cannot run code on load; every other failure (a missing, truncated or
foreign file) becomes one error that names the file and what was expected.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from binpick.objects.errors import BinpickError
from binpick.perception.errors import CheckpointError

# numpy scalars (a float64 score kept in a checkpoint's counters) rebuild numbers only: allowed.
NUMPY_SCALARS = [
    np._core.multiarray.scalar,
    np.dtype,
    *(type(np.dtype(t)) for t in ("f4", "f8", "i4", "i8", "b1")),
]


def read_checkpoint(
    path: str | Path,
    what: str,
    keys: tuple[str, ...] = (),
    error: type[BinpickError] = CheckpointError,
    device: str | torch.device = "cpu",
) -> dict[str, Any]:
    """The dictionary a checkpoint file holds, loaded without running any code.

    Args:
        path: the file.
        what: what it should be, for the messages (e.g. "MatchU weights").
        keys: entries it must have.
        error: the error class to raise (a `BinpickError`).
        device: where the tensors are loaded.

    Returns:
        The loaded dictionary.

    Raises:
        error: no such file, a file that is not a PyTorch checkpoint (corrupt, truncated, another
            format), one holding anything but tensors and plain containers (refused unloaded), or one
            missing `keys`.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}")
    try:
        with torch.serialization.safe_globals(NUMPY_SCALARS):
            data = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as unpickling:
        text = str(unpickling)
        reason = next((line.strip() for line in text.splitlines() if "GLOBAL" in line), None)
        if reason is None:  # no forbidden object named: bytes that are no pickle torch can read
            raise error(
                f"{path} is not a readable {what} file (corrupt, truncated or another format)"
            ) from None
        raise error(
            f"{path}: refused to load as {what}: it holds objects other than tensors and plain containers, "
            f"which could run code when loaded ({reason})"
        ) from None
    except (  # the weights-only unpickler stumbling on bytes that are no pickle: IndexError, KeyError, ...
        RuntimeError,
        EOFError,
        OSError,
        ValueError,
        IndexError,
        KeyError,
        TypeError,
        AttributeError,
        zipfile.BadZipFile,
        UnicodeDecodeError,
    ) as broken:
        raise error(
            f"{path} is not a readable {what} file (corrupt, truncated or another format): {broken}"
        ) from broken
    if not isinstance(data, dict):
        raise error(f"{path} is not {what}: it holds a {type(data).__name__}, not a dictionary of entries")
    missing = [key for key in keys if key not in data]
    if missing:
        raise error(f"{path} is not {what}: it has no {', '.join(repr(k) for k in missing)} entry")
    return data
