"""A clip of every failed attempt of the overlay episodes, linked from the report, and `binpick replay`:
recording reads the simulation only, so the rows are the same with clips or without, and a replay of an
attempt from its seed is the stored attempt."""

from __future__ import annotations

import json

import numpy as np
import pytest

from binpick.tasks.campaign import CampaignConfig, run_campaign
from binpick.tasks.campaign.episode import WALL_CLOCK_FIELDS

NOISY = "oracle-noisy?rotation_deg=40&translation_mm=20"  # misses some parts: failures to clip


def _rows(folder):
    rows = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in {*WALL_CLOCK_FIELDS, "clip", "overlay"}} for r in rows]


def test_failed_attempts_get_clips_that_change_no_row_and_replay_the_same(tmp_path):
    from PIL import Image

    from binpick.tasks.campaign.replay import replay

    settings = {"objects": 3, "segmenter": "gt", "max_attempts": 4}
    with_clips = CampaignConfig.of(estimators=(NOISY,), episodes=1, overlay_episodes=1, **settings)
    without = CampaignConfig.of(estimators=(NOISY,), episodes=1, overlay_episodes=0, **settings)
    run = run_campaign(with_clips, tmp_path / "clips", workers=1, progress=False)
    run_campaign(without, tmp_path / "plain", workers=1, progress=False)
    assert _rows(tmp_path / "clips") == _rows(tmp_path / "plain")
    rows = [json.loads(line) for line in (tmp_path / "clips" / "episodes.jsonl").read_text().splitlines()]
    failed = [r for r in rows if not r["is_success"] and r["reason"] != "pushed"]
    moved = [r for r in failed if r.get("grasp_outcome")]  # the arm moved: a refusal has nothing to show
    assert moved, [r["reason"] for r in rows]
    assert all("clip" in r for r in moved) and all(r in failed for r in rows if "clip" in r)
    report = run.report.read_text()
    for row in moved:
        clip = Image.open(tmp_path / "clips" / row["clip"])
        assert clip.n_frames >= 10 and clip.size == (640, 240)
        assert row["clip"] in report
    path, replayed, stored = replay(tmp_path / "clips", episode=0, attempt=1)
    assert path.exists() and path.parent.name == "replays"
    ignored = {*WALL_CLOCK_FIELDS, "clip", "overlay", "attempts_in_episode", "set_aside"}
    assert {k: v for k, v in replayed.items() if k not in ignored} == {
        k: v for k, v in stored.items() if k not in ignored
    }
    assert np.asarray(Image.open(path).convert("RGB")).std() > 0  # a picture, not a blank


def test_replay_names_what_it_cannot_do(tmp_path):
    from binpick.tasks.campaign.replay import replay
    from binpick.tasks.errors import CampaignError

    config = CampaignConfig.of(estimators=("oracle", "fpfh"), episodes=1, objects=1, segmenter="gt")
    config.write(tmp_path)
    (tmp_path / "episodes.jsonl").write_text("")
    with pytest.raises(CampaignError, match="name the estimator to replay with --estimator"):
        replay(tmp_path, episode=0, attempt=1)
    with pytest.raises(CampaignError, match="episodes 0 to 0, not 3"):
        replay(tmp_path, episode=3, attempt=1, estimator="oracle")
