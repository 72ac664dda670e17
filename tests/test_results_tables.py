"""The results tables of the README and the docs are the stored results files' (scripts/render_tables.py),\nnot typed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_tables_match_their_results_files():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "render_tables.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr


def test_a_table_that_drifted_from_its_file_is_named(tmp_path):
    readme = (ROOT / "docs" / "parts.md").read_text()
    body = readme.index("\n", readme.index("<!-- table: bench_parts -->")) + 1
    drifted = readme[:body] + "| a hand-typed row |\n" + readme[body:]
    path = tmp_path / "parts.md"
    path.write_text(drifted)
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "render_tables.py"), "--check", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 1 and "bench_parts" in result.stderr
