"""Estimator plugins that misbehave, loaded by import path in the campaign tests."""

from __future__ import annotations

import numpy as np

from perception.types import PoseEstimate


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
