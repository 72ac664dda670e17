"""Campaigns: run folder contents, resume after a hard kill, refusal of a changed config, broken
estimators recorded, serial = parallel = Ray for the same seed."""

from __future__ import annotations

import html
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from binpick.tasks.campaign import CampaignConfig, CampaignError, run_campaign
from binpick.tasks.campaign.episode import seeded_fields
from binpick.tasks.campaign.store import complete_episodes, read_rows
from binpick.tasks.campaign.summary import wilson_interval
from binpick.tasks.grasping.outcome import Reason

EPISODE_ERROR = str(Reason.EPISODE_ERROR)

NOISY = "oracle-noisy?rotation_deg=8&translation_mm=8"
ROOT = Path(__file__).resolve().parents[1]


def _deterministic(rows: list[dict]) -> list[dict]:
    """Rows without the wall-clock fields (their passed-over entries' too), in a canonical order."""

    cleaned = [{"passed_over": [], **seeded_fields(r)} for r in rows]
    return sorted(cleaned, key=lambda r: (r["estimator"], r["episode"], r["attempt"]))


def _without_timing(summary: dict) -> dict:
    return {
        "config": summary["config"],
        "estimators": {
            k: {kk: vv for kk, vv in v.items() if kk != "timing"} for k, v in summary["estimators"].items()
        },
    }


def test_wilson_interval():
    low, high = wilson_interval(8, 10)
    assert 0.49 < low < 0.5 and 0.94 < high < 0.95  # the textbook 95 % interval of 8/10
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0


def test_truncated_last_line_and_cut_episodes(tmp_path):
    path = tmp_path / "episodes.jsonl"
    rows = [
        {"estimator": "a", "episode": 0, "attempt": 1, "attempts_in_episode": 2},
        {"estimator": "a", "episode": 0, "attempt": 2, "attempts_in_episode": 2},
        {"estimator": "a", "episode": 1, "attempt": 1, "attempts_in_episode": 2},
    ]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"estimator": "a", "epis')
    read = read_rows(path)
    assert len(read) == 3
    assert list(complete_episodes(read)) == [("a", 0)]  # episode 1 lost its second line: it reruns
    path.write_text('{"broken\n' + json.dumps(rows[0]) + "\n")
    with pytest.raises(ValueError, match=r"episodes\.jsonl:1"):
        read_rows(path)


