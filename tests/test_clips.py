"""A clip of every failed attempt of the overlay episodes, linked from the report, and `binpick replay`:
recording reads the simulation only, so the rows are the same with clips or without, and a replay of an
attempt from its seed is the stored attempt."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from binpick.tasks.campaign import CampaignConfig, run_campaign
from binpick.tasks.campaign.episode import seeded_fields

NOISY = "oracle-noisy?rotation_deg=40&translation_mm=20"  # misses some parts: failures to clip


def _rows(folder):
    rows = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
    return [seeded_fields(r, ("clip", "overlay")) for r in rows]


SETTINGS = {"objects": 3, "segmenter": "gt", "max_attempts": 6}  # room for failures to clip
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.fixture(scope="module")
def clip_run(tmp_path_factory):
    """One campaign with clips: its run folder and report."""
    folder = tmp_path_factory.mktemp("clip-run") / "clips"
    config = CampaignConfig.of(estimators=(NOISY,), episodes=1, overlay_episodes=1, **SETTINGS)
    return folder, run_campaign(config, folder, workers=1, progress=False).report


def test_failed_attempts_get_clips_that_change_no_row_and_replay_the_same(clip_run, tmp_path):
    from PIL import Image

    from binpick.tasks.campaign.replay import replay

    folder, report_path = clip_run
    without = CampaignConfig.of(estimators=(NOISY,), episodes=1, overlay_episodes=0, **SETTINGS)
    run_campaign(without, tmp_path / "plain", workers=1, progress=False)
    assert _rows(folder) == _rows(tmp_path / "plain")
    rows = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
    failed = [r for r in rows if not r["is_success"] and r["reason"] != "pushed"]
    moved = [r for r in failed if r.get("grasp_outcome")]  # the arm moved: a refusal has nothing to show
    assert moved, [r["reason"] for r in rows]
    assert all("clip" in r for r in moved) and all(r in failed for r in rows if "clip" in r)
    report = report_path.read_text()
    for row in moved:
        clip = Image.open(folder / row["clip"])
        assert clip.n_frames >= 10 and clip.size == (640, 240)
        assert row["clip"] in report
    path, replayed, stored = replay(folder, episode=0, attempt=1)
    assert path.exists() and path.parent.name == "replays"
    ignored = ("clip", "overlay", "attempts_in_episode", "set_aside")
    assert seeded_fields(replayed, ignored) == seeded_fields(stored, ignored)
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


@pytest.mark.skipif(
    BROWSER is None and (not os.environ.get("CI") or os.environ.get("BINPICK_NO_BROWSER")),
    reason="no headless browser here (CI installs chromium; apt-get install chromium)",
)
def test_the_report_shows_its_tables_plots_and_clips_in_a_real_browser(clip_run, tmp_path):
    """A headless Chromium's screenshot of report.html holds the plots and a clip as drawn (found by
    template matching at 1:1 scale) and the tables' text above them."""
    import cv2
    from PIL import Image

    assert BROWSER is not None, "CI must have a headless browser: apt-get install chromium"
    folder, report = clip_run
    shot = tmp_path / "report.png"
    subprocess.run(
        [
            BROWSER,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            "--window-size=1400,3200",
            f"--screenshot={shot}",
            report.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    page = cv2.imread(str(shot))
    assert page is not None and page.std() > 20

    def found(image: np.ndarray) -> tuple[float, int]:
        scores = cv2.matchTemplate(page, image, cv2.TM_CCOEFF_NORMED)
        _, best, _, (_, top) = cv2.minMaxLoc(scores)
        return best, top

    plot_score, plot_top = found(cv2.imread(str(folder / "success_vs_pose_error.png")))
    assert plot_score > 0.95, plot_score
    clip_row = next(
        json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines() if "clip" in line
    )
    frame = cv2.cvtColor(np.asarray(Image.open(folder / clip_row["clip"]).convert("RGB")), cv2.COLOR_RGB2BGR)
    clip_score, clip_top = found(frame[30:, :])  # below the caption
    assert clip_score > 0.6 and clip_top > plot_top, clip_score
    table = page[150:plot_top, :]  # the header and the tables above the first plot
    assert np.count_nonzero(table.min(axis=2) < 100) > 5000  # dark text drawn there
