"""Perception-to-grasp checks through the binpick pytest plugin: the project's own, and the example a
team copies for its estimator (replace the name with 'my_package.module:MyEstimator')."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.e2e


def test_oracle_picks_from_seeded_bins(assert_pick_rate):
    """Objects found by the trained segmenter (the default); the oracle's pose of what each segment covers."""
    summary = assert_pick_rate("oracle", min_rate=0.8, episodes=3, seed=0, objects=3)
    # AR 1 on every attempt whose segment was identified right; a wrong identity scores 0
    assert summary["ar"] >= 0.85 and summary["identification_rate"] >= 0.85, summary


def test_oracle_on_the_renderers_masks_is_perfect(assert_pick_rate):
    summary = assert_pick_rate("oracle", min_rate=0.8, episodes=2, seed=0, objects=3, segmenter="gt")
    assert summary["ar"] == pytest.approx(1.0) and summary["identification_rate"] == 1.0


def test_matchu_picks_from_its_own_estimates(assert_pick_rate):
    summary = assert_pick_rate("matchu", min_rate=0.4, episodes=2, seed=0, objects=3)
    assert summary["ar"] > 0.3
