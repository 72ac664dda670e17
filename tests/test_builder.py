"""The MjSpec-built world has what the Panda spec and the planner name."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from binpick.sim.builder import STATIC_GEOMS
from binpick.sim.panda import PANDA, hand_boxes
from binpick.tasks.grasping.ik import ArmIK


@pytest.fixture(scope="module")
def scene():
    from binpick.sim import BinScene, SceneConfig

    built = BinScene(SceneConfig(num_objects=2, split="test", depth_noise=None), seed=1)
    yield built
    built.close()


def test_the_model_has_the_joints_bodies_sites_and_geoms_the_spec_names(scene):
    model = scene.model
    for body in (*PANDA.arm_bodies, *PANDA.hand_bodies, *PANDA.finger_bodies):
        assert model.body(body).id >= 0
    for joint in PANDA.finger_joints:
        assert model.joint(joint).type == mujoco.mjtJoint.mjJNT_SLIDE
    assert [model.joint(j).name for j in range(PANDA.arm_dof)] == [f"joint{k}" for k in range(1, 8)]
    for geom in STATIC_GEOMS:
        assert model.geom(geom).id >= 0
    with pytest.raises(KeyError):  # the planner's proxy lives in its own planning scene
        model.body(PANDA.proxy_body)
    site = model.site(PANDA.tcp_site)
    np.testing.assert_allclose(site.pos, [0, 0, PANDA.tcp_offset])


def test_the_robot_starts_in_the_observe_pose_and_matches_the_ik_model(scene):
    np.testing.assert_allclose(scene.data.qpos[: len(PANDA.home_qpos)], PANDA.home, atol=0.02)
    # forward kinematics of the scene's arm and of the IK's robot-only model agree at the ready pose
    data = mujoco.MjData(scene.model)
    data.qpos[: PANDA.arm_dof] = PANDA.ready
    mujoco.mj_kinematics(scene.model, data)
    ik = ArmIK(PANDA.ready)
    site = scene.model.site(PANDA.tcp_site).id
    np.testing.assert_allclose(data.site_xpos[site], ik.tcp_pose()[:3, 3], atol=1e-9)


@pytest.mark.parametrize("half_gap", [0.0, 0.02, 0.04])
def test_the_hand_proxy_bounds_the_fingers_collision_geometry(half_gap):
    """Every vertex of the Menagerie fingers' collision geometry lies inside the proxy's boxes (tip,
    knuckle, palm) at the same finger gap: the planner's clearance is the clearance of the real hand (a
    proxy finger 12 mm thick let a closed hand pushing beside a wall touch it with the finger's root)."""
    from binpick.sim import assets

    model = mujoco.MjModel.from_xml_path(str(assets.panda_mjcf()))
    data = mujoco.MjData(model)
    data.qpos[PANDA.arm_dof : PANDA.arm_dof + 2] = half_gap
    mujoco.mj_kinematics(model, data)
    hand = model.body("hand").id
    R = data.xmat[hand].reshape(3, 3)
    p = data.xpos[hand] + R[:, 2] * PANDA.tcp_offset  # the TCP
    boxes = hand_boxes(PANDA.hand, opening=2 * half_gap)
    checked = 0
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        if body not in PANDA.finger_bodies or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            local = model.mesh_vert[start : start + count]
        else:
            size = model.geom_size[g]
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
        world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        in_tcp = (world - p) @ R
        inside = np.zeros(len(in_tcp), dtype=bool)
        for lo, hi in boxes:
            inside |= np.all((in_tcp >= lo - 5e-4) & (in_tcp <= hi + 5e-4), axis=1)
        assert inside.all(), f"{body} geom {g}: {in_tcp[~inside][:3]}"
        checked += len(in_tcp)
    assert checked > 100
