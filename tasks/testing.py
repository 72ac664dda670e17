"""Helpers for perception-to-grasp checks in a team's own CI (the pytest plugin exposes them as
fixtures; they work from plain code too)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any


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
    objects: int = 3,
    split: str = "test",
    options: dict[str, Any] | None = None,
    out: Path | str | None = None,
    workers: int = 1,
    max_attempts: int | None = None,
    planner: str = "sensed",
    attempt_timeout: float = 120.0,
    segmenter: str = "learned",
    catalogue: str | None = None,
    bin: str = "tray",
    gripper: str = "parallel",
    push: bool = True,
    pass_over: bool = True,
) -> dict:
    """Run a seeded pick campaign with `estimator` (a registry name or 'package.module:Class') and fail
    with the rate reached, its confidence interval, the failure reasons and the run folder when the
    grasp success rate is below `min_rate`. `segmenter` finds the objects ("learned": from the camera;
    "gt": the renderer's masks, ground truth); `catalogue` bins your own parts instead of `split`'s;
    `bin` is "tray" or "tote", `gripper` "parallel" or "suction"; `push`: push a target no grasp reaches
    (parallel jaw; pushes are not pick attempts); `pass_over`: pick another detection a grasp reaches
    before pushing or refusing the chosen one.
    Returns the estimator's summary."""
    from binpick.tasks.campaign import CampaignConfig, run_campaign

    spec = estimator_spec(estimator, options)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="binpick-pick-rate-"))
    config = CampaignConfig(
        estimators=(spec,),
        episodes=episodes,
        seed=seed,
        objects=objects,
        split=split,
        max_attempts=max_attempts,
        planner=planner,
        attempt_timeout=attempt_timeout,
        segmenter=segmenter,
        catalogue=catalogue,
        bin=bin,
        gripper=gripper,
        push=push,
        pass_over=pass_over,
    )
    result = run_campaign(config, folder, workers=workers, progress=False)
    summary = result.summary["estimators"][spec]
    if summary["success_rate"] < min_rate:
        where = f"catalogue '{catalogue}'" if catalogue else f"split '{split}'"
        failures = ", ".join(f"{k} {v}" for k, v in summary["reasons"].items() if k != "success") or "none"
        low, high = summary["success_ci95"]
        raise AssertionError(
            f"pick rate of '{spec}' is {summary['success_rate']:.1%} ({summary['successes']}/{summary['attempts']}"
            f" attempts, 95 % CI {low:.0%}-{high:.0%}), below the required {min_rate:.0%} over {episodes} "
            f"episode(s) of {objects} objects (seed {seed}, {where}, {bin}, {gripper} gripper, {planner} planner, {segmenter} "
            f"segmenter); failures: {failures}; "
            f"run folder: {folder} (open {result.report})"
        )
    return summary
