"""How the hand moves: the controller's Cartesian moves (a smooth-step profile, the orientation slerped,
the mink IK stepped once per control tick, then a settle), timed by the speeds and accelerations it may
reach (`MotionLimits`), and the same moves run on the arm alone.

The planners run a grasp's or a push's way in (`ArmDryRun.way_in`: the ready pose, `PANDA.transit_height`
above the pre-grasp, the pre-grasp, the goal) on the arm's own model with its actuators before they
accept it, so what they accept is what the controller does: a target the IK reaches by iterating from the
ready pose may still be out of reach along the controller's path (a wrist driven into its limit on the
way, a contorted branch that cannot follow the approach in the time it has), and one the IK alone
misses by a little the lagging arm may still settle on (the controller's tolerance at the end of a move).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from binpick.sim.panda import PANDA
from binpick.tasks.grasping.ik import ARM_DOF, TCP_SITE, ArmIK, pose_error, robot_model

# The Panda's own limits (Franka's datasheet), rad/s and rad/s^2 per joint.
JOINT_SPEED_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
JOINT_ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])

Motion = Literal["free", "approach", "carry"]


def step_arm(model: mujoco.MjModel, data: mujoco.MjData, q_arm: np.ndarray | None, substeps: int) -> None:
    """One control tick of the arm: `substeps` physics steps with its joint targets ramped linearly from
    the last command to `q_arm` (None: held), as a joint controller interpolates a planner's set points
    (the Panda's own interface runs at 1 kHz under a 50 Hz plan). A target that jumps once a tick jolts the
    arm: a part hanging from the 10 mm cup saw 4 times its static load on the first step after each jump
    (its hold margin fell from 2.4 to 0.45 every 20 ms), and the cup let go of parts the planner had
    accepted with margin."""
    if q_arm is None:
        mujoco.mj_step(model, data, nstep=substeps)
        return
    start = data.ctrl[:ARM_DOF].copy()
    step = (np.asarray(q_arm, np.float64) - start) / substeps
    for k in range(1, substeps + 1):
        data.ctrl[:ARM_DOF] = start + k * step
        mujoco.mj_step(model, data)


def smooth_step_time(distance: float, speed: float, acceleration: float) -> float:
    """s a smooth-step move (s = 3 t^2 - 2 t^3) over `distance` takes at this peak speed and peak
    acceleration: its peak speed is 1.5 d / T, its peak acceleration 6 d / T^2."""
    distance = abs(float(distance))
    return max(1.5 * distance / speed, float(np.sqrt(6.0 * distance / acceleration)))


@dataclass(frozen=True)
class MotionLimits:
    """The peak speeds and accelerations of the controller's moves, within the Panda's own (1.7 m/s and
    13 m/s^2 at the hand, 2.5 rad/s; the joints' JOINT_SPEED_LIMITS): each move takes as long as the
    most limiting of them asks, and at least `min_time`."""

    free_speed: float = 0.6  # m/s: the hand in free space (above the bin, to the pre-grasp)
    free_acceleration: float = 3.0  # m/s^2
    turn_speed: float = 2.2  # rad/s of the hand
    turn_acceleration: float = 10.0  # rad/s^2
    # The straight approach into the bin, toward the part and its neighbours: slower (0.1 m in 0.63 s).
    approach_speed: float = 0.25
    approach_acceleration: float = 1.5
    # Holding a part: half the planner's load case for a suction hold (PLANNING_ACCELERATION, 2 m/s^2).
    carry_speed: float = 0.4
    carry_acceleration: float = 1.0
    joint_speed_fraction: float = 0.9  # of JOINT_SPEED_LIMITS, in the joint-space moves
    joint_acceleration_fraction: float = 0.5  # of JOINT_ACCELERATION_LIMITS
    min_time: float = 0.2

    def cartesian_time(self, start: np.ndarray, goal: np.ndarray, motion: Motion = "free") -> float:
        """s a Cartesian move from pose `start` to `goal` takes (4x4 each)."""
        speed, acceleration = {
            "free": (self.free_speed, self.free_acceleration),
            "approach": (self.approach_speed, self.approach_acceleration),
            "carry": (self.carry_speed, self.carry_acceleration),
        }[motion]
        distance = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
        cos = np.clip((np.trace(start[:3, :3].T @ goal[:3, :3]) - 1) / 2, -1.0, 1.0)
        angle = float(np.arccos(cos))
        return max(
            self.min_time,
            smooth_step_time(distance, speed, acceleration),
            smooth_step_time(angle, self.turn_speed, self.turn_acceleration),
        )

    def joint_time(self, start: np.ndarray, goal: np.ndarray) -> float:
        """s a joint-space move from `start` to `goal` (the arm's joints) takes."""
        delta = np.abs(np.asarray(goal[:ARM_DOF], float) - np.asarray(start[:ARM_DOF], float))
        speeds = self.joint_speed_fraction * JOINT_SPEED_LIMITS
        accelerations = self.joint_acceleration_fraction * JOINT_ACCELERATION_LIMITS
        times = [smooth_step_time(d, v, a) for d, v, a in zip(delta, speeds, accelerations, strict=True)]
        return max(self.min_time, *times)


@dataclass(frozen=True)
class ControllerConfig:
    """The pick controller's limits, tolerances (m, rad) and thresholds; times in s."""

    control_dt: float = 0.02
    limits: MotionLimits = field(default_factory=MotionLimits)
    close_time_limit: float = 1.5
    # Closing ends once the finger gap has changed by less than close_still_gap for close_still_ticks
    # control ticks in a row (the fingers rest on the object or on each other).
    close_still_ticks: int = 5
    close_still_gap: float = 1e-4
    lift_height: float = 0.15
    hold_time: float = 1.0
    # Before the arm turns home, the TCP rises straight up to this far above the bin's rim (from a deep
    # tote, a joint-space move home swept the open fingers through the wall: 0.2 m of wall, 0.19 m TCP).
    leave_clearance: float = 0.04
    leave_speed: float = 0.25  # m/s of that rise
    joint_settle_time: float = 0.3  # after a joint-space move, for the arm to come to rest
    settle_time_limit: float = 0.6  # extra time for the arm to catch up at the end of a move
    position_tolerance: float = 0.01
    rotation_tolerance: float = np.radians(6)
    # At the grasp itself the arm settles closer before the fingers close or the cup presses (within
    # settle_time_limit; past it the tolerances above hold): a hand still 1 cm off lands a finger on a
    # part with 7 mm to spare (a 65 mm can in the 80 mm opening, missed once the moves got faster).
    grasp_position_tolerance: float = 0.002
    grasp_rotation_tolerance: float = np.radians(2)
    success_lift: float = 0.10
    # A target raised more than this (but less than success_lift), or still held, slipped; else missed.
    slip_lift: float = 0.01
    min_finger_gap: float = 0.003  # closing below this means the fingers met nothing
    # Suction: a guarded move along the approach, up to press_depth past the planned contact (room for
    # pose error), that ends when the lip touches; then the bellows' travel into the surface.
    press_time: float = 1.0
    press_depth: float = 0.03

    def move_time(self, start: np.ndarray, goal: np.ndarray, motion: Motion | float) -> float:
        """s a Cartesian move from `start` to `goal` takes: the `motion`'s limits, or `motion` seconds."""
        return self.limits.cartesian_time(start, goal, motion) if isinstance(motion, str) else float(motion)

    def settle_tolerances(self, motion: Motion | float) -> tuple[float, float]:
        """(m, rad) within which a move's settle ends: the grasp's for the approach, else the move's."""
        if motion == "approach":
            return self.grasp_position_tolerance, self.grasp_rotation_tolerance
        return self.position_tolerance, self.rotation_tolerance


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


class ArmDryRun:
    """The arm alone (the IK's robot model with its position actuators, no scene), stepped through the
    controller's moves tick by tick and judged as the controller judges the arm: what the physical arm
    does on the way in, its lag and joint limits included, without the objects. The IK (`ik`) is the
    controller's: each tick steps it toward the next waypoint and sends its joints to the actuators."""

    def __init__(self, ik: ArmIK, timestep: float = 0.002, config: ControllerConfig | None = None) -> None:
        self.ik = ik
        self.config = config or ControllerConfig()
        self.model = robot_model.__wrapped__(float(ik.model.site(TCP_SITE).pos[2]))  # its own copy
        self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        self._site = self.model.site(TCP_SITE).id
        self._substeps = max(1, round(self.config.control_dt / timestep))

    def _error(self, goal: np.ndarray) -> tuple[float, float]:
        current = np.eye(4)
        current[:3, :3] = self.data.site_xmat[self._site].reshape(3, 3)
        current[:3, 3] = self.data.site_xpos[self._site]
        return pose_error(current, goal)

    def _tick(self, goal: np.ndarray) -> None:
        step_arm(self.model, self.data, self.ik.step(goal), self._substeps)

    def start(self) -> None:
        """At rest in the ready pose, as every pick starts."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:ARM_DOF] = PANDA.ready
        self.data.ctrl[:ARM_DOF] = PANDA.ready
        mujoco.mj_forward(self.model, self.data)
        self.ik.reset(PANDA.ready)

    def move(self, goal: np.ndarray, motion: Motion | float = "free") -> bool:
        """One of the controller's moves (`PickController.move`, timed by the `motion`'s limits or in
        `motion` seconds) from where the arm is: whether it gets there (within the tolerances during the
        settle, the grasp's for the approach, or twice the move's at its end)."""
        c = self.config
        near, turn = c.settle_tolerances(motion)
        start = self.ik.tcp_pose()
        duration = c.move_time(start, goal, motion)
        for waypoint in cartesian_waypoints(start, goal, duration, c.control_dt):
            self._tick(waypoint)
        for _ in range(int(c.settle_time_limit / c.control_dt)):
            self._tick(goal)
            position, rotation = self._error(goal)
            if position < near and rotation < turn:
                return True
        position, rotation = self._error(goal)
        return position < 2 * c.position_tolerance and rotation < 2 * c.rotation_tolerance

    def way_in(
        self,
        T_world_pregrasp: np.ndarray,
        T_world_goal: np.ndarray,
        arm_clear: Callable[[np.ndarray], bool] | None = None,
    ) -> np.ndarray | None:
        """The arm's joints at `T_world_goal` when the controller's way in from the ready pose gets
        there, else None. With `arm_clear`, the arm's links must clear the bin at the pre-grasp and at
        the goal (GraspPlanner.arm_clear)."""
        above = T_world_pregrasp.copy()
        above[2, 3] += PANDA.transit_height
        self.start()
        for goal, motion in ((above, "free"), (T_world_pregrasp, "free"), (T_world_goal, "approach")):
            if not self.move(goal, motion):
                return None
            if goal is not above and arm_clear is not None and not arm_clear(self.ik.q_arm):
                return None
        return self.ik.q_arm
