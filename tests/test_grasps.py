"""Antipodal grasp annotations for the Panda hand."""

from __future__ import annotations

import numpy as np
import pytest

from objects import load_mesh_file, load_object
from objects.grasps import PANDA_HAND


@pytest.mark.parametrize("name", ["ketchup", "butter", "proc-0", "proc-9"])
def test_graspable_objects_have_many_valid_grasps(name):
    import open3d as o3d

    model = load_object(name)
    grasps = model.grasps
    assert model.graspable and len(grasps) >= 50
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
    assert len(model.grasps) == 0
    assert not model.graspable


def test_grasps_are_deterministic(box_file):
    a = load_mesh_file(box_file((40, 60, 80)), units="mm")
    b = load_mesh_file(box_file((40, 60, 80), name="again"), units="mm")
    np.testing.assert_array_equal(a.grasps.poses, b.grasps.poses)
