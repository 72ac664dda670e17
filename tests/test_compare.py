"""Paired comparisons over the same bins: the difference, its bootstrap interval, the verdict."""

from __future__ import annotations

import pytest

from binpick.tasks.campaign.compare import compare_estimators, compare_rows, per_bin
from binpick.tasks.errors import CampaignError


def rows(outcomes: dict[int, list[bool]]) -> list[dict]:
    """Rows of one estimator: per episode (bin), the success of each pick attempt."""
    return [
        {"episode": episode, "attempt": k + 1, "is_success": ok, "reason": "success" if ok else "missed"}
        for episode, results in outcomes.items()
        for k, ok in enumerate(results)
    ]


def test_pushes_are_no_pick_attempts():
    pushed = [*rows({0: [True, False]}), {"episode": 0, "attempt": 3, "reason": "pushed"}]
    assert per_bin(pushed) == {0: (1, 2)}


def test_a_clear_difference_over_many_bins_is_resolved():
    good = rows({e: [True, True, True] for e in range(30)})
    poor = rows({e: [True, False, False] if e % 2 else [False, True, False] for e in range(30)})
    result = compare_rows(good, poor, ("good", "poor"))
    assert result.bins == 30 and result.difference == pytest.approx(2 / 3)
    assert result.resolved and result.low > 0.5 and result.high <= 0.7 + 1e-9
    assert (
        "good vs poor: +66.7 points" in result.sentence()
        and "better beyond the interval" in result.sentence()
    )


def test_a_small_difference_on_few_bins_is_not_resolved_and_says_how_many_would_be_needed():
    a = rows({0: [True, True, False], 1: [True, False, True], 2: [True, True, True]})
    b = rows({0: [True, False, False], 1: [True, True, False], 2: [True, True, True]})
    result = compare_rows(a, b, ("a", "b"))
    assert not result.resolved and result.low <= 0 <= result.high
    assert "not resolved at 9 / 9 attempts" in result.sentence()
    assert result.bins_to_resolve is not None and result.bins_to_resolve > 3
    assert compare_rows(a, b, ("a", "b")) == result  # seeded


def test_only_shared_bins_are_compared_and_none_shared_is_an_error():
    a = rows({0: [True], 1: [True], 5: [False]})
    b = rows({0: [False], 1: [True], 7: [True]})
    assert compare_rows(a, b, ("a", "b")).bins == 2
    with pytest.raises(CampaignError, match="share no bin"):
        compare_rows(rows({0: [True]}), rows({1: [True]}), ("a", "b"))


def test_every_pair_or_each_against_a_baseline():
    runs = {name: rows({0: [True], 1: [False]}) for name in ("matchu", "ppf", "oracle")}
    assert [(c.candidate, c.baseline) for c in compare_estimators(runs)] == [
        ("matchu", "ppf"),
        ("matchu", "oracle"),
        ("ppf", "oracle"),
    ]
    assert [(c.candidate, c.baseline) for c in compare_estimators(runs, "ppf")] == [
        ("matchu", "ppf"),
        ("oracle", "ppf"),
    ]
    with pytest.raises(CampaignError, match="no estimator 'fpfh'"):
        compare_estimators(runs, "fpfh")


def test_binpick_compare_on_run_folders(tmp_path):
    import subprocess
    import sys

    from binpick.tasks.campaign import CampaignConfig, run_campaign

    noisy = "oracle-noisy?rotation_deg=20&translation_mm=10"
    config = CampaignConfig.of(estimators=("oracle", noisy), episodes=2, objects=1, overlay_episodes=0)
    run_campaign(config, tmp_path / "run", workers=0, progress=False)
    summary = (tmp_path / "run" / "summary.md").read_text()
    assert f"- oracle vs {noisy}: " in summary and "over 2 shared bins" in summary
    command = [sys.executable, "-m", "binpick.tasks.cli", "compare"]
    result = subprocess.run(
        [*command, str(tmp_path / "run"), "--baseline", "oracle"], capture_output=True, text=True
    )
    assert result.returncode == 0 and result.stdout.startswith(f"{noisy} vs oracle: ")
    run_campaign(
        CampaignConfig.of(estimators=("oracle",), episodes=2, objects=1),
        tmp_path / "again",
        workers=0,
        progress=False,
    )
    both = subprocess.run(
        [*command, str(tmp_path / "run"), str(tmp_path / "again"), "--estimator", "oracle"],
        capture_output=True,
        text=True,
    )
    assert both.returncode == 0 and both.stdout.startswith("oracle (again) vs oracle (run): +0.0 points"), (
        both.stderr
    )
    other_bins = CampaignConfig.of(estimators=("oracle",), episodes=2, objects=1, seed=5)
    run_campaign(other_bins, tmp_path / "other", workers=0, progress=False)
    refused = subprocess.run(
        [*command, str(tmp_path / "run"), str(tmp_path / "other")], capture_output=True, text=True
    )
    assert refused.returncode == 2 and "not run on the same bins (seed differ)" in refused.stderr
