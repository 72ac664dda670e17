"""One campaign episode in a worker, driving the pick engine (`tasks.cell.PickCell`) directly: a seeded
bin, pick attempts until the robot sees nothing (or nothing is left worth a try, or the attempt budget
is spent), one row per attempt. Whatever goes wrong ends up in a row, never in the caller."""

from __future__ import annotations

import re
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from binpick.tasks.campaign.config import CampaignConfig
from binpick.tasks.grasping.limits import AttemptTimeout
from binpick.tasks.grasping.outcome import Reason

# Row fields that depend on the machine's speed, not on the seed: left out when comparing runs.
WALL_CLOCK_FIELDS = ("estimator_runtime", "wall_time", "segmenter_runtime")


def seeded_fields(row: dict, ignored: tuple[str, ...] = ()) -> dict:
    """What a rerun of a row's seed reproduces: the row without its WALL_CLOCK_FIELDS (its passed-over
    entries' too, which time their own estimates) and without the fields in `ignored`."""
    dropped = {*WALL_CLOCK_FIELDS, *ignored}
    kept = {k: v for k, v in row.items() if k not in dropped}
    if isinstance(kept.get("passed_over"), list):
        kept["passed_over"] = [
            {k: v for k, v in entry.items() if k not in WALL_CLOCK_FIELDS}
            if isinstance(entry, dict)
            else entry
            for entry in kept["passed_over"]
        ]
    return kept


_cells: dict[tuple, tuple[Any, Any, Any]] = {}  # per worker: one cell (and renderer) per estimator


def _cell(config: CampaignConfig, estimator: str) -> tuple[Any, Any, Any]:
    """The worker's pick cell for this estimator and these settings, with the estimator and segmenter."""
    from binpick.tasks.cell import PickCell

    key = (estimator, config.settings)
    if key not in _cells:
        cell, ref = PickCell(), config.ref(estimator)
        _cells[key] = (cell, cell.estimator(ref.name, ref.options), cell.segmenter(config.settings.segmenter))
    return _cells[key]


def close_cells() -> None:
    """Close this worker's cells (their renderers)."""
    while _cells:
        _cells.popitem()[1][0].close()


def safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-")


# info entries a row does not copy as they are: the grasp (abridged below), and what the row says otherwise
_NOT_IN_ROWS = ("grasp", "attempt", "estimator", "detection_index", "passed_over_indices")


def _row(config: CampaignConfig, estimator: str, episode: int, attempt: int, **fields: Any) -> dict:
    return {
        "estimator": estimator,
        "episode": episode,
        "seed": config.seed + episode,
        "attempt": attempt,
        **fields,
    }


def run_episode(
    config: CampaignConfig,
    estimator: str,
    episode: int,
    out: Path | None = None,
    clips: ClipRequest | None = None,
) -> list[dict]:
    """All attempt rows of one episode. Policy: the least-tried object, highest first; an object whose
    attempt ended before the fingers closed (no estimate, no reachable grasp, IK failure, the hand
    touching the tray) waits until another pick changes the bin; the episode ends when the bin is empty,
    nothing is left worth a try, or the attempt budget is spent. `attempts_in_episode` is set on each
    row at the end (a resumed run uses it to tell complete episodes from cut ones). With `out`, the
    first `overlay_episodes` episodes save an overlay per attempt and a clip of each failed attempt
    (`clips` asks for others: `binpick replay`)."""
    rows: list[dict] = []
    if clips is None and out is not None and episode < config.overlay_episodes:
        clips = ClipRequest(out)
    try:
        _run(config, estimator, episode, out, rows, clips)
    except (Exception, AttemptTimeout) as error:  # a crash or a hung phase is recorded, the run goes on
        rows.append(
            _row(
                config,
                estimator,
                episode,
                len(rows) + 1,
                reason=str(Reason.EPISODE_ERROR),
                is_success=False,
                detail=f"{type(error).__name__}: {error}",
                traceback=traceback.format_exc(limit=8),
            )
        )
    for row in rows:
        row["attempts_in_episode"] = len(rows)
    return rows


def crash_rows(config: CampaignConfig, task: tuple[str, int], detail: str) -> list[dict]:
    """The row of an episode whose worker died before it could report."""
    estimator, episode = task
    row = _row(
        config, estimator, episode, 1, reason=str(Reason.EPISODE_ERROR), is_success=False, detail=detail
    )
    return [{**row, "attempts_in_episode": 1}]


@dataclass(frozen=True)
class ClipRequest:
    """Which attempts of an episode get a clip, and where it goes (`folder/overlays/clips/`): every
    failed one by default, or the attempts named (a replay: whatever their outcome)."""

    folder: Path
    attempts: frozenset[int] | None = None  # None: every failed attempt
    subfolder: str = "overlays/clips"

    def wants(self, attempt: int, row: dict) -> bool:
        if self.attempts is not None:
            return attempt in self.attempts
        return not row.get("is_success") and row.get("reason") != str(Reason.PUSHED)

    def records(self, attempt: int) -> bool:
        return self.attempts is None or attempt in self.attempts


