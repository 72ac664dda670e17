"""Campaigns that cannot hang, leak or double-write: real hangs, real kills, real concurrent writers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

from binpick.tasks.campaign import CampaignConfig, CampaignError, run_campaign
from binpick.tasks.campaign.store import read_rows
from binpick.tasks.errors import SettingsError
from binpick.tasks.grasping.limits import AttemptTimeout

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(TESTS)}  # the broken estimators; binpick is installed


def _binpick(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "binpick.tasks.cli", *args],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not condition():
        if time.time() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def test_a_hung_estimator_is_recorded_as_a_timeout_and_the_campaign_finishes(tmp_path):
    config = CampaignConfig.of(
        estimators=("broken_estimators:Sleeps", "oracle"),
        episodes=1,
        objects=2,
        max_attempts=2,
        attempt_timeout=2,
        overlay_episodes=0,
    )
    start = time.time()
    result = run_campaign(config, tmp_path, workers=1, progress=False)
    assert time.time() - start < 90
    rows = read_rows(tmp_path / "episodes.jsonl")
    slept = [r for r in rows if r["estimator"] == "broken_estimators:Sleeps"]
    assert slept and all(r["reason"] == "timeout" for r in slept)
    assert "estimate ran past the 2 s attempt time limit" in slept[0]["detail"]
    assert result.summary["estimators"]["oracle"]["attempts"] >= 1


def test_one_attempt_s_limit_bounds_the_attempt_not_each_of_its_phases():
    """Every detection a slow estimator (1.5 s an estimate) puts out of reach is planned for in turn
    (pass-over): five detections need 7.5 s of estimates, each phase under the 4 s limit. The attempt's
    estimates and plans share the limit, so it ends near 4 s with detections left unplanned."""
    from broken_estimators import SlowAndUnreachable

    from binpick.tasks.cell import PickCell, scene_seed
    from binpick.tasks.settings import PickSettings

    settings = PickSettings(objects=5, segmenter="gt", push=False, attempt_timeout=4.0)
    cell = PickCell()
    try:
        cell.reset(settings, scene_seed(4), SlowAndUnreachable(), cell.segmenter("gt"))
        assert len(cell.detections) == 5
        report = cell.act(0).report
    finally:
        cell.close()
    timeouts = [report.detail] + [
        left["detail"] for left in report.passed_over if left["reason"] == "timeout"
    ]
    assert any("the 4 s attempt time limit" in detail for detail in timeouts), timeouts
    assert len(report.passed_over) < 4  # not every detection was planned for
    assert report.wall_time < 7.5  # the five estimates alone take 7.5 s


def test_a_worker_stuck_beyond_the_limit_is_killed_and_replaced(tmp_path):
    config = CampaignConfig.of(
        estimators=("broken_estimators:HangsIgnoringSignals", "oracle"),
        episodes=2,
        objects=1,
        max_attempts=1,
        attempt_timeout=1,
        overlay_episodes=0,
    )
    result = run_campaign(config, tmp_path, workers=2, progress=False)
    rows = read_rows(tmp_path / "episodes.jsonl")
    hung = [r for r in rows if r["estimator"] == "broken_estimators:HangsIgnoringSignals"]
    assert len(hung) == 2 and all(r["reason"] == "episode_error" for r in hung)
    assert "stuck in 'estimate'" in hung[0]["detail"] and "killed and replaced" in hung[0]["detail"]
    assert result.summary["estimators"]["oracle"]["episodes"] == 2


def test_the_environment_keeps_its_attempt_timeout_for_a_hung_segmenter():
    env = gym.make(
        "binpick/BinPick-v0",
        estimator="oracle",
        num_objects=1,
        segmenter="broken_segmenters:Sleeps",
        attempt_timeout=1,
    )
    start = time.time()
    with pytest.raises(AttemptTimeout, match="segment ran past the 1 s attempt time limit"):
        env.reset(seed=0)
    assert time.time() - start < 60
    env.close()


def test_hung_segmenters_are_recorded_and_the_campaign_finishes(tmp_path):
    """In Python (the in-process limit) and where no signal reaches (the watchdog kills the worker)."""
    config = CampaignConfig.of(
        estimators=("oracle",), episodes=1, objects=1, max_attempts=1, attempt_timeout=1, overlay_episodes=0,
        segmenter="broken_segmenters:Sleeps",
    )  # fmt: skip
    run_campaign(config, tmp_path / "sleeps", workers=1, progress=False)
    (row,) = read_rows(tmp_path / "sleeps" / "episodes.jsonl")
    assert row["reason"] == "episode_error" and "segment ran past the 1 s attempt time limit" in row["detail"]
    hangs = CampaignConfig.of(
        estimators=("oracle",), episodes=1, objects=1, max_attempts=1, attempt_timeout=1, overlay_episodes=0,
        segmenter="broken_segmenters:HangsInPrepare",
    )  # fmt: skip
    run_campaign(hangs, tmp_path / "hangs", workers=1, progress=False)
    (row,) = read_rows(tmp_path / "hangs" / "episodes.jsonl")
    assert row["reason"] == "episode_error" and "stuck in 'templates'" in row["detail"], row


def test_assert_pick_rate_passes_its_attempt_timeout_on():
    from binpick.tasks.testing import assert_pick_rate

    with pytest.raises(AssertionError, match="timeout 1"):
        assert_pick_rate("broken_estimators:Sleeps", min_rate=0.5, episodes=1, objects=1, attempt_timeout=1)


def test_workers_die_with_a_killed_campaign(tmp_path):
    process = _binpick(
        "eval",
        "--estimators",
        "oracle",
        "--episodes",
        "8",
        "--objects",
        "3",
        "--workers",
        "2",
        "--no-progress",
        "--out",
        str(tmp_path / "run"),
    )
    _wait_for(lambda: len(_children(process.pid)) >= 2, 120, "the campaign's workers to start")
    workers = _children(process.pid)
    process.kill()
    process.wait()
    _wait_for(lambda: not any(_alive(pid) for pid in workers), 15, "the workers to die with their parent")


def test_a_second_writer_is_refused_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    args = ["eval", "--estimators", "oracle", "--episodes", "3", "--objects", "2", "--workers", "1"]
    first = _binpick(*args, "--no-progress", "--out", str(out))
    _wait_for(lambda: (out / ".lock").exists() and (out / ".lock").read_text().strip(), 60, "the lock")
    second = _binpick(*args, "--no-progress", "--out", str(out))
    _, error = second.communicate(timeout=120)
    assert second.returncode == 2
    assert f"{out} is being written by another campaign (pid {first.pid})" in error
    first.communicate(timeout=600)
    assert first.returncode == 0
    rows = read_rows(out / "episodes.jsonl")
    keys = [(r["estimator"], r["episode"], r["attempt"]) for r in rows]
    assert len(keys) == len(set(keys)) and {r["episode"] for r in rows} == {0, 1, 2}


def test_a_log_without_its_config_is_never_emptied_and_a_resume_keeps_the_config(tmp_path):
    out = tmp_path / "run"
    config = CampaignConfig.of(estimators=("oracle",), episodes=1, objects=1, overlay_episodes=0)
    run_campaign(config, out, workers=0, progress=False)
    log = (out / "episodes.jsonl").read_bytes()
    written = (out / "config.json").stat()
    run_campaign(config, out, workers=0, resume=True, progress=False)  # nothing left to run
    assert (out / "config.json").stat().st_mtime_ns == written.st_mtime_ns
    assert (out / "episodes.jsonl").read_bytes() == log
    (out / "config.json").unlink()  # lost, e.g. by hand
    with pytest.raises(CampaignError, match="already holds a campaign's episodes; pass --resume"):
        run_campaign(config, out, workers=0, progress=False)
    assert (out / "episodes.jsonl").read_bytes() == log
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_campaign_cleanly_and_resume_finishes_it(tmp_path, stop):
    out = tmp_path / "run"
    args = ["eval", "--estimators", "oracle", "--episodes", "10", "--objects", "2", "--workers", "2"]
    process = _binpick(*args, "--no-progress", "--out", str(out))
    _wait_for(lambda: len(read_rows(out / "episodes.jsonl")) > 0, 300, "the first finished episode")
    workers = _children(process.pid)
    process.send_signal(stop)
    started = time.time()
    output, _ = process.communicate(timeout=60)
    assert time.time() - started < 15
    assert process.returncode == 128 + stop
    assert "continue with --resume" in output and "--resume" in output.splitlines()[-1]
    _wait_for(lambda: not any(_alive(pid) for pid in workers), 15, "the workers to stop")
    kept = read_rows(out / "episodes.jsonl")
    assert all(
        len([r for r in kept if r["episode"] == e]) == r["attempts_in_episode"]
        for e in {r["episode"] for r in kept}
        for r in kept
        if r["episode"] == e
    )
    resumed = _binpick(*args, "--no-progress", "--out", str(out), "--resume")
    resumed.communicate(timeout=900)
    assert resumed.returncode == 0
    assert {r["episode"] for r in read_rows(out / "episodes.jsonl")} == set(range(10))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--estimators", "matchuu"], "unknown estimator 'matchuu'"),
        (["--estimators", "oracle", "--objects", "50"], "objects must be 1 to 30"),
        (["--estimators", "oracle", "--objects", "0"], "objects must be 1 to 30"),
        (["--estimators", "broken_estimators:cannot_be_built"], "cannot be built: ImportError"),
        (["--estimators", "oracle?rotation_deg"], "must look like key=value"),
    ],
)
def test_bad_settings_fail_at_the_door(tmp_path, extra, message):
    out = tmp_path / "run"
    process = _binpick("eval", *extra, "--episodes", "1", "--out", str(out))
    _, error = process.communicate(timeout=120)
    assert process.returncode == 2 and message in error
    assert "Traceback" not in error and not out.exists()


def test_other_commands_and_the_environments_fail_at_the_door(tmp_path):
    process = _binpick(
        "estimate", "--estimator", "matchuu", "--dataset", str(tmp_path), "--out", str(tmp_path / "x.csv")
    )
    _, error = process.communicate(timeout=120)
    assert process.returncode == 2 and "unknown estimator 'matchuu'" in error and "Traceback" not in error
    with pytest.raises(ValueError, match="unknown estimator 'matchuu'"):
        gym.make("binpick/BinPick-v0", estimator="matchuu")
    with pytest.raises(SettingsError, match="objects must be 1 to 30"):
        gym.make("binpick/BinPick-v0", num_objects=50)
    with pytest.raises(SettingsError, match="attempt_timeout"):
        CampaignConfig.of(estimators=("oracle",), attempt_timeout=-1)


def test_time_limits_hold_with_the_ray_backend(tmp_path):
    pytest.importorskip("ray", minversion="2.9")  # a real Ray: a stray ray/ folder imports too
    config = CampaignConfig.of(
        estimators=("broken_estimators:Sleeps", "broken_estimators:HangsIgnoringSignals", "oracle"),
        episodes=1,
        objects=1,
        max_attempts=1,
        attempt_timeout=2,
        overlay_episodes=0,
    )
    result = run_campaign(config, tmp_path, workers=2, backend="ray", progress=False)
    rows = {r["estimator"]: r for r in read_rows(tmp_path / "episodes.jsonl")}
    # Ray runs tasks off the main thread, where no in-process timer can be kept: the watchdog ends both
    slept = rows["broken_estimators:Sleeps"]
    assert slept["reason"] == "timeout" or "stuck in 'estimate'" in slept["detail"]
    hung = rows["broken_estimators:HangsIgnoringSignals"]
    assert hung["reason"] == "episode_error" and "stuck in 'estimate'" in hung["detail"]
    assert result.summary["estimators"]["oracle"]["attempts"] == 1
