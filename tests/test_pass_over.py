"""A target no grasp reaches is passed over for another part a grasp reaches, before it is pushed."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np

from binpick.tasks.campaign.summary import summarize_estimator
from binpick.tasks.grasping.planner import PlanResult


def _decline(env, mask: np.ndarray) -> None:
    """Make the planner find no grasp on one segment (as for a part wedged against a wall)."""
    planner = env.unwrapped.cell.pick_attempt.planner
    plan = planner.plan

    def declining(T_world_obj, model, *args, **kwargs):
        if np.array_equal(kwargs.get("target_mask"), mask):
            return PlanResult(None).fail("declined by the test")
        return plan(T_world_obj, model, *args, **kwargs)

    planner.plan = declining


def _env(pass_over: bool):
    return gym.make(
        "binpick/BinPick-v0",
        num_objects=3,
        estimator="oracle",
        segmenter="gt",
        depth_noise=False,
        push=False,
        pass_over=pass_over,
    )


def _step_with_first_declined(pass_over: bool):
    """Step on detection 0 of seed 5's bin with no grasp on its part: (env, its detection, info)."""
    env = _env(pass_over)
    env.reset(seed=5)
    target = env.unwrapped.detections[0]
    _decline(env, target.mask)
    return env, target, env.step(0)[4]


def test_a_target_no_grasp_reaches_is_passed_over_for_one_a_grasp_reaches():
    env, target, info = _step_with_first_declined(pass_over=True)
    assert info["detection_index"] != 0
    assert info["instance_id"] != target.instance_id
    assert info["reason"] != "no_reachable_grasp", info["detail"]
    assert info["grasp"] is not None  # a grasp was made on another part
    assert [entry["instance_id"] for entry in info["passed_over"]] == [target.instance_id]
    left = info["passed_over"][0]
    assert left["reason"] == "no_reachable_grasp" and "declined by the test" in left["detail"]
    assert left["pose_errors"]["ar"] == 1.0  # its estimate is recorded (the oracle's: exact)
    env.close()


def test_without_passing_over_or_with_nothing_else_graspable_the_target_is_refused():
    env, _, info = _step_with_first_declined(pass_over=False)
    assert info["detection_index"] == 0 and info["reason"] == "no_reachable_grasp"
    assert info["passed_over"] == []
    env.close()

    env = _env(pass_over=True)
    env.reset(seed=5)
    for detection in env.unwrapped.detections:
        _decline(env, detection.mask)
    _, _, _, _, info = env.step(0)
    assert info["detection_index"] == 0 and info["reason"] == "no_reachable_grasp"
    assert len(info["passed_over"]) == 2 and "2 other detections" in info["detail"]
    env.close()


def test_passed_over_detections_are_counted_in_the_summary_and_are_no_attempts():
    rows = [
        {
            "episode": 0,
            "attempt": 1,
            "objects_in_bin": 2,
            "reason": "success",
            "is_success": True,
            "grasp_outcome": "success",
            "pose_errors": {"ar": 1.0, "add_01d": True, "rotation_deg": 0.0, "translation_mm": 0.0},
            "passed_over": [{"instance_id": 2, "reason": "no_reachable_grasp"}],
        },
        {
            "episode": 0,
            "attempt": 2,
            "objects_in_bin": 1,
            "reason": "success",
            "is_success": True,
            "grasp_outcome": "success",
            "pose_errors": {"ar": 1.0, "add_01d": True, "rotation_deg": 0.0, "translation_mm": 0.0},
            "passed_over": [],
        },
    ]
    summary = summarize_estimator(rows)
    assert summary["attempts"] == 2 and summary["passed_over"] == 1
    assert np.isclose(summary["success_rate"], 1.0)


def test_a_campaign_ends_an_episode_once_nothing_in_view_has_a_grasp(tmp_path, monkeypatch):
    """Every detection planned for and none with a grasp (nor a push): one refusal, not one per part;
    with stirs, one more after each stir that changed the bin near them, at most STIRS_WITHOUT_PICK."""
    from binpick.tasks.campaign import CampaignConfig, run_campaign
    from binpick.tasks.grasping.planner import GraspPlanner
    from binpick.tasks.grasping.policy import STIRS_WITHOUT_PICK

    monkeypatch.setattr(GraspPlanner, "plan", lambda self, *args, **kwargs: PlanResult(None).fail("no room"))
    config = CampaignConfig.of(
        estimators=("oracle",), episodes=1, seed=5, objects=3, segmenter="gt", push=False, stir=False,
        overlay_episodes=0,
    )  # fmt: skip
    result = run_campaign(config, tmp_path / "run", workers=0, progress=False)
    summary = result.summary["estimators"]["oracle"]
    assert summary["attempts"] == 1 and summary["reasons"] == {"no_reachable_grasp": 1}
    assert summary["passed_over"] == 2
    stirred_config = replace(config, settings=config.settings.with_(stir=True))
    stirred = run_campaign(stirred_config, tmp_path / "stirred", workers=0, progress=False)
    summary = stirred.summary["estimators"]["oracle"]
    stirs = summary["bin_picking"]["stirs"]
    assert 1 <= stirs <= STIRS_WITHOUT_PICK and summary["pushes"] == stirs
    assert (
        summary["reasons"] == {"no_reachable_grasp": summary["attempts"]} and summary["attempts"] <= stirs + 1
    )