def _run(
    config: CampaignConfig,
    estimator: str,
    episode: int,
    out: Path | None,
    rows: list[dict],
    clips: ClipRequest | None = None,
) -> None:
    from binpick.tasks.cell import scene_seed
    from binpick.tasks.grasping.policy import STIRS_WITHOUT_PICK, AttemptMemory, choose_detection

    cell, estimator_object, segmenter = _cell(config, estimator)
    seed = scene_seed(config.seed + episode)  # the bin BinPick-v0.reset(seed=config.seed + episode) builds
    cell.reset(config.settings, seed, estimator_object, segmenter)
    recorder = None
    if clips is not None:
        from binpick.tasks.campaign.clips import ClipRecorder

        recorder = ClipRecorder(cell.scene)
        cell.pick_attempt.controller.observers.append(recorder)
    memory = AttemptMemory()
    stirs = 0  # stirs since the last pick
    while True:
        detections = cell.detections
        left = [k for k, d in enumerate(detections) if memory.set_aside(d.mask)]  # for the bin's rest
        candidates = [k for k, d in enumerate(detections) if k not in left and not memory.declined(d.mask)]
        remaining = cell.remaining()  # ground truth: for the rows, never to decide what to do
        stirring = False
        if not detections:  # the robot sees nothing: the episode ends, recorded when parts are still there
            if not remaining:
                break
            index = 0
        elif not candidates:  # nothing left worth another try
            # a dead end of the grasps (the last attempt found none for any detection, nor a push) is
            # stirred; one of the estimator's (no estimate, a timeout) is not
            dead_end = bool(rows) and rows[-1]["reason"] == str(Reason.NO_REACHABLE_GRASP)
            if not (config.settings.stir and dead_end) or stirs >= STIRS_WITHOUT_PICK or cell.budget_spent:
                break
            stirring, index = True, -1
        else:
            index = choose_detection(cell.last_observation.depth, cell.labels, candidates, memory)
        seen = cell.last_observation
        if recorder is not None and clips.records(len(rows) + 1):
            recorder.start()
        step = cell.stir() if stirring else cell.act(index, set_aside=left)
        if stirring and step.report is None:  # no tool has a sweep: the dead end stands
            if recorder is not None:
                recorder.stop()
            break
        info = step.as_row()
        states = recorder.stop() if recorder is not None else []
        stirs = stirs + 1 if stirring else 0 if info.get("is_success") else stirs
        if stirring:
            info["detection_index"] = None
        acted = info.get("detection_index", index)  # another detection when the target was passed over
        mask = detections[acted].mask if detections and acted is not None else None
        first_try = mask is None or memory.tries(mask) == 0
        row = _row(
            config,
            estimator,
            episode,
            len(rows) + 1,
            scene_seed=seed,
            first_try=first_try,
            objects_in_bin=len(remaining),
            estimator_name=info.get("estimator"),
            **{k: v for k, v in info.items() if k not in _NOT_IN_ROWS},
        )
        if info.get("grasp"):
            row["grasp"] = {
                k: info["grasp"][k]
                for k in ("width", "opening", "score", "clearance", "index", "hold_margin")
                if k in info["grasp"]
            }
        instance = int(info.get("instance_id") or 0)
        if out is not None and episode < config.overlay_episodes and instance in seen.truth.poses:
            T_cam_obj_true = np.linalg.inv(seen.T_world_cam) @ seen.truth.poses[instance]
            row["overlay"] = _save_overlay(
                out, estimator, episode, len(rows) + 1, seen, instance, T_cam_obj_true, cell
            )
        if states and clips.wants(len(rows) + 1, row):
            row["clip"] = _save_clip(clips, estimator, episode, len(rows) + 1, states, cell, info)
        rows.append(row)
        if stirring:  # the pile moved: declined parts near what changed are worth another try
            memory.bin_changed(cell.last_observation.depth)
            continue
        if mask is None:
            break
        depth = cell.last_observation.depth  # the frame after the attempt
        unchanged = bool(info.get("bin_unchanged", Reason(info["reason"]).leaves_bin_unchanged))
        memory.record(mask, unchanged, depth)
        if info.get("sensed_failure"):  # the hand reached it and its sensors said it held nothing
            memory.record_failure(mask)
        row["set_aside"] = memory.set_aside_count  # parts set aside in this bin so far
        if info["reason"] == str(Reason.NO_REACHABLE_GRASP):  # every detection planned for had nothing
            for k in info.get("passed_over_indices", []):  # either: not asked again until the bin
                memory.record(detections[k].mask, True, depth)  # changes near them
        # (nothing seen now: the next turn records it and ends the episode)
        if cell.detections and cell.budget_spent:
            break


def _save_clip(
    clips: ClipRequest, estimator: str, episode: int, attempt: int, states: list, cell: Any, info: dict
) -> str:
    """The attempt's clip from its recorded joint states (the overhead and viewer cameras, the planned
    grasp drawn) in the request's folder; returns its path relative to the folder."""
    from binpick.tasks.campaign.clips import compose, render_states, save_clip

    frames = render_states(cell.scene, states)
    relative = Path(clips.subfolder) / f"{safe_name(estimator)}_ep{episode:03d}_a{attempt:02d}.gif"
    caption = f"episode {episode} attempt {attempt}: {info.get('object') or '?'}, {info.get('reason')}"
    save_clip(clips.folder / relative, compose(cell.scene, frames, info.get("grasp")), caption)
    return str(relative)


def _save_overlay(
    out: Path,
    estimator: str,
    episode: int,
    attempt: int,
    seen: Any,
    instance: int,
    T_true: np.ndarray,
    cell: Any,
) -> str:
    from binpick.tasks.campaign.overlay import draw_overlay

    model = cell.scene.object_models[instance - 1]
    relative = Path("overlays") / f"{safe_name(estimator)}_ep{episode:03d}_a{attempt:02d}.png"
    draw_overlay(seen.rgb, seen.K, model, T_true, cell.last_estimate, out / relative)
    return str(relative)
