"""`perception.fit.depth_fit`: how well a posed CAD model explains a segment's depth."""

from __future__ import annotations

import numpy as np

from binpick.perception.fit import depth_fit


def _visible(capture, scene, least: float = 0.6):
    return [i for i in scene.instances if i.visib_fract["overhead"] >= least]


def test_the_right_model_at_the_true_pose_fits_and_a_shifted_pose_or_another_model_does_not(
    clean_scene, clean_obs
):
    """The true pose explains nearly all of a segment's depth; 15 mm nearer the camera or 2 cm aside,
    or another object's model at the same pose, far less (off the observed surface, or where the camera
    saw the floor or a neighbour behind it)."""
    capture = clean_obs
    models = {m.name: m for m in clean_scene.object_models}
    shown = _visible(capture, clean_scene)
    assert len(shown) >= 2
    for instance in shown:
        mask = capture.mask == instance.instance_id
        T = np.linalg.inv(capture.T_world_cam) @ capture.truth.poses[instance.instance_id]
        right = depth_fit(capture.observation, mask, models[instance.name], T)
        assert right.score > 0.85 and right.seen_through < 0.05, (instance.name, right)
        for offset, worse in (([0.0, 0.0, -0.015], 0.6), ([0.02, 0.0, 0.0], 0.2)):  # camera frame
            shifted = T.copy()
            shifted[:3, 3] += offset  # toward the camera; sideways
            moved = depth_fit(capture.observation, mask, models[instance.name], shifted)
            assert moved.score < right.score - worse, (instance.name, offset, right, moved)
        for name, other in models.items():
            if name != instance.name:
                wrong = depth_fit(capture.observation, mask, other, T)
                assert wrong.score < right.score - 0.2, (instance.name, name, right, wrong)


def test_a_segment_without_depth_fits_nothing(clean_scene, clean_obs):
    capture = clean_obs
    empty = np.zeros(capture.depth.shape, bool)
    model = clean_scene.object_models[0]
    assert depth_fit(capture.observation, empty, model, np.eye(4)).score == 0.0
