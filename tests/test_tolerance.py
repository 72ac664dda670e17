"""`binpick tolerance`: the sweep's levels, the tolerated error, and a small run end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from binpick.tasks.tolerance import Level, levels, tolerated

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = str(ROOT / "objects" / "examples" / "parts" / "catalogue.toml")


def test_levels_pair_up_and_each_axis_starts_at_zero():
    sweep = levels(("rotation", "translation", "both"), (0.0, 10.0), (0.0, 5.0))
    assert [(lv.axis, lv.rotation_deg, lv.translation_mm) for lv in sweep] == [
        ("rotation", 0.0, 0.0),
        ("rotation", 10.0, 0.0),
        ("translation", 0.0, 0.0),
        ("translation", 0.0, 5.0),
        ("both", 0.0, 0.0),
        ("both", 10.0, 5.0),
    ]
    assert sweep[1].spec == "oracle-noisy?rotation_deg=10&translation_mm=0"


def test_the_tolerated_error_is_the_last_level_before_success_drops():
    def figures(rate: float) -> dict:
        return {"success_rate": rate, "success_ci95": [rate - 0.1, min(1.0, rate + 0.1)], "attempts": 20}

    rates = [
        (Level("rotation", r, 0.0), figures(s)) for r, s in ((0, 1.0), (5, 0.95), (10, 0.85), (20, 0.95))
    ]
    answer = tolerated(rates, 0.9)
    assert answer["label"] == "5 deg" and not answer["last_level"]  # 20 deg at 95 % does not count: 10 failed
    assert tolerated(rates[:2], 0.9)["last_level"]
    assert tolerated([(Level("rotation", 0, 0), figures(0.8))], 0.9)["level"] is None


def test_a_small_sweep_end_to_end(tmp_path):
    out = tmp_path / "tol"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "binpick.tasks.cli",
            "tolerance",
            "--catalogue",
            EXAMPLE,
            "--parts",
            "pin",
            "--objects",
            "1",
            "--episodes",
            "1",
            "--rotation-deg",
            "0,30",
            "--translation-mm",
            "0,15",
            "--axes",
            "rotation",
            "--workers",
            "1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    answer = json.loads((out / "tolerance.json").read_text())["pin"]["rotation"]
    assert [lv["rotation_deg"] for lv in answer["levels"]] == [0.0, 30.0]
    assert (out / "tolerance.png").stat().st_size > 1000 and "pin" in (out / "report.html").read_text()
    assert "| pin |" in result.stdout


@pytest.mark.parametrize("part", ["../outside", "/tmp/x", ".hidden"])
def test_a_part_name_that_would_leave_the_out_folder_is_refused(tmp_path, part):
    out = tmp_path / "tol"
    result = subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", "tolerance", "--parts", part, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2 and "a part name is letters, digits" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tol"] or not any(tmp_path.iterdir())
