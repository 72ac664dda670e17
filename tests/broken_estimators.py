"""Estimator plugins that misbehave, loaded by import path in the campaign tests."""

from __future__ import annotations

import numpy as np

from binpick.perception.types import PoseEstimate


class Raises:
    name = "raises"

    def estimate(self, obs, target):
        raise RuntimeError("model weights not found")


class ReturnsNaN:
    name = "nan"

    def estimate(self, obs, target):
        return PoseEstimate(np.full((4, 4), np.nan))


class ReturnsNone:
    name = "none"

    def estimate(self, obs, target):
        return None


def cannot_be_built(**options):
    raise ImportError("a missing CUDA library")


class KillsItsProcess:
    """Dies like a crash in native code would: no exception, no clean-up."""

    name = "kills"

    def estimate(self, obs, target):
        import os
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


class Sleeps:
    """Hangs in Python (a wait on a device that never answers): the attempt time limit interrupts it."""

    name = "sleeps"

    def estimate(self, obs, target):
        import time

        time.sleep(3600)


class SlowAndUnreachable:
    """Takes 1.5 s per estimate and puts every part 2 cm under the table's top, below the overhead camera,
    where every grasp collides with the table (refused fast): an attempt then plans for one detection
    after another."""

    name = "slow-unreachable"

    def estimate(self, obs, target):
        import time

        time.sleep(1.5)
        pose = np.eye(4)
        pose[:3, 3] = [0.0, 0.0, 0.68]  # the camera is 0.65 m above the floor, 0.66 m above the table
        return PoseEstimate(pose)


class HangsIgnoringSignals:
    """Hangs where no signal reaches it (SIGALRM blocked, as native code may leave it): only the
    campaign's watchdog can end it, by killing the worker."""

    name = "hangs"

    def estimate(self, obs, target):
        import signal
        import time

        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(3600)


class CrashesTheInterpreter:
    """A segmentation fault, as a broken native extension gives."""

    name = "segfault"

    def estimate(self, obs, target):
        import faulthandler

        faulthandler.disable()
        faulthandler._sigsegv()


class AllocatesUntilItFails:
    """Allocates memory until the allocator refuses (under an address-space limit of its own, so the
    machine is never at risk)."""

    name = "allocates"

    def estimate(self, obs, target):
        import resource

        import numpy as np

        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        with open("/proc/self/statm") as handle:
            in_use = int(handle.read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (in_use + 512 * 2**20, hard))
        hoard = []
        try:
            while True:
                hoard.append(np.ones(16 * 2**20, dtype=np.uint8))
        finally:
            hoard.clear()
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
