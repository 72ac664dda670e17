"""Executing a pick with the Panda: mink IK streamed to the arm's position actuators at 50 Hz, the
gripper's actuator, and a phase sequence (approach, close or seal, lift, judge) with time limits and
named failure reasons. With the suction cup the close phase is a press along the approach until the lip
touches, the seal model on the surface it touches, and the vacuum."""

from __future__ import annotations

import time
from collections.abc import Callable

import mujoco
import numpy as np

from binpick.sim.builder import STATIC_GEOMS
from binpick.sim.panda import PANDA
from binpick.sim.scene import BinScene
from binpick.tasks.errors import SimulationUnstable
from binpick.tasks.grasping.gripper import Gripper, SuctionCup, make_gripper
from binpick.tasks.grasping.ik import ARM_DOF, ArmIK, pose_error
from binpick.tasks.grasping.motion import ControllerConfig, Motion, cartesian_waypoints, step_arm
from binpick.tasks.grasping.outcome import Execution, Outcome, Reason
from binpick.tasks.grasping.planner import Grasp
from binpick.tasks.grasping.push import Push


class PickController:
    """Runs the pick sequence on a BinScene: approach, grasp, lift, place; and pushes.

    Args:
        scene: the physics scene the arm moves in.
        ik: the arm's IK for the mounted tool's centre point.
        config: timings, speeds and tolerances (default `ControllerConfig()`).
        gripper: the mounted tool (default: the scene's own, the jaw or the cup).
    """

    def __init__(
        self,
        scene: BinScene,
        ik: ArmIK,
        config: ControllerConfig | None = None,
        gripper: Gripper | None = None,
    ) -> None:
        self.scene = scene
        self.ik = ik
        self.config = config or ControllerConfig()
        self.gripper = gripper or make_gripper(scene)
        self.observers: list[Callable[[], None]] = []  # called after every control tick
        model = scene.model
        self._steps_per_tick = max(1, round(self.config.control_dt / model.opt.timestep))
        self._hand_bodies = {model.body(n).id for n in PANDA.hand_bodies} | self.gripper.bodies
        self._static_geoms = {model.geom(n).id for n in STATIC_GEOMS}
        self._tcp = model.site(PANDA.tcp_site).id

    def use(self, gripper: Gripper, ik: ArmIK) -> None:
        """Drive another tool (a tool changer mounted it: `tasks.grasping.tools.ToolRack`); the arm's
        joints carry over.

        Args:
            gripper: the tool now mounted.
            ik: the IK of its centre point.
        """
        self.gripper, self.ik = gripper, ik
        self._hand_bodies = {self.scene.model.body(n).id for n in PANDA.hand_bodies} | gripper.bodies
        ik.reset(self.scene.data.qpos[:ARM_DOF])

    # ---- low level --------------------------------------------------------------------------------
    def tcp_pose(self) -> np.ndarray:
        """The (4, 4) pose of the tool's centre point in the physics scene now."""
        pose = np.eye(4)
        pose[:3, :3] = self.scene.data.site_xmat[self._tcp].reshape(3, 3)
        pose[:3, 3] = self.scene.data.site_xpos[self._tcp]
        return pose

    def tick(self, q_arm: np.ndarray | None, gripper: float) -> None:
        """One control tick: command the gripper and the arm's joints (ramped over the tick: `step_arm`),
        step the physics.

        Args:
            q_arm: the arm's joint targets (None: keep the last).
            gripper: the gripper actuator's control (`gripper_command`).

        Raises:
            SimulationUnstable: the physics went unstable.
        """
        data = self.scene.data
        data.ctrl[ARM_DOF] = gripper
        step_arm(self.scene.model, data, q_arm, self._steps_per_tick)
        if not np.all(np.isfinite(data.qpos)) or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise SimulationUnstable()
        self.gripper.update()
        for observer in self.observers:  # e.g. a clip recorder: reads the simulation, changes nothing
            observer()

    def _hand_touches_scenery(self) -> str:
        """What of the hand touches what of the workcell ("left_finger on bin_wall_xpos"), or ""."""
        data, model = self.scene.data, self.scene.model
        for contact in data.contact[: data.ncon]:
            for hand, scenery in ((contact.geom1, contact.geom2), (contact.geom2, contact.geom1)):
                if model.geom_bodyid[hand] in self._hand_bodies and scenery in self._static_geoms:
                    return f"{model.body(model.geom_bodyid[hand]).name} on {model.geom(scenery).name}"
        return ""

    def finger_contacts(self) -> dict[int, set[int]]:
        """Instance ids touched by each finger body."""
        return self.gripper.contacts()

    def gripper_command(self, opening: float) -> float:
        """The gripper actuator's control for a finger gap (metres)."""
        return self.gripper.command(opening)

    def finger_gap(self) -> float:
        """The gap between the fingers now, metres (0 for a suction cup)."""
        return self.gripper.gap()

    def move(
        self,
        goal: np.ndarray,
        motion: Motion | float,
        gripper: float,
        check_collision: bool = False,
    ) -> tuple[Reason | None, str]:
        """Interpolate the TCP from where the IK is to `goal`, then let the arm settle on it (closer at
        the end of the approach: `ControllerConfig.settle_tolerances`).

        Args:
            goal: the (4, 4) TCP pose to reach.
            motion: the move's speed and acceleration limits, or its duration in seconds.
            gripper: the gripper's control during the move.
            check_collision: stop when the hand touches the bin or the table.

        Returns:
            (None, "") when it got there, else (COLLISION or IK_FAILED, what happened).
        """
        start = self.ik.tcp_pose()
        near, turn = self.config.settle_tolerances(motion)
        duration = self.config.move_time(start, goal, motion)
        for waypoint in cartesian_waypoints(start, goal, duration, self.config.control_dt):
            self.tick(self.ik.step(waypoint), gripper)
            touch = self._hand_touches_scenery() if check_collision else ""
            if touch:
                return Reason.COLLISION, f"the hand touched the bin or the table ({touch})"
        for _ in range(int(self.config.settle_time_limit / self.config.control_dt)):
            q = self.ik.step(goal)
            self.tick(q, gripper)
            error = self._error(goal)
            if error[0] < near and error[1] < turn:
                return None, ""
        error = self._error(goal)
        if error[0] < self.config.position_tolerance * 2 and error[1] < self.config.rotation_tolerance * 2:
            return None, ""
        return (
            Reason.IK_FAILED,
            f"TCP {error[0] * 1000:.0f} mm / {np.degrees(error[1]):.0f} deg from the target",
        )

    def _error(self, goal: np.ndarray) -> tuple[float, float]:
        return pose_error(self.tcp_pose(), goal)

    def _wait(self, duration: float, gripper: float, hold: np.ndarray | None = None) -> None:
        for _ in range(round(duration / self.config.control_dt)):
            self.tick(self.ik.step(hold) if hold is not None else None, gripper)

    # ---- the pick ---------------------------------------------------------------------------------
    def _joint_move(self, q_goal: np.ndarray, gripper: float) -> None:
        """Straight line in joint space to `q_goal` (MotionLimits.joint_time), then a short settle; the
        IK follows."""
        start = self.scene.data.qpos[:ARM_DOF].copy()
        duration = self.config.limits.joint_time(start, q_goal)
        ticks = max(1, round(duration / self.config.control_dt))
        for tick in range(1, ticks + 1):
            s = tick / ticks
            s = s * s * (3 - 2 * s)
            self.tick((1 - s) * start + s * q_goal, gripper)
        self._wait(self.config.joint_settle_time, gripper)
        self.ik.reset(q_goal)

    def go_home(self) -> None:
        """Rise out of the bin (`leave_clearance` above its rim, the gripper as it is), then open the hand
        and return to the observe pose (out of the camera's view) in joint space."""
        data, config = self.scene.data, self.config
        self.ik.reset(data.qpos[:ARM_DOF])
        clear = self.scene.config.bin.rim_z + config.leave_clearance
        tcp = self.tcp_pose()
        if tcp[2, 3] < clear:
            up = tcp.copy()
            up[2, 3] = clear
            self.move(up, max((clear - tcp[2, 3]) / config.leave_speed, 0.2), float(data.ctrl[ARM_DOF]))
            self.ik.reset(data.qpos[:ARM_DOF])
        self._joint_move(PANDA.home[:ARM_DOF], self.gripper.open_command)

    def execute(self, grasp: Grasp) -> Execution:
        """Approach (open to the grasp's opening, ready pose, above the pre-grasp, pre-grasp, grasp),
        close or press, lift and hold.

        Args:
            grasp: the planned grasp (its TCP pose, width and opening, or the cup's seal).

        Returns:
            What the motion did (`Execution`), judged against a target only afterwards
            (`tasks.grasping.evaluation.judge`).
        """
        wall = time.perf_counter()
        timings: dict[str, float] = {}
        rest_heights = self._rest_heights()
        suction = isinstance(self.gripper, SuctionCup)
        if suction:
            self.gripper.lowest_margin = float("inf")  # this attempt's hold only
        execution = Execution()
        try:
            execution.failure = self._approach(grasp, timings)
            if execution.failure is None:
                if suction:
                    execution.failure, execution.seals = self._seal(grasp, timings)
                else:
                    execution.failure = self._close(grasp, timings)
            if execution.failure is None and not execution.seals:
                self._lift(grasp, timings)
                execution.lifts, execution.held = self._hold_state(rest_heights)
        except SimulationUnstable:
            execution.failure = Outcome(Reason.SIM_UNSTABLE, detail="the simulation diverged")
            execution.lifts, execution.held = {}, frozenset()
        holding = execution.failure is None and not execution.seals
        execution.senses_hold = holding and self.senses_hold()
        if suction:
            execution.dropped = self.gripper.dropped
            if np.isfinite(self.gripper.lowest_margin):
                execution.hold_margin = round(float(self.gripper.lowest_margin), 3)
            self.gripper.release()
        execution.timings, execution.wall_time = timings, time.perf_counter() - wall
        return execution

    def place(self, execution: Execution) -> tuple[int, ...]:
        """Take what the gripper held up by `success_lift` to the place, out of the scene (the place
        itself is not simulated).

        Args:
            execution: the grasp's execution (`execute`).

        Returns:
            The instance ids placed.
        """
        placed = tuple(i for i in sorted(execution.held) if execution.lifts[i] >= self.config.success_lift)
        for instance_id in placed:
            self.scene.remove_object(instance_id)
        return placed

    def senses_hold(self) -> bool:
        """Whether the gripper's own sensors say it holds something: the vacuum still engaged (a real
        cup's pressure switch), or the fingers stopped at least `min_finger_gap` apart."""
        if isinstance(self.gripper, SuctionCup):
            return self.gripper.engaged is not None
        return self.gripper.gap() >= self.config.min_finger_gap

    def push(self, push: Push) -> Outcome:
        """Close the hand, come down beside the object from above, slide along the push at the push's
        speed and back up.

        Args:
            push: the planned push (its start and end poses, its speed).

        Returns:
            PUSHED, or how the motion failed (the hand touching the bin or the table, the arm not
            following).
        """
        wall = time.perf_counter()
        timings: dict[str, float] = {}
        data = self.scene.data
        closed = self.gripper.closed_command
        length = float(np.linalg.norm(push.T_world_end[:3, 3] - push.T_world_start[:3, 3]))
        outcome = Outcome(
            Reason.PUSHED,
            detail=f"{_push_verb(push)} {push.travel * 100:.0f} cm toward "
            f"({push.direction[0]:+.2f}, {push.direction[1]:+.2f})",
        )
        try:
            failed, why = self._come_in(push.T_world_above, push.T_world_start, closed, timings)
            if failed is None:
                t0 = data.time
                failed, why = self.move(push.T_world_end, push.duration(length), closed, check_collision=True)
                self._phase(timings, "push", t0)
            t0 = data.time  # back off the part, then up (lifting along it would drag it back)
            retreat = self.tcp_pose()
            retreat[:3, 3] -= push.direction * push.back_off
            self.move(retreat, 0.3, closed)
            retreat[2, 3] += push.pregrasp_distance
            self.move(retreat, "free", closed)
            self._phase(timings, "retreat", t0)
            if failed is not None:
                outcome = Outcome(failed, detail=f"while pushing: {why}")
        except SimulationUnstable:
            outcome = Outcome(Reason.SIM_UNSTABLE, detail="the simulation diverged while pushing")
        outcome.timings, outcome.wall_time = timings, time.perf_counter() - wall
        return outcome

    def _rest_heights(self) -> dict[int, float]:
        """Height of every object in the bin before the pick (to tell what was lifted)."""
        data = self.scene.data
        return {
            i.instance_id: float(data.xpos[self.scene.body_id(i.instance_id)][2])
            for i in self.scene.instances
            if self.scene.in_play(i.instance_id)
        }

    def _phase(self, timings: dict[str, float], name: str, started: float) -> None:
        timings[name] = round(self.scene.data.time - started, 3)

    def _approach(self, grasp: Grasp, timings: dict[str, float]) -> Outcome | None:
        """Open to the grasp's opening and come in along the approach to the grasp."""
        opened = self.gripper.command(grasp.opening)
        failed, why = self._come_in(grasp.T_world_pregrasp, grasp.T_world_tcp, opened, timings)
        return None if failed is None else Outcome(failed, detail=why)

    def _come_in(
        self, pregrasp: np.ndarray, goal: np.ndarray, gripper: float, timings: dict[str, float]
    ) -> tuple[Reason | None, str]:
        """Ready pose, above the pre-grasp, the pre-grasp, then straight in to `goal` (phases open,
        pregrasp, approach; the planners ran the same moves on the arm alone: `ArmDryRun.way_in`): (None, "") or
        how it failed."""
        data = self.scene.data
        self.ik.reset(data.qpos[:ARM_DOF])
        above = pregrasp.copy()
        above[2, 3] += PANDA.transit_height
        t0 = data.time
        self._joint_move(PANDA.ready, gripper)
        self._phase(timings, "open", t0)
        t0 = data.time
        failed, why = self.move(above, "free", gripper)
        if failed is None:
            failed, why = self.move(pregrasp, "free", gripper, check_collision=True)
        self._phase(timings, "pregrasp", t0)
        if failed is not None:
            return failed, why
        t0 = data.time
        failed, why = self.move(goal, "approach", gripper, check_collision=True)
        self._phase(timings, "approach", t0)
        return failed, why

    def _close(self, grasp: Grasp, timings: dict[str, float]) -> Outcome | None:
        """Close until the fingers stop moving; MISSED when they met nothing."""
        config = self.config
        t0 = self.scene.data.time
        still = 0
        for _ in range(int(config.close_time_limit / config.control_dt)):
            gap_before = self.gripper.gap()
            self.tick(self.ik.step(grasp.T_world_tcp), self.gripper.closed_command)
            still = still + 1 if abs(self.gripper.gap() - gap_before) < config.close_still_gap else 0
            if still >= config.close_still_ticks:
                break
        self._phase(timings, "close", t0)
        if self.gripper.gap() < config.min_finger_gap:
            return Outcome(Reason.MISSED, detail=f"the fingers closed to {self.gripper.gap() * 1000:.1f} mm")
        return None

    def _seal(self, grasp: Grasp, timings: dict[str, float]) -> tuple[Outcome | None, dict[int, str]]:
        """Press along the approach until the lip touches something, then the seal model on the true
        surface under the lip of each part it touches: the vacuum engages on the one it seals on (which
        may be a neighbour: then `wrong_object`). Returns (NO_SEAL when the lip touched nothing, else
        None; why each touched part gave no seal, when none did)."""
        config, data = self.config, self.scene.data
        gripper = self.gripper
        assert isinstance(gripper, SuctionCup)
        t0 = data.time
        start = grasp.T_world_tcp
        ticks = max(1, round(config.press_time / config.control_dt))
        touched: set[int] = set()
        for tick in range(1, ticks + 1):
            waypoint = start.copy()
            waypoint[:3, 3] += grasp.approach * config.press_depth * tick / ticks
            self.tick(self.ik.step(waypoint), gripper.closed_command)
            touched = gripper.touching()
            if touched:
                break
        # Stop pushing: hold where the arm is (the IK's target lies deeper when the part stopped the lip).
        self.ik.reset(data.qpos[:ARM_DOF])
        self._wait(0.1, gripper.closed_command, hold=self.tcp_pose())
        touched |= gripper.touching()
        self._phase(timings, "seal", t0)
        if not touched:
            return Outcome(Reason.NO_SEAL, detail="the cup touched nothing where the part was expected"), {}
        # Physics, not intent: the vacuum seals on the part whose surface the lip sits on, the nearest
        # sealing one under the lip's centre when it touches several.
        found = {candidate: gripper.seal(candidate) for candidate in sorted(touched)}
        lip = self.tcp_pose()[:3, 3]
        sealing = [c for c, seal in found.items() if seal.ok]
        if sealing:

            def gap(c: int) -> float:  # the seal's point is in the part's frame
                T = self.scene.object_pose(c)
                return float(np.linalg.norm(T[:3, :3] @ found[c].point + T[:3, 3] - lip))

            gripper.engage(min(sealing, key=gap))
            return None, {}
        return None, {c: found[c].reason for c in sorted(found)}

    def _lift(self, grasp: Grasp, timings: dict[str, float]) -> None:
        """Straight up by lift_height, or out of the bin where that is higher (the part, reaching
        `grasp.hang` below the TCP at its estimate, `leave_clearance` above the rim: a deep tote), within
        the limits of a hand carrying a part; then hold there."""
        config, data = self.config, self.scene.data
        t0 = data.time
        lifted = grasp.T_world_tcp.copy()
        out = self.scene.config.bin.rim_z + config.leave_clearance + grasp.hang - lifted[2, 3]
        rise = max(config.lift_height, out)
        lifted[2, 3] += rise
        self.move(lifted, "carry", self.gripper.closed_command)
        self._phase(timings, "lift", t0)
        t0 = data.time
        self._wait(config.hold_time, self.gripper.closed_command, hold=lifted)
        self._phase(timings, "hold", t0)

    def _hold_state(self, rest_heights: dict[int, float]) -> tuple[dict[int, float], frozenset[int]]:
        """At the end of the hold: how far each object rose from its rest height, and what is held."""
        data = self.scene.data
        lifts = {i: float(data.xpos[self.scene.body_id(i)][2]) - z for i, z in rest_heights.items()}
        return lifts, frozenset(i for i in rest_heights if self.gripper.holds(i))


def _push_verb(push: Push) -> str:
    """What a push did, for its row's detail."""
    if push.stir:
        return "stirred the pile"
    return "dragged it from its top" if push.on_top else "pushed it"