def test_run_folder_has_everything(tmp_path):
    config = CampaignConfig.of(estimators=("oracle", NOISY), episodes=2, objects=2, overlay_episodes=1)
    result = run_campaign(config, tmp_path, workers=1, progress=False)
    for name in (
        "config.json",
        "episodes.jsonl",
        "summary.json",
        "summary.md",
        "report.html",
        "success_vs_pose_error.png",
        "pose_error_histograms.png",
        "latency.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    rows = read_rows(tmp_path / "episodes.jsonl")
    assert {r["estimator"] for r in rows} == {"oracle", NOISY}
    for row in rows:
        assert {"seed", "object", "reason", "pose_errors", "timings", "estimator_runtime"} <= set(row)
    # every estimator saw the same bins
    seeds = {(r["estimator"], r["episode"]): r["scene_seed"] for r in rows}
    assert all(seeds[("oracle", e)] == seeds[(NOISY, e)] for e in range(2))
    overlays = [r["overlay"] for r in rows if r.get("overlay")]
    assert overlays and all((tmp_path / o).exists() for o in overlays)
    assert all(r["episode"] == 0 for r in rows if r.get("overlay"))
    oracle = result.summary["estimators"]["oracle"]
    assert oracle["ar"] == pytest.approx(1.0) and oracle["add_01d"] == pytest.approx(1.0)
    assert oracle["success_rate"] == oracle["successes"] / oracle["attempts"]
    assert oracle["success_ci95"][0] <= oracle["success_rate"] <= oracle["success_ci95"][1]
    report = (tmp_path / "report.html").read_text()
    assert "success_vs_pose_error.png" in report and overlays[0] in report and html.escape(NOISY) in report
    assert not (tmp_path / ".workers").exists()  # the workers' heartbeats go with them


def test_changed_config_and_existing_results_are_refused(tmp_path):
    config = CampaignConfig.of(estimators=("oracle",), episodes=1, objects=1)
    run_campaign(config, tmp_path, progress=False)
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(config, tmp_path, progress=False)
    changed = CampaignConfig.of(estimators=("oracle",), episodes=1, objects=2)
    with pytest.raises(CampaignError, match=r"objects: 1 -> 2"):
        run_campaign(changed, tmp_path, resume=True, progress=False)
    assert CampaignConfig.read(tmp_path) == config  # the refused call changed nothing


def test_broken_estimators_are_recorded_and_the_run_completes(tmp_path):
    config = CampaignConfig.of(
        estimators=(
            "broken_estimators:Raises",
            "broken_estimators:ReturnsNaN",
            "broken_estimators:ReturnsNone",
            "broken_estimators:AllocatesUntilItFails",
            "oracle",
        ),
        episodes=1,
        objects=2,
        max_attempts=2,
    )
    result = run_campaign(config, tmp_path, progress=False)
    rows = read_rows(tmp_path / "episodes.jsonl")
    by = {name: [r for r in rows if r["estimator"] == name] for name in config.estimators}
    assert all(r["reason"] == "no_estimate" for r in by["broken_estimators:Raises"])
    assert "model weights not found" in by["broken_estimators:Raises"][0]["detail"]
    assert "non-finite" in by["broken_estimators:ReturnsNaN"][0]["detail"]
    assert "no pose" in by["broken_estimators:ReturnsNone"][0]["detail"]
    assert "MemoryError" in by["broken_estimators:AllocatesUntilItFails"][0]["detail"]
    assert result.summary["estimators"]["oracle"]["successes"] >= 1  # the others still ran
    assert result.summary["estimators"]["broken_estimators:Raises"]["success_rate"] == 0.0
    report = (tmp_path / "report.html").read_text()
    assert "no_estimate&nbsp;" in report and "&amp;nbsp;" not in report  # escaped once, not twice


def test_parallel_and_serial_runs_give_identical_episodes(tmp_path):
    """Every built-in estimator, matchu with its ICP included (Open3D's ICP differed from run to run)."""
    config = CampaignConfig.of(
        estimators=(NOISY, "matchu", "matchu-fast", "ppf", "fpfh"),
        episodes=2,
        objects=2,
        max_attempts=2,
        overlay_episodes=0,
    )
    run_campaign(config, tmp_path / "serial", workers=1, progress=False)
    run_campaign(config, tmp_path / "parallel", workers=2, progress=False)
    serial = _deterministic(read_rows(tmp_path / "serial" / "episodes.jsonl"))
    parallel = _deterministic(read_rows(tmp_path / "parallel" / "episodes.jsonl"))
    assert serial == parallel  # MatchU's too: workers run single-threaded maths


def test_in_process_run_matches_worker_run_for_a_deterministic_estimator(tmp_path):
    config = CampaignConfig.of(estimators=(NOISY,), episodes=2, objects=2, overlay_episodes=0)
    run_campaign(config, tmp_path / "here", workers=0, progress=False)
    run_campaign(config, tmp_path / "worker", workers=1, progress=False)
    here = _deterministic(read_rows(tmp_path / "here" / "episodes.jsonl"))
    assert here == _deterministic(read_rows(tmp_path / "worker" / "episodes.jsonl"))


def test_ray_backend_matches_the_process_backend(tmp_path):
    pytest.importorskip("ray", minversion="2.9")  # a real Ray: a stray ray/ folder imports too
    config = CampaignConfig.of(estimators=(NOISY,), episodes=2, objects=2, overlay_episodes=0)
    run_campaign(config, tmp_path / "process", workers=2, progress=False)
    run_campaign(config, tmp_path / "ray", workers=2, backend="ray", progress=False)
    process = _deterministic(read_rows(tmp_path / "process" / "episodes.jsonl"))
    ray_rows = _deterministic(read_rows(tmp_path / "ray" / "episodes.jsonl"))
    assert process == ray_rows


def test_resume_after_a_hard_kill_gives_the_same_summary(tmp_path):
    args = ["--estimators", f"oracle,{NOISY}", "--episodes", "3", "--objects", "2", "--workers", "1"]
    args += ["--overlay-episodes", "0", "--no-progress"]
    command = [sys.executable, "-m", "binpick.tasks.cli", "eval", *args]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    killed = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(killed)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
    log = killed / "episodes.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if log.exists() and len(read_rows(log)) >= 2:
            break
        time.sleep(0.2)
    assert process.poll() is None, "the campaign finished before it could be killed"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    with log.open("a") as handle:  # as if the kill had cut a write short
        handle.write('{"estimator": "oracle", "episode": 2, "att')
    before = complete_episodes(read_rows(log))
    assert 0 < len(before) < 6
    subprocess.run(
        [*command, "--out", str(killed), "--resume"], cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL
    )
    straight = tmp_path / "straight"
    subprocess.run(
        [*command, "--out", str(straight)], cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL
    )
    resumed_summary = json.loads((killed / "summary.json").read_text())
    straight_summary = json.loads((straight / "summary.json").read_text())
    assert _without_timing(resumed_summary) == _without_timing(straight_summary)
    assert _deterministic(read_rows(log)) == _deterministic(read_rows(straight / "episodes.jsonl"))


def test_an_episode_that_kills_its_worker_is_recorded_and_the_run_goes_on(tmp_path):
    config = CampaignConfig.of(
        estimators=("broken_estimators:KillsItsProcess", "oracle"), episodes=2, objects=1, overlay_episodes=0
    )
    result = run_campaign(config, tmp_path, workers=2, progress=False)
    rows = read_rows(tmp_path / "episodes.jsonl")
    killed = [r for r in rows if r["estimator"] == "broken_estimators:KillsItsProcess"]
    assert len(killed) == 2 and all(
        r["reason"] == EPISODE_ERROR and "worker process died" in r["detail"] for r in killed
    )
    assert result.summary["estimators"]["oracle"]["episodes"] == 2  # the others all ran


def test_bin_picking_figures_of_known_rows():
    from binpick.tasks.campaign.summary import bin_picking_figures

    def row(episode, attempt, reason, outcome="", objects=3, seconds=0.0):
        return {
            "episode": episode,
            "attempt": attempt,
            "is_success": reason == "success",
            "reason": reason,
            "grasp_outcome": outcome,
            "objects_in_bin": objects,
            "timings": {"motion": seconds},
        }

    rows = [
        row(0, 1, "success", "success", seconds=6.0),
        row(0, 2, "no_reachable_grasp"),
        row(0, 3, "missed", "missed", seconds=4.0),
        row(0, 4, "success", "success", seconds=6.0),
        row(1, 1, "wrong_identity", "success", objects=2, seconds=6.0),  # removed, but not a success
        row(1, 2, "slipped", "slipped", seconds=6.0),
        row(1, 3, "missed", "missed", seconds=2.0),
    ]
    figures = bin_picking_figures(rows)
    assert figures["clearance_rate"] == pytest.approx(3 / 5)  # 3 objects left the bins of 5
    assert figures["attempts_per_removed_object"] == pytest.approx(7 / 3)
    assert figures["executed_grasps"] == 6 and figures["success_per_executed_grasp"] == pytest.approx(2 / 6)
    assert figures["longest_failure_run"] == 3  # episode 1: every attempt failed
    assert figures["picks_per_hour_simulated"] == pytest.approx(3600 * 2 / 30.0)
