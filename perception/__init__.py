"""Pose estimation: the estimator interface and registry, point-cloud helpers, BOP metrics, baselines."""

from binpick.perception.estimator import EstimatorError, PoseEstimator, available, create, register
from binpick.perception.types import PoseEstimate, Target

__all__ = [
    "EstimatorError",
    "PoseEstimate",
    "PoseEstimator",
    "Target",
    "available",
    "create",
    "register",
]
