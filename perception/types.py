"""What an estimator receives and returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from binpick.objects.model import ObjectModel

__all__ = ["PoseEstimate", "Target"]  # the observation is `sim.Observation`


@dataclass
class Target:
    """One object to estimate: its segment's mask in the observation and its identified CAD model.

    `T_cam_obj_true` (the true pose of the object the segment covers) is filled only for estimators that
    declare `uses_ground_truth = True` (the oracles); every other estimator sees None. Nothing names the
    true instance: seed a random generator from the mask and the model (`target_seed`).

    Attributes:
        mask: (H, W) bool, the segment at camera resolution.
        model: the identified CAD model.
        obj_id: the model's BOP object id, where the target comes from a BOP export.
        T_cam_obj_true: (4, 4) the true pose, for oracles only.
    """

    mask: np.ndarray  # (H, W) bool
    model: ObjectModel
    obj_id: int | None = None
    T_cam_obj_true: np.ndarray | None = None


def target_seed(target: Target) -> int:
    """A seed from what the estimator may see: the mask's pixels and the model's mesh, the same in every
    process and on every run."""
    import zlib

    key = zlib.crc32(np.packbits(np.asarray(target.mask, dtype=bool)).tobytes())
    return zlib.crc32(str(target.model.mesh_hash).encode() + target.model.name.encode(), key)


@dataclass
class PoseEstimate:
    """An estimated pose of the target in the camera frame, best hypothesis first.

    Attributes:
        T_cam_obj: (4, 4) the pose of the model in the camera frame.
        score: the estimator's own confidence (higher is surer).
        runtime: seconds, filled by the caller when the estimator leaves it at 0.
        hypotheses: the ranked (pose, score) alternatives, where the estimator keeps them.
    """

    T_cam_obj: np.ndarray  # (4, 4)
    score: float = 1.0
    runtime: float = 0.0  # seconds, filled by the caller if the estimator leaves it at 0
    hypotheses: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (pose, score), ranked

    def is_finite(self) -> bool:
        """Whether the pose and the score are finite numbers."""
        return bool(np.all(np.isfinite(self.T_cam_obj)) and np.isfinite(self.score))
