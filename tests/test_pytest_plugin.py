"""The `binpick` pytest plugin (pytest11 entry point) as a user's CI sees it."""

from __future__ import annotations

import pytest

from binpick.tasks.testing import assert_not_worse, assert_pick_rate, estimator_spec


def test_failure_message_names_rate_reasons_and_run_folder(tmp_path):
    with pytest.raises(AssertionError) as failure:
        assert_pick_rate(
            "broken_estimators:Raises", min_rate=0.5, episodes=1, objects=1, out=tmp_path / "run"
        )
    message = str(failure.value)
    assert "pick rate of 'broken_estimators:Raises' is 0.0% (0/1 attempts" in message
    assert "below the required 50%" in message and "no_estimate 1" in message
    assert str(tmp_path / "run") in message and (tmp_path / "run" / "report.html").exists()


def test_the_paired_check_fails_only_beyond_the_interval(tmp_path):
    """A candidate that never estimates is worse than the oracle on every shared bin: the interval lies
    below zero and the check fails, naming the verdict; against a baseline as good the check passes."""
    settings = {"episodes": 3, "objects": 2, "segmenter": "gt", "max_attempts": 2}
    with pytest.raises(AssertionError) as failure:
        assert_not_worse("broken_estimators:ReturnsNone", "oracle", out=tmp_path / "worse", **settings)
    message = str(failure.value)
    assert "broken_estimators:ReturnsNone vs oracle: -100.0 points" in message
    assert "worse than the baseline beyond the interval" in message and str(tmp_path / "worse") in message
    same = assert_not_worse(
        "broken_estimators:Raises", "broken_estimators:ReturnsNone", out=tmp_path / "tie", **settings
    )
    assert same.difference == 0.0 and not same.resolved


def test_estimator_options_become_a_spec():
    assert (
        estimator_spec("oracle-noisy", {"rotation_deg": 5, "seed": 2}) == "oracle-noisy?rotation_deg=5&seed=2"
    )
    assert estimator_spec("matchu?hypotheses=5", {"icp": False}) == "matchu?hypotheses=5&icp=false"


def test_a_user_test_file_gets_the_fixtures(pytester):
    pytester.makepyfile(
        """
        def test_scene(binpick_scene):
            scene = binpick_scene(seed=1, objects=2)
            assert len(scene.instances) == 2

        def test_env(binpick_env):
            env = binpick_env(estimator="oracle", objects=1)
            observation, info = env.reset(seed=0)
            assert observation["rgb"].shape == (480, 640, 3) and info["estimator"] == "oracle"

        def test_oracle_rate(assert_pick_rate):
            summary = assert_pick_rate("oracle", min_rate=0.5, episodes=1, objects=1)
            assert summary["attempts"] >= 1

        def test_broken_rate(assert_pick_rate):
            assert_pick_rate("broken_estimators:ReturnsNone", min_rate=0.5, episodes=1, objects=1)

        def test_not_worse(assert_not_worse):
            verdict = assert_not_worse("oracle", "broken_estimators:ReturnsNone", episodes=1, objects=1)
            assert verdict.bins == 1
        """
    )
    result = pytester.runpytest("-p", "no:cacheprovider", "-p", "no:dash")
    result.assert_outcomes(passed=4, failed=1)
    result.stdout.fnmatch_lines(["*pick rate of 'broken_estimators:ReturnsNone' is 0.0%*run folder:*"])
