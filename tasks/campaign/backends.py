"""Where episodes run: in this process, in worker processes (each with its own renderer), or as Ray
tasks. Every backend yields (task, rows) as episodes finish, in any order."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from tasks.campaign.config import CampaignConfig, CampaignError
from tasks.campaign.episode import close_environments, crash_rows, run_episode

Task = tuple[str, int]  # (estimator, episode)
BACKENDS = ("process", "ray")


# Single-threaded maths in every worker: W workers on W cores instead of W x cores threads fighting, and
# the same floating-point sums in every run (multi-threaded reductions, e.g. in open3d's ICP, differ in
# the last digits from run to run, and a RANSAC can then pick another hypothesis).
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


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
        close_environments()


def _pool(workers: int) -> ProcessPoolExecutor:
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker)


def run_processes(
    config: CampaignConfig, tasks: list[Task], out: Path, workers: int
) -> Iterator[tuple[Task, list[dict]]]:
    """Worker processes started with 'spawn' (a forked copy of a process that has used OpenGL or torch
    threads can deadlock). A worker that dies outright (a crash in native code, a kill) breaks the pool:
    the unfinished episodes then run one at a time until the one that kills its worker is found; it is
    recorded as an episode error and the rest go on in parallel again."""
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = list(tasks)
    while pending:
        done: list[Task] = []
        try:
            with _pool(min(workers, len(pending))) as pool:
                with _environment(SINGLE_THREADED):  # the workers start while the tasks are submitted
                    futures = {pool.submit(run_episode, config, e, i, out): (e, i) for e, i in pending}
                try:
                    for future in as_completed(futures):
                        rows = future.result()
                        done.append(futures[future])
                        yield futures[future], rows
                finally:
                    for future in futures:
                        future.cancel()
            pending = []
        except BrokenProcessPool:
            pending = [task for task in pending if task not in done]
            yield from _isolate_crash(config, pending, out)


def _isolate_crash(
    config: CampaignConfig, pending: list[Task], out: Path
) -> Iterator[tuple[Task, list[dict]]]:
    """Run `pending` one at a time in one worker until one kills it (recorded, removed) or all finish."""
    from concurrent.futures.process import BrokenProcessPool

    with _pool(1) as pool:
        while pending:
            task = pending[0]
            try:
                with _environment(SINGLE_THREADED):
                    future = pool.submit(run_episode, config, task[0], task[1], out)
                rows = future.result()
            except BrokenProcessPool:
                pending.pop(0)
                yield task, crash_rows(config, task, "the worker process died (a crash in native code?)")
                return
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
    remote = ray.remote(num_cpus=1, runtime_env={"env_vars": SINGLE_THREADED})(_ray_episode)
    pending = {remote.remote(config, e, i, str(out)): (e, i) for e, i in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def _ray_episode(config: CampaignConfig, estimator: str, episode: int, out: str) -> list[dict]:
    _init_worker()
    return run_episode(config, estimator, episode, Path(out))
