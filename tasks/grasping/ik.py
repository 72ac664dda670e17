"""Differential inverse kinematics of the Panda with mink, on a robot-only model (the scene's free
objects never enter the QP)."""

from __future__ import annotations

from functools import cache

import mink
import mujoco
import numpy as np

from binpick.sim import assets
from binpick.sim.panda import PANDA, tcp_offset

ARM_DOF = PANDA.arm_dof  # the first ARM_DOF joints of the model are the arm's
TCP_SITE = PANDA.tcp_site


@cache
def robot_model(tcp: float = PANDA.tcp_offset) -> mujoco.MjModel:
    """The Menagerie Panda with the testbed's TCP site `tcp` along the hand's z, as in the scene (base at
    the world origin)."""
    spec = mujoco.MjSpec.from_file(str(assets.panda_mjcf()))
    spec.body("hand").add_site(name=TCP_SITE, pos=[0, 0, tcp])
    return spec.compile()


def pose_error(current: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (rad) error between two TCP poses (4x4)."""
    position = float(np.linalg.norm(current[:3, 3] - target[:3, 3]))
    cos = (np.trace(current[:3, :3].T @ target[:3, :3]) - 1) / 2
    return position, float(np.arccos(np.clip(cos, -1, 1)))


class ArmIK:
    """A frame task on the TCP, a posture task, configuration and velocity limits, solved with daqp."""

    def __init__(
        self, posture: np.ndarray, dt: float = 0.02, max_joint_speed: float = 1.5, gripper: str = "parallel"
    ) -> None:
        self.model = robot_model(tcp_offset(gripper))
        self.configuration = mink.Configuration(self.model)
        self.dt = dt
        self.tcp_task = mink.FrameTask(
            TCP_SITE, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3
        )
        self.posture_task = mink.PostureTask(self.model, cost=1e-2)
        q = np.zeros(self.model.nq)
        q[: len(posture)] = posture
        self.configuration.update(q)
        self.posture_task.set_target_from_configuration(self.configuration)
        velocities = {self.model.joint(j).name: max_joint_speed for j in range(ARM_DOF)}
        self.limits = [mink.ConfigurationLimit(self.model), mink.VelocityLimit(self.model, velocities)]

    def reset(self, q_arm: np.ndarray) -> None:
        q = self.configuration.q.copy()
        q[:ARM_DOF] = q_arm[:ARM_DOF]
        self.configuration.update(q)

    @property
    def q_arm(self) -> np.ndarray:
        return self.configuration.q[:ARM_DOF].copy()

    def tcp_pose(self) -> np.ndarray:
        return self.configuration.get_transform_frame_to_world(TCP_SITE, "site").as_matrix()

    def step(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """One IK step toward the target; returns the new arm joint command."""
        self.tcp_task.set_target(mink.SE3.from_matrix(T_world_tcp))
        velocity = mink.solve_ik(
            self.configuration,
            [self.tcp_task, self.posture_task],
            self.dt,
            "daqp",
            damping=1e-3,
            limits=self.limits,
        )
        self.configuration.integrate_inplace(velocity, self.dt)
        return self.q_arm

    def error(self, T_world_tcp: np.ndarray) -> tuple[float, float]:
        """Position (m) and rotation (rad) error of the IK configuration to a target."""
        return pose_error(self.tcp_pose(), T_world_tcp)

    def solve(
        self,
        T_world_tcp: np.ndarray,
        q_start: np.ndarray,
        iterations: int = 150,
        tolerance: tuple[float, float] = (0.005, 0.05),
    ) -> tuple[np.ndarray, bool]:
        """Iterate to a target from `q_start`: (arm joints, whether the target was reached)."""
        self.reset(q_start)
        for _ in range(iterations):
            self.step(T_world_tcp)
            position, rotation = self.error(T_world_tcp)
            if position < tolerance[0] and rotation < tolerance[1]:
                return self.q_arm, True
        return self.q_arm, False
