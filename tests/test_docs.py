"""The README stays a user's five-minute read and the docs site's pages are all reachable; `make docs`
(CI) builds the site strictly, so a broken link or reference fails there."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# A commit hash: 7 to 40 hex digits with at least one digit and one letter (so "deadbeef" words and
# plain numbers do not count).
COMMIT = re.compile(r"\b(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")


def _nav_pages(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    if isinstance(node, list):
        return [page for item in node for page in _nav_pages(item)]
    if isinstance(node, dict):
        return [page for value in node.values() for page in _nav_pages(value)]
    return []


def test_the_readme_is_short_and_names_no_commit():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    assert not COMMIT.findall(readme), COMMIT.findall(readme)


def test_no_docs_page_nor_the_changelog_names_a_commit():
    """The pages say what is true now; history is the changelog's, in words, not commit hashes."""
    for path in [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "CHANGELOG.md"]:
        assert not COMMIT.findall(path.read_text()), (path.name, COMMIT.findall(path.read_text())[:5])


def test_the_commit_pattern_finds_a_hash_and_nothing_else():
    assert COMMIT.findall("measured at 3e33cd1, then at 0060e7b5453e") == ["3e33cd1", "0060e7b5453e"]
    assert not COMMIT.findall("1234567 deadbeef a6 3e33cd")


def test_every_docs_page_is_in_the_navigation_and_every_entry_exists():
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    nav = set(_nav_pages(config["nav"]))
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert nav == pages


def test_the_readme_links_to_docs_pages_that_exist():
    readme = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)#]+)\)", readme)
    local = [link for link in links if not link.startswith("http")]
    assert local, "the README links into the docs"
    for link in local:
        assert (ROOT / link).exists(), link


def test_the_command_line_reference_is_generated_from_the_parsers():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "cli_reference", ROOT / "docs" / "hooks" / "cli_reference.py"
    )
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    page = (ROOT / "docs" / "reference" / "cli.md").read_text()
    rendered = hook.on_page_markdown(page, None, None, None)
    assert hook.MARKER not in rendered
    for command in ("binpick eval", "binpick demo", "binpick compare", "binpick segmenter score"):
        assert f"## `{command}`" in rendered or f"### `{command}`" in rendered, command
    assert "--attempt-timeout" in rendered  # a flag generated from PickSettings
