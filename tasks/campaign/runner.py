"""Run a campaign into a run folder: config.json, episodes.jsonl (appended as episodes finish),
summary.json / summary.md, plots, overlays and report.html. Resumable after any interruption."""

from __future__ import annotations

import json
import shutil
import signal
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from binpick.tasks.campaign.atomic import write_text_atomically
from binpick.tasks.campaign.backends import BACKENDS, run_processes, run_ray, run_serial
from binpick.tasks.campaign.checks import check_campaign
from binpick.tasks.campaign.config import CONFIG_FILE, CampaignConfig, CampaignError
from binpick.tasks.campaign.lock import RunLock
from binpick.tasks.campaign.plots import write_plots
from binpick.tasks.campaign.report import write_report
from binpick.tasks.campaign.store import EpisodeLog, complete_episodes, read_rows
from binpick.tasks.campaign.summary import is_push, summarize, write_summary
from binpick.tasks.campaign.watchdog import HEARTBEAT_DIR
from binpick.tasks.errors import CampaignInterrupted
from binpick.tasks.provenance import PROVENANCE_FILE, environment_differences, provenance


@dataclass
class CampaignResult:
    folder: Path
    summary: dict
    report: Path
    episodes_run: int  # by this call (a resumed run skips the finished ones)


def _prepare(
    config: CampaignConfig, out: Path, resume: bool, other_environment: bool = False
) -> dict[tuple[str, int], list[dict]]:
    """Create or check the run folder (its settings, and on resume its environment); returns the
    episodes already complete in it."""
    out.mkdir(parents=True, exist_ok=True)
    log = EpisodeLog(out)
    if not resume and log.path.exists() and log.path.stat().st_size > 0:
        raise CampaignError(
            f"{out} already holds a campaign's episodes; pass --resume to continue it, or choose another --out"
        )
    previous = None
    if (out / CONFIG_FILE).exists():
        try:
            previous = CampaignConfig.read(out)
        except (ValueError, KeyError, TypeError) as error:
            raise CampaignError(f"{out / CONFIG_FILE} is not a campaign config ({error})") from error
        if resume and previous != config:
            changes = "; ".join(previous.differences(config))
            raise CampaignError(
                f"cannot resume {out}: it was started with other settings ({changes}). Resume with the "
                "original settings, or start the new campaign in another --out"
            )
    _record_provenance(out, resume, other_environment)
    if previous != config:  # a resume of the same settings leaves config.json as it is
        config.write(out)
    done = complete_episodes(read_rows(log.path)) if resume else {}
    log.keep_only(done)  # drops the lines of episodes cut short (they run again)
    return done


def _record_provenance(out: Path, resume: bool, other_environment: bool) -> None:
    """Write provenance.json for a new run; on resume, refuse another environment (CPU level, package
    versions, binpick) unless `other_environment`, and then record it beside the first."""
    path = out / PROVENANCE_FILE
    now = provenance()
    if not (resume and path.exists()):
        write_text_atomically(path, json.dumps({"first": now, "resumed": []}, indent=1) + "\n")
        return
    record = json.loads(path.read_text())
    changes = environment_differences(record["first"], now)
    if changes and not other_environment:
        raise CampaignError(
            f"cannot resume {out} here: its rows so far came from another environment ({'; '.join(changes)}); "
            "rows may differ between machines, so resume where it started, or pass --other-environment to "
            "resume anyway (recorded in provenance.json)"
        )
    record["resumed"].append(now)
    write_text_atomically(path, json.dumps(record, indent=1) + "\n")


