"""The arm's differential IK (mink) on the robot-only model."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from binpick.sim.panda import PANDA
from binpick.tasks.grasping.ik import ARM_DOF, ArmIK, robot_model


def _rotation_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)))


def test_ik_reaches_a_pose_near_the_ready_pose_within_a_millimetre():
    ik = ArmIK(PANDA.ready)
    ik.reset(PANDA.ready)
    target = ik.tcp_pose()
    target[:3, 3] += [0.05, -0.04, -0.08]
    target[:3, :3] = Rotation.from_euler("z", 20, degrees=True).as_matrix() @ target[:3, :3]
    q, reached = ik.solve(target, PANDA.ready, iterations=400, tolerance=(0.001, 0.01))
    assert reached and q.shape == (ARM_DOF,)
    ik.reset(q)
    pose = ik.tcp_pose()
    assert np.linalg.norm(pose[:3, 3] - target[:3, 3]) < 0.001
    assert _rotation_error(pose, target) < 0.01


def test_ik_reports_an_unreachable_pose_as_not_reached():
    ik = ArmIK(PANDA.ready)
    far = ik.tcp_pose()
    far[:3, 3] = [2.0, 0.0, 0.3]  # 2 m from the base: beyond the Panda's 0.855 m reach
    _, reached = ik.solve(far, PANDA.ready, iterations=100)
    assert not reached


def test_ik_model_puts_the_tcp_where_the_spec_says():
    model = robot_model()
    site = model.site(PANDA.tcp_site)
    assert model.body(int(site.bodyid[0])).name == "hand"
    np.testing.assert_allclose(site.pos, [0, 0, PANDA.tcp_offset])
    assert model.nu >= ARM_DOF
