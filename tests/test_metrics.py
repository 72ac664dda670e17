"""BOP metrics on cases worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from binpick.objects.model import ContinuousSymmetry
from binpick.objects.symmetry import rotation_about, symmetry_transforms
from binpick.perception.metrics import (
    MSSD_THRESHOLDS,
    PoseErrors,
    add,
    adds,
    depth_to_distance,
    mspd,
    mssd,
    recall_scores,
    rotation_error_deg,
    vsd,
)

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
# Four model points; the object sits 1 m in front of the camera.
POINTS = np.array([[0.05, 0, 0], [-0.05, 0, 0], [0, 0.05, 0], [0, -0.05, 0]])
T_GT = np.eye(4)
T_GT[2, 3] = 1.0


def test_identity_gives_zero_error():
    identity = [np.eye(4)]
    assert add(T_GT, T_GT, POINTS) == 0
    assert adds(T_GT, T_GT, POINTS) == 0
    assert mssd(T_GT, T_GT, POINTS, np.stack(identity)) == 0
    assert mspd(T_GT, T_GT, POINTS, np.stack(identity), K) == 0
    assert rotation_error_deg(np.eye(3), np.eye(3)) == 0


def test_pure_translation_of_known_size():
    shifted = T_GT.copy()
    shifted[0, 3] = 0.01  # 10 mm along camera x, all points at z = 1 m
    identity = np.eye(4)[None]
    assert add(shifted, T_GT, POINTS) == pytest.approx(0.01)
    assert mssd(shifted, T_GT, POINTS, identity) == pytest.approx(0.01)
    assert mspd(shifted, T_GT, POINTS, identity, K) == pytest.approx(6.0)  # 600 px/m * 0.01 m / 1 m
    # ADD-S: closest points; the x-axis pair is 0.1 m apart so each point's nearest stays itself
    assert adds(shifted, T_GT, POINTS) == pytest.approx(0.01)


def test_rotation_by_a_declared_symmetry():
    symmetries = symmetry_transforms(np.stack([rotation_about([0, 0, 1], np.pi)]), ())
    rotated = T_GT @ rotation_about([0, 0, 1], np.pi)
    assert mssd(rotated, T_GT, POINTS, symmetries) == pytest.approx(0, abs=1e-12)
    assert mspd(rotated, T_GT, POINTS, symmetries, K) == pytest.approx(0, abs=1e-9)
    assert add(rotated, T_GT, POINTS) == pytest.approx(0.1)  # each point lands on its opposite
    assert adds(rotated, T_GT, POINTS) == pytest.approx(0, abs=1e-12)
    assert rotation_error_deg(rotated[:3, :3], T_GT[:3, :3]) == pytest.approx(180)


def test_continuous_symmetry_discretisation():
    transforms = symmetry_transforms(
        np.zeros((0, 4, 4)), (ContinuousSymmetry((0, 0, 1)),), continuous_steps=12
    )
    assert transforms.shape == (12, 4, 4)
    angles = sorted(round(np.degrees(np.arctan2(t[1, 0], t[0, 0])) % 360) for t in transforms)
    assert angles == list(range(0, 360, 30))
    with_flip = symmetry_transforms(
        np.stack([rotation_about([1, 0, 0], np.pi)]), (ContinuousSymmetry((0, 0, 1)),), 12
    )
    assert with_flip.shape == (24, 4, 4)
    # a rotation of 45 deg about z, between two steps of 30 deg: MSSD is the chord of 15 deg at 5 cm
    rotated = T_GT @ rotation_about([0, 0, 1], np.radians(45))
    expected = 2 * 0.05 * np.sin(np.radians(15) / 2)
    assert mssd(rotated, T_GT, POINTS, transforms) == pytest.approx(expected, rel=1e-9)


def _errors(mssd_fraction: float, mspd_px: float, vsd_error: float, diameter: float = 0.1) -> PoseErrors:
    return PoseErrors(
        add=mssd_fraction * diameter,
        adds=mssd_fraction * diameter,
        mssd=mssd_fraction * diameter,
        mspd=mspd_px,
        vsd=np.full(10, vsd_error),
        rotation_deg=0.0,
        translation_m=0.0,
        diameter=diameter,
        symmetric=False,
    )


def test_average_recall_of_a_known_mix():
    errors = [
        _errors(0.0, 0.0, 0.0),  # perfect: recall 1 for every threshold
        _errors(
            0.27, 27.0, 0.27
        ),  # MSSD hits for 0.30..0.50 (5 of 10); MSPD 30..50 px (5 of 10); VSD 5 of 10
        _errors(0.9, 99.0, 0.9),  # misses everything
        None,  # not estimated: a miss
    ]
    scores = recall_scores(errors)
    assert scores.ar_mssd == pytest.approx((1 + 0.5) / 4)
    assert scores.ar_mspd == pytest.approx((1 + 0.5) / 4)
    assert scores.ar_vsd == pytest.approx((1 + 0.5) / 4)
    assert scores.ar == pytest.approx(0.375)
    assert scores.add_01d == pytest.approx(1 / 4)  # only the perfect one is under 0.1 d
    assert len(MSSD_THRESHOLDS) == 10


def test_mspd_thresholds_scale_with_image_width():
    errors = [_errors(0.0, 12.0, 0.0)]
    # at 640 px, 12 px passes 15..50 (8 of 10); at 1280 px the thresholds double to 10..100: 20..100 pass (9)
    assert recall_scores(errors, image_width=640).ar_mspd == pytest.approx(0.8)
    assert recall_scores(errors, image_width=1280).ar_mspd == pytest.approx(0.9)


def test_vsd_hand_cases():
    depth_test = np.zeros((40, 40), np.float32)
    depth_test[10:30, 10:30] = 1.0
    gt = depth_test.copy()
    assert np.all(vsd(gt, gt, depth_test, K, diameter=0.1) == 0)
    # estimate covers the same pixels, 12 mm farther: step cost fires for tau < 0.12 (0.05, 0.10)
    est = gt.copy()
    est[gt > 0] += 0.012
    errors = vsd(est, gt, depth_test, K, diameter=0.1)
    np.testing.assert_allclose(errors[:2], 1.0, atol=1e-6)
    np.testing.assert_allclose(errors[2:], 0.0, atol=1e-6)
    # estimate elsewhere in the image: nothing overlaps, error 1 for every tau
    away = np.zeros_like(gt)
    away[0:5, 0:5] = 1.0
    assert np.all(vsd(away, gt, depth_test, K, diameter=0.1) == 1)


def test_distance_image():
    depth = np.ones((480, 640), np.float32)
    distance = depth_to_distance(depth, K)
    assert distance[240, 320] == pytest.approx(1.0)
    assert distance[240, 920 - 320] == pytest.approx(np.sqrt(1 + (280 / 600) ** 2))


@pytest.mark.parametrize(
    ("mesh", "axis", "angle_deg"),
    [
        ("box", (0, 0, 1), 180.0),  # a box turned end for end
        ("box", (1, 0, 0), 180.0),  # a box upside down
        ("cylinder", (0, 0, 1), 73.0),  # a can turned about its axis
    ],
)
def test_rotation_error_is_reported_against_the_shapes_own_symmetries_too(mesh, axis, angle_deg):
    """An untextured box flipped end for end is a 180 deg error against its declared (none) symmetries,
    and no error against its geometric ones; a rotation no symmetry explains stays an error in both."""
    import trimesh

    from binpick.objects.mesh_io import model_from_part
    from binpick.objects.texture import TexturedPart, solid_texture, uniform_uvs
    from binpick.perception.metrics import ErrorContext, pose_errors

    shape = (
        trimesh.creation.box(extents=(0.12, 0.08, 0.04))
        if mesh == "box"
        else trimesh.creation.cylinder(0.03, 0.1)
    )
    faces = np.asarray(shape.faces)
    model = model_from_part(
        TexturedPart(
            np.asarray(shape.vertices), faces, uniform_uvs(len(faces)), solid_texture([0.5, 0.5, 0.5])
        ),
        name=f"test_{mesh}",
        source="test",
    )
    context = ErrorContext.for_model(model, geometric=True)
    T_est = T_GT @ rotation_about(axis, np.radians(angle_deg))
    errors = pose_errors(T_est, T_GT, context, K)
    assert errors.rotation_deg == pytest.approx(angle_deg, abs=0.5)
    assert errors.rotation_geometric_deg < 5.5  # continuous axes are discretised in 10 deg steps
    assert "rotation_geometric_deg" in errors.as_dict()
    skew = T_GT @ rotation_about((1, 1, 0), np.radians(30))
    assert pose_errors(skew, T_GT, context, K).rotation_geometric_deg == pytest.approx(30, abs=5.5)
    assert pose_errors(T_est, T_GT, ErrorContext.for_model(model), K).rotation_geometric_deg is None
