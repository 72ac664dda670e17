"""Where episodes run: in this process, in worker processes (each with its own renderer), or as Ray
tasks. Every backend yields (task, rows) as episodes finish, in any order."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tasks.campaign.config import CampaignConfig, CampaignError
from tasks.campaign.episode import close_environments, run_episode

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


def run_processes(
    config: CampaignConfig, tasks: list[Task], out: Path, workers: int
) -> Iterator[tuple[Task, list[dict]]]:
    """Worker processes started with 'spawn': a forked copy of a process that has used OpenGL or torch
    threads can deadlock."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker) as pool:
        with _environment(SINGLE_THREADED):  # the workers start while the tasks are submitted
            futures = {pool.submit(run_episode, config, e, i, out): (e, i) for e, i in tasks}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            for future in futures:
                future.cancel()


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
