"""What a pick attempt ends with."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


class Reason(StrEnum):
    SUCCESS = "success"
    NO_ESTIMATE = "no_estimate"
    NO_REACHABLE_GRASP = "no_reachable_grasp"
    IK_FAILED = "ik_failed"
    COLLISION = "collision"
    MISSED = "missed"
    SLIPPED = "slipped"
    WRONG_OBJECT = "wrong_object"
    SIM_UNSTABLE = "sim_unstable"
    INVALID_ACTION = "invalid_action"


@dataclass
class Grasp:
    """A parallel-jaw grasp in the world frame, chosen from the estimated pose only."""

    T_world_tcp: np.ndarray  # (4, 4): z = approach, y = closing axis
    width: float
    score: float
    clearance: float
    index: int  # which annotation of the object (in its grasp set)
    opening: float = 0.08  # finger gap for the approach, metres

    @property
    def approach(self) -> np.ndarray:
        return self.T_world_tcp[:3, 2]


@dataclass
class Outcome:
    """The result of executing one pick attempt."""

    reason: Reason
    lift_height: float = 0.0  # of the target above its resting height, metres
    target_contact: bool = False  # both fingers touched the target at the end
    lifted_instance: int | None = None
    timings: dict[str, float] = field(default_factory=dict)  # simulated seconds per phase
    wall_time: float = 0.0
    detail: str = ""

    @property
    def success(self) -> bool:
        return self.reason == Reason.SUCCESS
