"""Oracles: the ground-truth pose, exact or with controlled noise (to map pose error to grasp success)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Observation


class OracleEstimator:
    """Returns the ground truth: the upper bound of every pose-dependent metric."""

    name = "oracle"
    uses_ground_truth = True

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        if target.T_cam_obj_true is None:
            raise ValueError("the oracle needs target.T_cam_obj_true (the runner fills it for oracles)")
        return PoseEstimate(T_cam_obj=target.T_cam_obj_true.copy(), score=1.0)


class NoisyOracleEstimator:
    """Ground truth rotated by `rotation_deg` about a random axis and shifted by `translation_mm` in a
    random direction; the directions come from a generator seeded by `seed` and the target."""

    uses_ground_truth = True

    def __init__(self, rotation_deg: float = 5.0, translation_mm: float = 5.0, seed: int = 0) -> None:
        self.rotation_deg = float(rotation_deg)
        self.translation_mm = float(translation_mm)
        self.seed = int(seed)
        self.name = f"oracle-noisy(r={self.rotation_deg:g}deg,t={self.translation_mm:g}mm)"

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        if target.T_cam_obj_true is None:
            raise ValueError("the noisy oracle needs target.T_cam_obj_true (the runner fills it for oracles)")
        # Seeded per target so that the perturbation does not depend on the order of calls.
        key = int(np.abs(target.T_cam_obj_true[:3, 3] * 1e6).sum())
        rng = np.random.default_rng([self.seed, key])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        noise = np.eye(4)
        noise[:3, :3] = Rotation.from_rotvec(axis * np.radians(self.rotation_deg)).as_matrix()
        pose = target.T_cam_obj_true.copy()
        # rotate about the object's own origin, then translate in the camera frame
        pose[:3, :3] = pose[:3, :3] @ noise[:3, :3]
        pose[:3, 3] += direction * self.translation_mm / 1000.0
        return PoseEstimate(T_cam_obj=pose, score=1.0)
