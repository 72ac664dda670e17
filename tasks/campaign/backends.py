"""Where episodes run: in this process, in worker processes (each with its own renderer), or as Ray
tasks. Every backend yields (task, rows) as episodes finish, in any order."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from binpick.tasks import numerics
from binpick.tasks.campaign.config import CampaignConfig, CampaignError
from binpick.tasks.campaign.episode import close_cells, crash_rows, run_episode

Task = tuple[str, int]  # (estimator, episode)
BACKENDS = ("process", "ray")


# Single-threaded maths in every worker: W workers on W cores instead of W x cores threads fighting, and
# the same floating-point sums in every run (multi-threaded reductions, e.g. in open3d's ICP, differ in
# the last digits from run to run, and a RANSAC can then pick another hypothesis).
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _init_worker(parent: int | None = None, heartbeat: str | None = None) -> None:
    """Every worker: single-threaded torch, dies with its parent (Linux), leaves Ctrl-C to the parent
    (which stops the campaign cleanly), and reports its phases to the parent's watchdog."""
    import signal

    import torch

    torch.set_num_threads(1)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread (some Ray set-ups): the parent still stops it
        pass
    if parent is not None:
        die_with_parent(parent)
    if heartbeat is not None:
        global _heartbeat
        from binpick.tasks.campaign.watchdog import Heartbeat
        from binpick.tasks.grasping.limits import set_phase_listener

        _heartbeat = Heartbeat(Path(heartbeat))
        set_phase_listener(_heartbeat.phase)


_heartbeat = None  # this worker's Heartbeat, when the parent watches


def die_with_parent(parent: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (prctl PR_SET_PDEATHSIG), so that
    a `kill -9` of a campaign leaves no worker behind; exit at once if the parent is already gone."""
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:
        os._exit(1)


def _worker_episode(config: CampaignConfig, estimator: str, episode: int, out: Path) -> list[dict]:
    if _heartbeat is not None:
        _heartbeat.start(estimator, episode)
    return run_episode(config, estimator, episode, out)


@contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the processes started inside the block."""
    saved = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def run_serial(config: CampaignConfig, tasks: list[Task], out: Path) -> Iterator[tuple[Task, list[dict]]]:
    """In this process (workers=0: for debugging; multi-threaded estimators may differ in the last
    digits from a worker run)."""
    try:
        for task in tasks:
            yield task, run_episode(config, task[0], task[1], out)
    finally:
        close_cells()


def _pool(workers: int, out: Path) -> ProcessPoolExecutor:
    import multiprocessing

    from binpick.tasks.campaign.watchdog import clear

    clear(out)
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_init_worker,
        initargs=(os.getpid(), str(out)),
    )


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's workers now (a clean stop or a hang) and let the executor go."""
    processes = list(getattr(pool, "_processes", {}).values())
    for process in processes:
        if process.is_alive():
            process.kill()
    for process in processes:
        process.join(timeout=5)
    pool.shutdown(wait=False, cancel_futures=True)


def hang_rows(config: CampaignConfig, task: Task, phase: str) -> list[dict]:
    limit = config.settings.attempt_timeout
    return crash_rows(
        config,
        task,
        f"timeout: the worker was stuck in '{phase}' for more than {limit:g} s (the attempt time limit) "
        "plus a grace period without responding to it, and was killed and replaced; the episode's "
        "attempts so far are lost with it",
    )


def run_processes(
    config: CampaignConfig, tasks: list[Task], out: Path, workers: int
) -> Iterator[tuple[Task, list[dict]]]:
    """Worker processes started with 'spawn' (a forked copy of a process that has used OpenGL or torch
    threads can deadlock). A worker stuck in estimation or planning past the attempt time limit is
    killed by the watchdog: its episode is recorded as an episode error and the others rerun. A worker
    that dies outright (a crash in native code, a kill) breaks the pool: the unfinished episodes then
    run one at a time until the one that kills its worker is found; it is recorded as an episode error
    and the rest go on in parallel again. An interrupt (Ctrl-C, SIGTERM) kills the workers at once."""
    from concurrent.futures.process import BrokenProcessPool

    pending = list(tasks)
    while pending:
        done: list[Task] = []
        hung: dict[Task, str] = {}
        pool = _pool(min(workers, len(pending)), out)
        try:
            with _environment(SINGLE_THREADED):  # the workers start while the tasks are submitted
                futures = {pool.submit(_worker_episode, config, e, i, out): (e, i) for e, i in pending}
            for future, task in _watch(futures, config, out, hung):
                rows = future.result()
                done.append(task)
                yield task, rows
            pending = []
        except BrokenProcessPool:
            pending = [task for task in pending if task not in done]
            for task, phase in hung.items():
                pending.remove(task)
                yield task, hang_rows(config, task, phase)
            if not hung:  # a crash: find the culprit; the rest go on in parallel in the next round
                yield from _isolate_crash(config, pending, out)
        finally:
            stop_pool(pool)


