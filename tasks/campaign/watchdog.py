"""Which phase each campaign worker is in, and since when: heartbeat files the workers write and the
parent reads, so that a worker stuck in one phase past the attempt time limit (code that blocks the
in-process timer, or never returns to the interpreter) can be found, killed and replaced.

One small JSON file per worker process in `OUT/.workers/`, replaced atomically on every phase change.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from binpick.tasks.grasping.limits import phase_limit

HEARTBEAT_DIR = ".workers"
# the phases the attempt time limit covers: user plug-ins (segmenter, estimator), planning, and the scene's
# own set-up (building and settling a bin, the segmenter's templates)
WATCHED_PHASES = ("reset", "templates", "segment", "estimate", "plan")


def grace(limit: float) -> float:
    """Extra seconds the parent waits past the limit before it kills a worker (the in-process timer
    fires at the limit; a worker that still has not moved on is stuck)."""
    return 5.0 + 0.25 * limit


@dataclass(frozen=True)
class Beat:
    pid: int
    estimator: str
    episode: int
    phase: str | None
    since: float  # time.time() when the phase began


class Heartbeat:
    """A worker's side: records the task and the phase it is in."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder) / HEARTBEAT_DIR
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / f"{os.getpid()}.json"
        self.task: tuple[str, int] | None = None

    def start(self, estimator: str, episode: int) -> None:
        self.task = (estimator, episode)
        self.phase(None)

    def phase(self, name: str | None) -> None:
        if self.task is None:
            return
        record = {"pid": os.getpid(), "estimator": self.task[0], "episode": self.task[1], "phase": name}
        record["since"] = time.time()
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record))
        os.replace(tmp, self.path)


def overdue(folder: Path, limit: float, now: float | None = None) -> list[Beat]:
    """Workers in a watched phase for longer than the limit plus its grace."""
    if limit <= 0:
        return []
    now = time.time() if now is None else now
    late = []
    for path in (Path(folder) / HEARTBEAT_DIR).glob("*.json"):
        try:
            beat = Beat(**json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            continue  # being replaced, or a worker's leftover: the next poll reads it
        allowed = phase_limit(beat.phase, limit)
        if beat.phase in WATCHED_PHASES and now - beat.since > allowed + grace(allowed):
            late.append(beat)
    return late


def clear(folder: Path) -> None:
    """Forget the heartbeats of workers gone (a new pool starts)."""
    for path in (Path(folder) / HEARTBEAT_DIR).glob("*"):
        path.unlink(missing_ok=True)
