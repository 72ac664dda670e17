"""Antipodal grasp annotations for the Panda hand."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.objects import load_mesh_file, load_object
from binpick.sim.panda import PANDA_HAND
from binpick.tasks.grasping.jaw_grasps import jaw_graspable, jaw_grasps


@pytest.mark.parametrize("name", ["ketchup", "butter", "proc-0", "proc-9"])
def test_graspable_objects_have_many_valid_grasps(name):
    import open3d as o3d

    model = load_object(name)
    grasps = jaw_grasps(model)
    assert jaw_graspable(model) and len(grasps) >= 50
    assert np.all(grasps.widths <= PANDA_HAND.max_width) and np.all(grasps.widths > 0)
    assert np.all(np.diff(grasps.scores) <= 1e-12)  # best first
    rotations = grasps.poses[:, :3, :3]
    np.testing.assert_allclose(
        rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rotations.shape), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(rotations), 1, atol=1e-9)
    # both contacts (centre +- width/2 along the closing axis y) lie on the surface
    centre, closing = grasps.poses[:, :3, 3], grasps.poses[:, :3, 1]
    contacts = np.concatenate(
        [centre + closing * grasps.widths[:, None] / 2, centre - closing * grasps.widths[:, None] / 2]
    )
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(model.vertices.astype(np.float32), model.faces.astype(np.uint32))
    distance = scene.compute_distance(contacts.astype(np.float32)).numpy()
    assert np.median(distance) < 2e-4 and distance.max() < 3e-3


def test_object_too_wide_for_the_hand_is_marked_not_dropped(box_file):
    model = load_mesh_file(box_file((150, 150, 150)), units="mm")
    assert len(jaw_grasps(model)) == 0
    assert not jaw_graspable(model)


def test_grasps_are_deterministic(box_file):
    a = load_mesh_file(box_file((40, 60, 80)), units="mm")
    b = load_mesh_file(box_file((40, 60, 80), name="again"), units="mm")
    np.testing.assert_array_equal(jaw_grasps(a).poses, jaw_grasps(b).poses)


def test_grasps_cover_every_side_of_a_box(box_file):
    """Balanced over approach directions: each face of a box that fits the hand gets grasps, so a box
    resting on any face can be grasped from above."""
    model = load_mesh_file(box_file((40, 50, 60)), units="mm")
    approaches = jaw_grasps(model).poses[:, :3, 2]
    for axis in range(3):
        for sign in (1.0, -1.0):
            assert np.count_nonzero(sign * approaches[:, axis] > 0.8) >= 10, (axis, sign)


def test_slides_measure_how_far_a_grasp_can_move_up_a_face(box_file):
    from binpick.tasks.grasping.jaw_grasps import MAX_SLIDE, grasp_slides

    model = load_mesh_file(box_file((40, 60, 80)), units="mm")
    pose = np.eye(4)  # closing along y across the 60 mm side, approach +z (down the 80 mm side)
    middle, near_top = pose.copy(), pose.copy()
    middle[:3, 3] = [0.0, 0.0, 0.0]
    near_top[:3, 3] = [0.0, 0.0, -0.034]  # 6 mm below the top face (z = -40 mm) of the box
    slides = grasp_slides(model, np.stack([middle, near_top]), np.array([0.06, 0.06]))
    assert slides[0] == pytest.approx(MAX_SLIDE)
    assert slides[1] == pytest.approx(0.004)  # one 4 mm step, then the contacts leave the face


def test_a_grasp_on_a_thin_shaft_slides_over_its_bulge_but_not_off_an_edge(tmp_path):
    """Flat pads close on a shaft's widest line wherever along the pad it lies: a grasp across a 12 mm
    shaft lying flat may move back 4 mm (the curve recedes 1.5 mm there), not past its top; measured
    as a flat wall (no bulge allowed) it could not move at all."""
    import trimesh

    from binpick.tasks.grasping.jaw_grasps import grasp_slides

    path = tmp_path / "shaft.stl"
    trimesh.creation.cylinder(radius=6.0, height=60.0, sections=64).export(path)
    model = load_mesh_file(path, units="mm")
    across = np.eye(4)  # the shaft's axis is z: close along y, approach along +x onto its equator
    across[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    assert np.allclose(np.cross(across[:3, 0], across[:3, 1]), across[:3, 2])
    slides = grasp_slides(model, across[None], np.array([0.012]))
    assert slides[0] == pytest.approx(0.004)
    assert grasp_slides(model, across[None], np.array([0.012]), bulge_slope=0.0)[0] == 0.0


def test_a_flat_box_wider_than_the_hand_is_rarely_graspable_from_above(box_file):
    from binpick.tasks.grasping.jaw_grasps import top_grasp_probability

    flat = load_mesh_file(box_file((90, 120, 25)), units="mm", name="flat")
    tall = load_mesh_file(box_file((50, 60, 140)), units="mm", name="tall")
    assert top_grasp_probability(flat) < 0.5
    assert top_grasp_probability(tall) > 0.9


def test_a_face_is_flat_toward_the_palm_on_a_box_and_not_across_a_can(box_file, tmp_path):
    """A grasp moved back so far that its contacts sit near the pads' tip is kept on a flat face (a
    box's side, a can along its axis) and not across a can, where the pads' ends would press the
    slope above its widest line."""
    import trimesh

    from binpick.tasks.grasping.jaw_grasps import faces_flat_toward_palm

    box = load_mesh_file(box_file((40, 60, 80)), units="mm")
    path = tmp_path / "can.obj"
    trimesh.creation.cylinder(radius=34.0, height=100.0, sections=96).export(path)  # axis along z
    can = load_mesh_file(path, units="mm")
    across = np.eye(4)  # closing along y across the can's diameter, approach along x (its side)
    across[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).T
    along = np.eye(4)  # the same closing axis, approach along the can's axis (z)
    three_mm, far = np.array([0.003]), np.array([0.007])
    assert faces_flat_toward_palm(box, np.eye(4)[None], np.array([0.06]), three_mm)[0]
    assert faces_flat_toward_palm(box, np.eye(4)[None], np.array([0.06]), far)[0]
    assert faces_flat_toward_palm(can, along[None], np.array([0.068]), far)[0]
    assert not faces_flat_toward_palm(can, across[None], np.array([0.068]), three_mm)[0]
