"""An estimator that records what reaches it (importable by campaign workers: tests/ is on sys.path)."""

from __future__ import annotations

import json
import os
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np

from binpick.perception.types import PoseEstimate

GROUND_TRUTH_NAMES = ("mask", "ids", "names", "full_masks", "truth", "instances", "poses", "T_world_obj")


def reachable(obs, target) -> dict:
    """What an estimator can reach from its two arguments: attribute names, and ground-truth leaks."""
    obs_fields = sorted(f.name for f in fields(obs)) if is_dataclass(obs) else sorted(vars(obs))
    leaks = [name for name in GROUND_TRUTH_NAMES if hasattr(obs, name)]
    target_fields = sorted(f.name for f in fields(target))
    # the target's mask may be its own pixels only: a boolean image, not the instance map
    mask = np.asarray(target.mask)
    return {
        "obs_type": type(obs).__name__,
        "obs_fields": obs_fields,
        "leaks": leaks,
        "target_fields": target_fields,
        "mask_dtype": str(mask.dtype),
        "truth_pose_given": target.T_cam_obj_true is not None,
    }


class Spy:
    """Returns a fixed pose; appends what it could reach to $SPY_LOG (one JSON line per call)."""

    name = "spy"

    def estimate(self, obs, target):
        record = reachable(obs, target)
        path = os.environ.get("SPY_LOG")
        if path:
            with Path(path).open("a") as log:
                log.write(json.dumps(record) + "\n")
        pose = np.eye(4)
        pose[2, 3] = 0.6
        return PoseEstimate(T_cam_obj=pose, score=0.1)
