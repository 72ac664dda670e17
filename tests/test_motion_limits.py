"""The controller's moves stay within their speed and acceleration limits, and within the Panda's own."""

import numpy as np
import pytest

from binpick.sim.panda import PANDA
from binpick.tasks.grasping.motion import (
    JOINT_SPEED_LIMITS,
    MotionLimits,
    cartesian_waypoints,
    smooth_step_time,
)


def _pose(x: float, y: float, z: float, yaw_deg: float = 0.0) -> np.ndarray:
    pose = np.eye(4)
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    pose[:2, :2] = [[c, -s], [s, c]]
    pose[:3, 3] = [x, y, z]
    return pose


@pytest.mark.parametrize("motion", ["free", "approach", "carry"])
def test_cartesian_moves_keep_their_peak_speed_and_acceleration(motion):
    limits = MotionLimits()
    speed, acceleration = {
        "free": (limits.free_speed, limits.free_acceleration),
        "approach": (limits.approach_speed, limits.approach_acceleration),
        "carry": (limits.carry_speed, limits.carry_acceleration),
    }[motion]
    dt = 0.002
    for start, goal in (
        (_pose(0.55, 0.0, 0.52), _pose(0.40, 0.12, 0.25)),  # long: the speed limits it
        (_pose(0.50, 0.0, 0.20), _pose(0.50, 0.0, 0.19)),  # short: the acceleration limits it
    ):
        duration = limits.cartesian_time(start, goal, motion)
        path = np.array([p[:3, 3] for p in [start, *cartesian_waypoints(start, goal, duration, dt)]])
        velocity = np.linalg.norm(np.diff(path, axis=0), axis=1) / dt
        assert velocity.max() <= speed * 1.01
        assert np.abs(np.diff(velocity)).max() / dt <= acceleration * 1.05
        assert duration >= limits.min_time


def test_a_turn_in_place_is_timed_by_the_turn_limits():
    limits = MotionLimits()
    start, goal = _pose(0.5, 0.0, 0.3), _pose(0.5, 0.0, 0.3, yaw_deg=90)
    expected = smooth_step_time(np.pi / 2, limits.turn_speed, limits.turn_acceleration)
    assert limits.cartesian_time(start, goal) == pytest.approx(expected)


def test_joint_moves_stay_within_the_pandas_joint_speed_limits():
    limits = MotionLimits()
    duration = limits.joint_time(PANDA.home, PANDA.ready)
    peak = 1.5 * np.abs(np.asarray(PANDA.ready[:7]) - np.asarray(PANDA.home[:7])) / duration
    assert np.all(peak <= JOINT_SPEED_LIMITS + 1e-9)
    assert limits.joint_time(PANDA.ready, PANDA.ready) == limits.min_time