def run_campaign(
    config: CampaignConfig,
    out: Path,
    workers: int = 1,
    backend: str = "process",
    resume: bool = False,
    progress: bool = True,
    ray_address: str | None = None,
    other_environment: bool = False,
) -> CampaignResult:
    """Run every (estimator, episode) not yet complete in `out`, then write the summary and report.

    Every setting is checked first (nothing is written before); one campaign at a time writes a run
    folder; SIGINT or SIGTERM stops it within seconds with the finished episodes kept.

    Args:
        config: the estimators, the seeded episodes and the pick settings.
        out: the run folder (episodes.jsonl, summary.json / .md, report.html, overlays, provenance).
        workers: spawned worker processes with single-threaded maths (the rows do not depend on the
            count); 0 runs the episodes in this process.
        backend: "process" or "ray".
        resume: continue the campaign already in `out`.
        progress: show a progress bar.
        ray_address: a Ray cluster's address (the "ray" backend; default: a local instance).
        other_environment: with `resume`, continue on another CPU level, kernel level or package set
            (recorded in provenance.json beside the first).

    Returns:
        The summary and the paths of what was written.

    Raises:
        CampaignError: a bad setting, a folder that holds another campaign (or is being written by one,
            naming its pid), or a resume from another environment.
        CampaignInterrupted: SIGINT or SIGTERM; `resume=True` continues it.
    """
    if backend not in BACKENDS:
        raise CampaignError(f"unknown backend '{backend}'; use one of {BACKENDS}")
    out = Path(out)
    check_campaign(config, out)
    with RunLock(out):
        return _run_locked(config, out, workers, backend, resume, progress, ray_address, other_environment)


def _run_locked(
    config: CampaignConfig,
    out: Path,
    workers: int,
    backend: str,
    resume: bool,
    progress: bool,
    ray_address: str | None,
    other_environment: bool,
) -> CampaignResult:
    done = _prepare(config, out, resume, other_environment)
    tasks = [
        (estimator, episode)
        for episode in range(config.episodes)
        for estimator in config.estimators
        if (estimator, episode) not in done
    ]
    if backend == "ray":
        stream = run_ray(config, tasks, out, max(1, workers), ray_address)
    elif workers >= 1 and tasks:
        stream = run_processes(config, tasks, out, min(workers, len(tasks)))
    else:
        stream = run_serial(config, tasks, out)
    log = EpisodeLog(out)
    attempts = sum(not is_push(r) for rows in done.values() for r in rows)  # pick attempts
    successes = sum(bool(r.get("is_success")) for rows in done.values() for r in rows)
    bar = tqdm(total=len(tasks), desc="episodes", unit="ep", disable=not progress, dynamic_ncols=True)
    stopped = {}
    try:
        with _interruptible(stopped):
            for task, rows in stream:
                log.append(rows)
                done[task] = rows
                attempts += sum(not is_push(r) for r in rows)
                successes += sum(bool(r.get("is_success")) for r in rows)
                bar.set_postfix_str(f"success {successes}/{attempts} ({successes / max(attempts, 1):.0%})")
                bar.update(1)
    except KeyboardInterrupt:
        stream.close()  # kills the workers
        bar.close()
        number = stopped.get("signal", signal.SIGINT)
        total = len(config.estimators) * config.episodes
        raise CampaignInterrupted(
            f"stopped by {signal.Signals(number).name}: {len(done)} of {total} episodes are finished and "
            f"kept in {out / 'episodes.jsonl'}, the unfinished ones were dropped; continue with --resume",
            number,
        ) from None
    bar.close()
    shutil.rmtree(out / HEARTBEAT_DIR, ignore_errors=True)  # the workers are gone
    return finish(config, out, done, episodes_run=len(tasks))


def finish(
    config: CampaignConfig, out: Path, done: dict[tuple[str, int], list[dict]], episodes_run: int = 0
) -> CampaignResult:
    """Summary, plots and report from the complete episodes."""
    summary = summarize(config, done)
    if (out / PROVENANCE_FILE).exists():
        summary["provenance"] = json.loads((out / PROVENANCE_FILE).read_text())
    write_summary(out, summary)
    rows_by_estimator: dict[str, list[dict]] = defaultdict(list)
    for (estimator, _), rows in sorted(done.items()):
        rows_by_estimator[estimator].extend(rows)
    ordered = {name: rows_by_estimator.get(name, []) for name in config.estimators}
    write_plots(out, ordered)
    report = write_report(out, summary, ordered)
    return CampaignResult(out, summary, report, episodes_run)


@contextmanager
def _interruptible(stopped: dict):
    """SIGTERM (a CI job's time-out, `kill`) stops a campaign as Ctrl-C does: a KeyboardInterrupt in the
    main thread; the signal that stopped it goes in `stopped`."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(number: int, _frame: object) -> None:
        stopped["signal"] = number
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
