"""Pose estimation: the estimator interface and registry, point-cloud helpers, BOP metrics, baselines."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; a user's choice wins

from perception.estimator import EstimatorError, PoseEstimator, available, create, register
from perception.types import PoseEstimate, Target

__all__ = [
    "EstimatorError",
    "PoseEstimate",
    "PoseEstimator",
    "Target",
    "available",
    "create",
    "register",
]
