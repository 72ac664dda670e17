"""`binpick demo` starts afresh in its own folder and deletes nothing it did not write."""

from __future__ import annotations

import subprocess
import sys

import pytest

from binpick.tasks.campaign.lock import RunLock
from binpick.tasks.demo import DEMO_MARKER, clear_previous_demo
from binpick.tasks.errors import CampaignError


def test_an_earlier_demo_folder_is_emptied(tmp_path):
    out = tmp_path / "demo"
    (out / "episode0_scene").mkdir(parents=True)
    (out / DEMO_MARKER).write_text("demo\n")
    (out / "config.json").write_text("{}")
    clear_previous_demo(out)
    assert [p.name for p in out.iterdir()] == [".lock"]


def test_a_folder_the_demo_did_not_write_is_left_alone(tmp_path):
    out = tmp_path / "eval_run"
    out.mkdir()
    (out / "config.json").write_text("{}")
    (out / "episodes.jsonl").write_text("{}\n")
    with pytest.raises(CampaignError, match="did not write"):
        clear_previous_demo(out)
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "episodes.jsonl"]
    result = subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", "demo", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2 and "did not write" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "episodes.jsonl"]


def test_a_demo_folder_being_written_is_not_emptied(tmp_path):
    out = tmp_path / "demo"
    out.mkdir()
    (out / DEMO_MARKER).write_text("demo\n")
    (out / "episodes.jsonl").write_text("{}\n")
    with RunLock(out), pytest.raises(CampaignError, match="being written by another campaign"):
        clear_previous_demo(out)
    assert (out / "episodes.jsonl").exists()
