"""Helpers for perception-to-grasp checks in a team's own CI (the pytest plugin exposes them as
fixtures; they work from plain code too)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from binpick.tasks.settings import PickSettings

if TYPE_CHECKING:
    from binpick.tasks.campaign.compare import PairedComparison


def estimator_spec(estimator: str, options: dict[str, Any] | None = None) -> str:
    """'name' plus options -> the 'name?key=value&...' form campaigns take (values as JSON)."""
    if not options:
        return estimator
    joined = "&".join(f"{key}={json.dumps(value)}" for key, value in options.items())
    return f"{estimator}{'&' if '?' in estimator else '?'}{joined}"


def assert_pick_rate(
    estimator: str,
    min_rate: float,
    episodes: int = 3,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    out: Path | str | None = None,
    workers: int = 1,
    settings: PickSettings | None = None,
    **overrides: Any,
) -> dict:
    """Run a seeded pick campaign with `estimator` and fail, naming the rate reached, its confidence
    interval, the failure reasons and the run folder, when the grasp success rate is below `min_rate`.

    Args:
        estimator: a registry name or 'package.module:Class' (`options`: its keyword arguments).
        settings: the pick settings (`tasks.settings.PickSettings`: objects, split or catalogue, bin,
            gripper, segmenter, planner, max_attempts, push, pass_over, ...); `overrides` change any of
            them by name, e.g. `objects=3, bin="tote", gripper="suction", segmenter="gt"`.

    Returns:
        The estimator's summary.
    """
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    chosen = (settings or PickSettings()).with_(**overrides)
    spec = estimator_spec(estimator, options)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="binpick-pick-rate-"))
    config = CampaignConfig((spec,), episodes=episodes, seed=seed, settings=chosen)
    result = run_campaign(config, folder, workers=workers, progress=False)
    summary = result.summary["estimators"][spec]
    if summary["success_rate"] < min_rate:
        where = f"catalogue '{chosen.catalogue}'" if chosen.catalogue else f"split '{chosen.split}'"
        failures = ", ".join(f"{k} {v}" for k, v in summary["reasons"].items() if k != "success") or "none"
        low, high = summary["success_ci95"]
        raise AssertionError(
            f"pick rate of '{spec}' is {summary['success_rate']:.1%} ({summary['successes']}/{summary['attempts']}"
            f" attempts, 95 % CI {low:.0%}-{high:.0%}), below the required {min_rate:.0%} over {episodes} "
            f"episode(s) of {chosen.objects} objects (seed {seed}, {where}, {chosen.bin}, {chosen.gripper} gripper, "
            f"{chosen.planner} planner, {chosen.segmenter} segmenter); failures: {failures}; "
            f"run folder: {folder} (open {result.report})"
        )
    return summary


def assert_not_worse(
    candidate: str,
    baseline: str,
    episodes: int = 10,
    seed: int = 0,
    margin: float = 0.0,
    out: Path | str | None = None,
    workers: int = 1,
    settings: PickSettings | None = None,
    **overrides: Any,
) -> PairedComparison:
    """Run `candidate` and `baseline` on the same seeded bins and fail only when the candidate's grasp
    success is worse than the baseline's beyond the paired 95 % interval (by more than `margin`): the
    regression check that does not flip on noise (`tasks.campaign.compare`: a bootstrap over bins).

    Args:
        candidate, baseline: registry names, import paths or 'name?key=value' specs.
        margin: a drop (a fraction, e.g. 0.05) the check tolerates even when it is resolved.
        settings: the pick settings; `overrides` change any of them by name, as for `assert_pick_rate`.

    Returns:
        The paired comparison (its `sentence()` says the verdict).

    Raises:
        AssertionError: the whole interval of candidate minus baseline lies below `-margin`.
    """
    from binpick.tasks.campaign import CampaignConfig, run_campaign
    from binpick.tasks.campaign.compare import compare_rows, rows_by_estimator

    if candidate == baseline:
        raise ValueError(f"the candidate and the baseline are the same estimator '{candidate}'")
    chosen = (settings or PickSettings()).with_(**overrides)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="binpick-not-worse-"))
    config = CampaignConfig((candidate, baseline), episodes=episodes, seed=seed, settings=chosen)
    result = run_campaign(config, folder, workers=workers, progress=False)
    rows = rows_by_estimator(folder)
    comparison = compare_rows(rows.get(candidate, []), rows.get(baseline, []), (candidate, baseline))
    if comparison.high < -margin:
        raise AssertionError(
            f"{comparison.sentence()}: worse than the baseline beyond the interval"
            + (f" and the {margin:.0%} allowed" if margin else "")
            + f"; run folder: {folder} (open {result.report})"
        )
    return comparison
