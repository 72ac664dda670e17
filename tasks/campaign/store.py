"""episodes.jsonl: one JSON line per pick attempt, appended, flushed and fsynced episode by episode,
so a run killed at any moment (even `kill -9`) loses at most the episodes in flight."""

from __future__ import annotations

import json
import logging
import os
from collections import defaultdict
from pathlib import Path

EPISODES_FILE = "episodes.jsonl"
logger = logging.getLogger(__name__)


def episode_key(row: dict) -> tuple[str, int]:
    return row["estimator"], int(row["episode"])


def read_rows(path: Path) -> list[dict]:
    """Every complete line; a truncated last line (a write cut short by a kill) is skipped."""
    if not path.exists():
        return []
    rows = []
    lines = path.read_bytes().split(b"\n")
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as error:
            if number == len(lines):  # the last line, without its newline: cut short
                logger.warning("%s: ignoring a truncated last line", path)
                continue
            raise ValueError(f"{path}:{number}: not a JSON line ({error})") from error
    return rows


def complete_episodes(rows: list[dict]) -> dict[tuple[str, int], list[dict]]:
    """Rows grouped by (estimator, episode), only for episodes with all their attempt lines."""
    groups: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for row in rows:
        groups[episode_key(row)].append(row)
    return {
        key: sorted(group, key=lambda r: r["attempt"])
        for key, group in groups.items()
        if len(group) == group[0]["attempts_in_episode"]
    }


class EpisodeLog:
    """Appends whole episodes to episodes.jsonl durably."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / EPISODES_FILE

    def keep_only(self, episodes: dict[tuple[str, int], list[dict]]) -> None:
        """Rewrite the file (atomically) with just these complete episodes: drops partial ones."""
        tmp = self.path.with_suffix(".jsonl.tmp")
        with tmp.open("w") as handle:
            for key in sorted(episodes):
                for row in episodes[key]:
                    handle.write(json.dumps(row) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, self.path)

    def append(self, rows: list[dict]) -> None:
        with self.path.open("a") as handle:
            handle.write("".join(json.dumps(row) + "\n" for row in rows))
            handle.flush()
            os.fsync(handle.fileno())
