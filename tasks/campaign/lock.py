"""One writer per run folder: an advisory lock (`fcntl.flock`) on `OUT/.lock`, held for the whole
campaign. The kernel drops it when the holder exits, however it exits, so a killed campaign never
leaves a stale lock behind."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from binpick.tasks.errors import CampaignError

LOCK_FILE = ".lock"


class RunLock:
    """`with RunLock(folder):` or CampaignError naming the folder and the holder's pid."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_FILE
        self._handle = None

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle = self.path.open("a+")
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            handle.close()
            raise CampaignError(
                f"{self.path.parent} is being written by another campaign (pid {holder}); wait for it to "
                "finish, or choose another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        self._handle = handle
        return self

    def __exit__(self, *exc: object) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle.fileno(), fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None
