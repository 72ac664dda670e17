"""Executing a pick with the Panda: mink IK streamed to the arm's position actuators at 50 Hz, the
hand's actuator for the fingers, and a phase sequence with time limits and named failure reasons."""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sim.builder import HOME_QPOS, READY_QPOS, STATIC_GEOMS, TCP_SITE
from sim.scene import BinScene
from tasks.ik import ARM_DOF, ArmIK
from tasks.outcome import Grasp, Outcome, Reason

GRIPPER_OPEN, GRIPPER_CLOSED = 255.0, 0.0
FULL_OPENING = 0.08  # m of finger gap at GRIPPER_OPEN; the hand's actuator is linear in between
FINGER_BODIES = ("left_finger", "right_finger")
HAND_BODIES = ("hand", "left_finger", "right_finger", "link7", "link6")


@dataclass(frozen=True)
class ControllerConfig:
    control_dt: float = 0.02
    ready_time: float = 1.0  # observe pose -> ready pose, in joint space
    transit_time: float = 1.5  # ready pose -> above the pre-grasp
    pregrasp_time: float = 0.8
    approach_time: float = 1.0
    close_time_limit: float = 1.5
    lift_height: float = 0.15
    lift_time: float = 1.5
    hold_time: float = 1.0
    return_time: float = 1.5
    settle_time_limit: float = 0.6  # extra time for the arm to catch up at the end of a move
    position_tolerance: float = 0.01
    rotation_tolerance: float = np.radians(6)
    success_lift: float = 0.10
    min_finger_gap: float = 0.003  # closing below this means the fingers met nothing
    safe_height: float = 0.12  # above the pre-grasp for the transit


