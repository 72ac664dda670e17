"""The results tables of the README and the docs are the stored results files' (scripts/render_tables.py),
not typed."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GENERATED = re.compile(r"<!-- table: [\w-]+ -->\n.*?<!-- /table -->", re.DOTALL)
# The tables that hold no measurement: what a script measures, what a campaign's files are.
DESCRIPTIVE = {"| script | what it measures | target |"}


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


def test_every_table_outside_a_generated_block_is_a_description_not_figures():
    typed = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        lines = GENERATED.sub("", page.read_text()).splitlines()
        for line, below in itertools.pairwise(lines):
            if line.startswith("|") and re.fullmatch(r"\|[-| :]+\|", below) and line not in DESCRIPTIVE:
                typed.append(f"{page.name}: {line}")
    assert typed == [], "tables typed by hand (render them from a results file):\n" + "\n".join(typed)
