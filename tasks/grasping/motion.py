"""How the hand moves: the controller's Cartesian moves (a smooth-step profile, the orientation slerped,
the mink IK stepped once per control tick, then a settle), and the same moves run on the IK alone.

The planners run a grasp's or a push's way in (`way_in`: the ready pose, `PANDA.transit_height` above
the pre-grasp, the pre-grasp, the goal) before they accept it, so what they accept is what the controller
does: a target the IK reaches by iterating from the ready pose may still be out of reach along the
controller's path (a wrist driven into its limit on the way, a contorted branch that cannot follow the
approach in the time it has).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sim.panda import PANDA
from tasks.grasping.ik import ArmIK


@dataclass(frozen=True)
class ControllerConfig:
    """The pick controller's timings (s), tolerances (m, rad) and thresholds."""

    control_dt: float = 0.02
    ready_time: float = 1.0  # observe pose -> ready pose, in joint space
    transit_time: float = 1.5  # ready pose -> above the pre-grasp
    pregrasp_time: float = 0.8
    approach_time: float = 1.0
    close_time_limit: float = 1.5
    # Closing ends once the finger gap has changed by less than close_still_gap for close_still_ticks
    # control ticks in a row (the fingers rest on the object or on each other).
    close_still_ticks: int = 5
    close_still_gap: float = 1e-4
    lift_height: float = 0.15
    lift_time: float = 1.5
    hold_time: float = 1.0
    return_time: float = 1.5
    joint_settle_time: float = 0.3  # after a joint-space move, for the arm to come to rest
    settle_time_limit: float = 0.6  # extra time for the arm to catch up at the end of a move
    position_tolerance: float = 0.01
    rotation_tolerance: float = np.radians(6)
    success_lift: float = 0.10
    # A target raised more than this (but less than success_lift), or still held, slipped; else missed.
    slip_lift: float = 0.01
    min_finger_gap: float = 0.003  # closing below this means the fingers met nothing
    # Suction: a guarded move along the approach, up to press_depth past the planned contact (room for
    # pose error), that ends when the lip touches; then the bellows' travel into the surface.
    press_time: float = 1.0
    press_depth: float = 0.03


def cartesian_waypoints(start: np.ndarray, goal: np.ndarray, duration: float, dt: float) -> list[np.ndarray]:
    """TCP poses, one per control tick of `dt`, from `start` to `goal` in `duration` (at least one):
    position on a smooth-step profile (smooth start and stop), orientation slerped on the same profile."""
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([start[:3, :3], goal[:3, :3]])))
    ticks = max(1, round(duration / dt))
    s = np.arange(1, ticks + 1) / ticks
    s = s * s * (3 - 2 * s)
    poses = np.tile(np.eye(4), (ticks, 1, 1))
    poses[:, :3, :3] = slerp(s).as_matrix()
    poses[:, :3, 3] = (1 - s)[:, None] * start[:3, 3] + s[:, None] * goal[:3, 3]
    return list(poses)


def follow(ik: ArmIK, goal: np.ndarray, duration: float, config: ControllerConfig) -> bool:
    """Run one of the controller's moves on the IK alone, from its configuration now: whether the IK's
    TCP ends within the controller's tolerances of `goal` (at rest the arm is within a millimetre of the
    IK; the controller accepts twice the tolerances at the end of its settle)."""
    for waypoint in cartesian_waypoints(ik.tcp_pose(), goal, duration, config.control_dt):
        ik.step(waypoint)
    for _ in range(int(config.settle_time_limit / config.control_dt) + 1):
        position, rotation = ik.error(goal)
        if position < config.position_tolerance and rotation < config.rotation_tolerance:
            return True
        ik.step(goal)
    return False


def way_in(
    ik: ArmIK,
    T_world_pregrasp: np.ndarray,
    T_world_goal: np.ndarray,
    arm_clear: Callable[[np.ndarray], bool] | None = None,
    config: ControllerConfig | None = None,
) -> np.ndarray | None:
    """The arm's joints at `T_world_goal` when the IK runs the controller's way in from the ready pose,
    else None; with `arm_clear`, the arm's links must clear the bin at the pre-grasp and at the goal
    (GraspPlanner.arm_clear)."""
    config = config or ControllerConfig()
    above = T_world_pregrasp.copy()
    above[2, 3] += PANDA.transit_height
    ik.reset(PANDA.ready)
    for goal, duration in (
        (above, config.transit_time),
        (T_world_pregrasp, config.pregrasp_time),
        (T_world_goal, config.approach_time),
    ):
        if not follow(ik, goal, duration, config):
            return None
        if goal is not above and arm_clear is not None and not arm_clear(ik.q_arm):
            return None
    return ik.q_arm