class PickController:
    """Runs the pick sequence on a BinScene and reports an Outcome."""

    def __init__(self, scene: BinScene, ik: ArmIK, config: ControllerConfig | None = None) -> None:
        self.scene = scene
        self.ik = ik
        self.config = config or ControllerConfig()
        model = scene.model
        self._steps_per_tick = max(1, round(self.config.control_dt / model.opt.timestep))
        self._finger_bodies = {model.body(n).id for n in FINGER_BODIES}
        self._hand_bodies = {model.body(n).id for n in HAND_BODIES}
        self._static_geoms = {model.geom(n).id for n in STATIC_GEOMS}
        self._tcp = model.site(TCP_SITE).id
        self._finger_qpos = [
            int(model.jnt_qposadr[model.joint(n).id]) for n in ("finger_joint1", "finger_joint2")
        ]

    # ---- low level --------------------------------------------------------------------------------
    def tcp_pose(self) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3] = self.scene.data.site_xmat[self._tcp].reshape(3, 3)
        pose[:3, 3] = self.scene.data.site_xpos[self._tcp]
        return pose

    def tick(self, q_arm: np.ndarray | None, gripper: float) -> None:
        data = self.scene.data
        if q_arm is not None:
            data.ctrl[:ARM_DOF] = q_arm
        data.ctrl[ARM_DOF] = gripper
        mujoco.mj_step(self.scene.model, data, nstep=self._steps_per_tick)
        if not np.all(np.isfinite(data.qpos)) or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            raise SimulationUnstable()

    def _hand_touches_scenery(self) -> bool:
        data, model = self.scene.data, self.scene.model
        for contact in data.contact[: data.ncon]:
            g1, g2 = contact.geom1, contact.geom2
            b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
            if (b1 in self._hand_bodies and g2 in self._static_geoms) or (
                b2 in self._hand_bodies and g1 in self._static_geoms
            ):
                return True
        return False

    def finger_contacts(self) -> dict[int, set[int]]:
        """Instance ids touched by each finger body."""
        data, model = self.scene.data, self.scene.model
        touched = {b: set() for b in self._finger_bodies}
        for contact in data.contact[: data.ncon]:
            b1, b2 = model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]
            for finger in (b1, b2):
                if finger in touched:
                    instance = int(self.scene.geom_instance[contact.geom2 if finger == b1 else contact.geom1])
                    if instance:
                        touched[finger].add(instance)
        return touched

    @staticmethod
    def gripper_command(opening: float) -> float:
        """The hand actuator's control for a finger gap (metres)."""
        return float(np.clip(opening / FULL_OPENING, 0.0, 1.0) * GRIPPER_OPEN)

    def finger_gap(self) -> float:
        return float(sum(self.scene.data.qpos[a] for a in self._finger_qpos))

    def move(
        self, goal: np.ndarray, duration: float, gripper: float, check_collision: bool = False
    ) -> tuple[bool, str]:
        """Interpolate the TCP from where the IK is to `goal`; then let the arm settle on it."""
        start = self.ik.tcp_pose()
        rotations = Rotation.from_matrix(np.stack([start[:3, :3], goal[:3, :3]]))
        slerp = Slerp([0.0, 1.0], rotations)
        ticks = max(1, round(duration / self.config.control_dt))
        for tick in range(1, ticks + 1):
            s = tick / ticks
            s = s * s * (3 - 2 * s)  # smooth start and stop
            waypoint = np.eye(4)
            waypoint[:3, :3] = slerp([s]).as_matrix()[0]
            waypoint[:3, 3] = (1 - s) * start[:3, 3] + s * goal[:3, 3]
            self.tick(self.ik.step(waypoint), gripper)
            if check_collision and self._hand_touches_scenery():
                return False, "the hand touched the bin or the table"
        for _ in range(int(self.config.settle_time_limit / self.config.control_dt)):
            q = self.ik.step(goal)
            self.tick(q, gripper)
            error = self._error(goal)
            if error[0] < self.config.position_tolerance and error[1] < self.config.rotation_tolerance:
                return True, ""
        error = self._error(goal)
        if error[0] < self.config.position_tolerance * 2 and error[1] < self.config.rotation_tolerance * 2:
            return True, ""
        return False, f"TCP {error[0] * 1000:.0f} mm / {np.degrees(error[1]):.0f} deg from the target"

    def _error(self, goal: np.ndarray) -> tuple[float, float]:
        current = self.tcp_pose()
        cos = (np.trace(current[:3, :3].T @ goal[:3, :3]) - 1) / 2
        return float(np.linalg.norm(current[:3, 3] - goal[:3, 3])), float(np.arccos(np.clip(cos, -1, 1)))

    def _wait(self, duration: float, gripper: float, hold: np.ndarray | None = None) -> None:
        for _ in range(round(duration / self.config.control_dt)):
            self.tick(self.ik.step(hold) if hold is not None else None, gripper)

    # ---- the pick ---------------------------------------------------------------------------------
    def _joint_move(self, q_goal: np.ndarray, duration: float, gripper: float) -> None:
        """Straight line in joint space to `q_goal`, then a short settle; the IK follows."""
        ticks = max(1, round(duration / self.config.control_dt))
        start = self.scene.data.qpos[:ARM_DOF].copy()
        for tick in range(1, ticks + 1):
            s = tick / ticks
            s = s * s * (3 - 2 * s)
            self.tick((1 - s) * start + s * q_goal, gripper)
        self._wait(0.3, gripper)
        self.ik.reset(q_goal)

    def go_home(self) -> None:
        """Open the hand and return to the observe pose (out of the camera's view)."""
        self.ik.reset(self.scene.data.qpos[:ARM_DOF])
        self._joint_move(HOME_QPOS[:ARM_DOF], self.config.return_time, GRIPPER_OPEN)

    def execute(self, grasp: Grasp, instance_id: int) -> Outcome:
        """Open to the grasp's opening, transit above the pre-grasp, descend, approach, close, lift, hold:
        an Outcome."""
        wall = time.perf_counter()
        timings: dict[str, float] = {}
        data, config = self.scene.data, self.config
        body = self.scene.body_id(instance_id)
        rest_z = float(data.xpos[body][2])
        rest_heights = {
            i.instance_id: float(data.xpos[self.scene.body_id(i.instance_id)][2])
            for i in self.scene.instances
            if self.scene.in_play(i.instance_id)
        }
        self.ik.reset(data.qpos[:ARM_DOF])
        pregrasp = grasp.T_world_tcp.copy()
        pregrasp[:3, 3] -= grasp.approach * 0.10
        above = pregrasp.copy()
        above[2, 3] += config.safe_height

        def phase(name: str, started: float) -> None:
            timings[name] = round(data.time - started, 3)

        def finish(reason: Reason, detail: str = "", **extra: object) -> Outcome:
            return Outcome(
                reason=reason, timings=timings, wall_time=time.perf_counter() - wall, detail=detail, **extra
            )

        opened = self.gripper_command(grasp.opening)
        try:
            t0 = data.time
            self._joint_move(READY_QPOS, config.ready_time, opened)
            phase("open", t0)
            t0 = data.time
            ok, why = self.move(above, config.transit_time, opened)
            if ok:
                ok, why = self.move(pregrasp, config.pregrasp_time, opened, check_collision=True)
            phase("pregrasp", t0)
            if not ok:
                return finish(Reason.COLLISION if "touched" in why else Reason.IK_FAILED, why)
            t0 = data.time
            ok, why = self.move(grasp.T_world_tcp, config.approach_time, opened, check_collision=True)
            phase("approach", t0)
            if not ok:
                return finish(Reason.COLLISION if "touched" in why else Reason.IK_FAILED, why)
            t0 = data.time
            hold = grasp.T_world_tcp
            still = 0
            for _ in range(int(config.close_time_limit / config.control_dt)):
                gap_before = self.finger_gap()
                self.tick(self.ik.step(hold), GRIPPER_CLOSED)
                still = still + 1 if abs(self.finger_gap() - gap_before) < 1e-4 else 0
                if still >= 5:
                    break
            phase("close", t0)
            if self.finger_gap() < config.min_finger_gap:
                return finish(Reason.MISSED, f"the fingers closed to {self.finger_gap() * 1000:.1f} mm")
            t0 = data.time
            lifted = grasp.T_world_tcp.copy()
            lifted[2, 3] += config.lift_height
            self.move(lifted, config.lift_time, GRIPPER_CLOSED)
            phase("lift", t0)
            t0 = data.time
            self._wait(config.hold_time, GRIPPER_CLOSED, hold=lifted)
            phase("hold", t0)
        except SimulationUnstable:
            return finish(Reason.SIM_UNSTABLE, "the simulation diverged")
        lift = float(data.xpos[body][2]) - rest_z
        contacts = self.finger_contacts()
        both = all(instance_id in touched for touched in contacts.values())
        if lift >= config.success_lift and both:
            return finish(Reason.SUCCESS, lift_height=lift, target_contact=True, lifted_instance=instance_id)
        for other, z in rest_heights.items():
            if (
                other != instance_id
                and float(data.xpos[self.scene.body_id(other)][2]) - z >= config.success_lift
            ):
                return finish(
                    Reason.WRONG_OBJECT,
                    f"instance {other} was lifted instead",
                    lift_height=lift,
                    lifted_instance=other,
                )
        return finish(
            Reason.SLIPPED if lift > 0.01 or both else Reason.MISSED,
            f"target lifted {lift * 1000:.0f} mm",
            lift_height=lift,
            target_contact=both,
        )


class SimulationUnstable(RuntimeError):
    """The physics diverged (NaN state or bad accelerations)."""