def _watch(futures: dict, config: CampaignConfig, out: Path, hung: dict[Task, str]):
    """(future, task) as futures finish; meanwhile kill workers stuck past the attempt time limit,
    noting their tasks in `hung`."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from binpick.tasks.campaign.watchdog import overdue

    waiting = set(futures)
    while waiting:
        finished, waiting = wait(waiting, timeout=1.0, return_when=FIRST_COMPLETED)
        for future in finished:
            yield future, futures[future]
        for beat in overdue(out, config.settings.attempt_timeout):
            task = (beat.estimator, beat.episode)
            if task in futures.values() and task not in hung:
                hung[task] = str(beat.phase)
                try:
                    os.kill(beat.pid, 9)
                except ProcessLookupError:
                    pass


def _isolate_crash(
    config: CampaignConfig, pending: list[Task], out: Path
) -> Iterator[tuple[Task, list[dict]]]:
    """Run `pending` one at a time in one worker until one kills (or hangs) it: that one is recorded and
    removed from `pending`, whose rest the caller runs in parallel again; or all finish."""
    from concurrent.futures.process import BrokenProcessPool

    while pending:
        task = pending[0]
        hung: dict[Task, str] = {}
        pool = _pool(1, out)
        try:
            with _environment(SINGLE_THREADED):
                future = pool.submit(_worker_episode, config, task[0], task[1], out)
            for finished, _ in _watch({future: task}, config, out, hung):
                rows = finished.result()
        except BrokenProcessPool:
            pending.pop(0)
            if task in hung:
                yield task, hang_rows(config, task, hung[task])
            else:
                yield task, crash_rows(config, task, "the worker process died (a crash in native code?)")
            return
        finally:
            stop_pool(pool)
        pending.pop(0)
        yield task, rows


def run_ray(
    config: CampaignConfig, tasks: list[Task], out: Path, workers: int, address: str | None = None
) -> Iterator[tuple[Task, list[dict]]]:
    """The same episodes as Ray tasks: on a local Ray instance with `workers` CPUs, or on the cluster at
    `address` (or RAY_ADDRESS). The run folder must be on storage every node can write."""
    try:
        import ray
    except ImportError as error:
        raise CampaignError("--backend ray needs Ray: pip install 'binpick[ray]'") from error
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    from binpick.tasks.campaign.watchdog import clear, overdue

    clear(out)
    env_vars = dict(SINGLE_THREADED)
    # the level this process pins to: each worker pins to it where its own CPU has it (numerics.pin)
    env_vars[numerics.VARIABLE] = numerics.state()["level"]
    if not address:  # a local instance: its workers import what this process can (a user's plug-ins)
        import sys

        env_vars["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
    remote = ray.remote(num_cpus=1, max_retries=0, runtime_env={"env_vars": env_vars})(_ray_episode)
    pending = {remote.remote(config, e, i, str(out)): (e, i) for e, i in tasks}
    hung: dict = {}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in done:
                task = pending.pop(ref)
                if ref in hung:
                    yield task, hang_rows(config, task, hung.pop(ref))
                    continue
                try:
                    rows = ray.get(ref)
                except ray.exceptions.RayError as error:  # the worker died (a crash in native code)
                    rows = crash_rows(config, task, f"the Ray worker died: {type(error).__name__}")
                yield task, rows
            # a task stuck past the attempt time limit: its worker is killed (the heartbeat files need
            # the run folder on storage the driver can read, as the rows do)
            stuck = {(b.estimator, b.episode): b.phase for b in overdue(out, config.settings.attempt_timeout)}
            for ref, task in pending.items():
                if task in stuck and ref not in hung:
                    hung[ref] = str(stuck[task])
                    ray.cancel(ref, force=True)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def _ray_episode(config: CampaignConfig, estimator: str, episode: int, out: str) -> list[dict]:
    _init_worker(heartbeat=out)
    return _worker_episode(config, estimator, episode, Path(out))
