"""Render the results tables of the README and the docs from the stored results files, never by hand.

Each table sits between `<!-- table: NAME -->` and `<!-- /table -->` in README.md or a page of docs/;
NAME is a results file in scripts/results/ (without .json) that a renderer below knows. `--check` exits
1 naming the tables that differ from their files (tests/test_results_tables.py runs it), without it
the files are rewritten in place.

Run: .venv/bin/python scripts/render_tables.py [--check] [FILE ...]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "scripts" / "results"
MARKER = re.compile(r"(<!-- table: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table -->)", re.DOTALL)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _reasons(reasons: dict) -> str:
    failed = {k: v for k, v in reasons.items() if k != "success"}
    return ", ".join(f"{k} {v}" for k, v in failed.items()) or "-"


def _machine(record: dict) -> str:
    p = record["provenance"]
    return f"{p.get('cpu', '?')} ({p.get('isa', '?')}, {p.get('cores', '?')} cores)"


def bench_parts(record: dict) -> str:
    """Each example part alone, per tool."""
    rows = [
        f"Measured by `scripts/bench_parts.py` on {_machine(record)}: the oracle and the `gt` masks, "
        f"{record['settings']['copies']} copies a bin, {record['settings']['episodes']} bins a part and tool "
        f"(seed {record['settings']['seed']}), in the {record['settings']['bin']}.",
        "",
        "| part | tool | success | attempts | clearance | longest failure run | failures |",
        "|---|---|---|---|---|---|---|",
    ]
    for part, tools in record["parts"].items():
        for tool, f in tools.items():
            if tool == "best":
                continue
            rows.append(
                f"| `{part}` | {tool} | {_pct(f['success_rate'])} | {f['attempts']} | "
                f"{_pct(f['clearance_rate'])} | {f['longest_failure_run']} | {_reasons(f['reasons'])} |"
            )
    return "\n".join(rows) + "\n"


def bench_dense(record: dict) -> str:
    """Dense bins picked to empty, per bin and gripper."""
    s = record["settings"]
    rows = [
        f"Measured by `scripts/bench_dense.py` on {_machine(record)}: the oracle and the `gt` masks, "
        f"{s['objects']} objects a bin, {s['episodes']} bins a row (seed {s['seed']}), at most "
        f"{s['max_attempts']} attempts a bin.",
        "",
        "| bin | gripper | success | attempts | clearance | longest failure run | pushes | set aside "
        "| tools used | picks/h sim. | failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case, f in record["bins"].items():
        contents, bin_name, gripper = case.split("-", 2)
        what = "20 example parts" if contents == "parts" else f"20 x `{contents}`"
        tools = ", ".join(f"{k} {v}" for k, v in f.get("tools", {}).items()) or "-"
        per_hour = f.get("picks_per_hour_simulated")
        rows.append(
            f"| {what}, {bin_name} | `{gripper}` | {_pct(f['success_rate'])} | {f['attempts']} | "
            f"{_pct(f['clearance_rate'])} | {f['longest_failure_run']} | {f['pushes']} | {f['set_aside']} | "
            f"{tools} | {'-' if per_hour is None else f'{per_hour:.0f}'} | {_reasons(f['reasons'])} |"
        )
    return "\n".join(rows) + "\n"


def demo(summary: dict) -> str:
    """`make demo`'s summary table (its summary.json, copied to scripts/results/demo.json)."""
    from binpick.tasks.campaign.summary import table

    p = summary["provenance"]["first"] if "first" in summary.get("provenance", {}) else summary["provenance"]
    machine = f"{p.get('cpu', '?')} ({p.get('isa', '?')}, {p.get('cores', '?')} cores)"
    return f"`make demo` on {machine}.\n\n{table(summary)}\n"


def headline(record: dict) -> str:
    """The README's headline: each estimator's AR on the held-out test export and its picks in the tray
    with the jaw and in the tote with suction (scripts/bench_headline.py)."""
    s, picks, poses = record["settings"], record["picks"], record.get("poses")
    cells = list(picks)
    estimators = s["estimators"].split(",")
    truth = set().union(*(set(picks[c].get("ground_truth", [])) for c in cells))
    pose_note = ""
    if poses:
        e = poses["settings"]
        pose_note = (
            f" AR: `scripts/bench_estimators.py` on a held-out {e['split']} export ({e['scenes']} scenes x "
            f"{e['objects']} objects, seed {e['seed']}, {e['segmenter']} masks) on {_machine(poses)}."
        )
    rows = [
        f"Picks: `scripts/bench_headline.py` on {_machine(record)}, {s['episodes']} held-out bins of "
        f"{s['objects']} unseen test objects (seed {s['seed']}), each estimator on the same bins, objects "
        f"found by the `{s['segmenter']}` segmenter.{pose_note}",
        "",
        "| estimator | AR (test export) | ADD(-S)-0.1d | "
        + " | ".join(f"{c.replace('-', ' + ')}: grasp success (attempts), clearance" for c in cells)
        + " |",
        "|---|---|---|" + "---|" * len(cells),
    ]
    posed = list((poses or {}).get("estimators", {}))
    for name in estimators + [n for n in posed if n not in estimators]:
        pose = (poses or {}).get("estimators", {}).get(name)
        ar = "-" if pose is None else f"{pose['ar']:.3f}"
        add = "-" if pose is None else _pct(pose["add_01d"])
        label = f"`{name}`" + (" (ground truth)" if name in truth else "")
        row = [label, ar, add]
        for c in cells:
            f = picks[c].get(name)
            row.append(
                "-"
                if f is None
                else f"{_pct(f['success_rate'])} ({f['attempts']}), {_pct(f['clearance_rate'])}"
            )
        rows.append("| " + " | ".join(row) + " |")
    return "\n".join(rows) + "\n"


def bench_cells(record: dict) -> str:
    """Every estimator in every bin x gripper cell on the same held-out bins (scripts/bench_headline.py
    --cells ... --segmenter gt)."""
    s, picks = record["settings"], record["picks"]
    rows = [
        f"Measured by `scripts/bench_headline.py --cells {s['cells']} --segmenter {s['segmenter']}` on "
        f"{_machine(record)}: {s['episodes']} held-out bins of {s['objects']} unseen test objects (seed "
        f"{s['seed']}), the same bins for every row; success per pick attempt (pushes apart), clearance of "
        "the bins, picks per hour of simulated motion.",
        "",
        "| bin | gripper | estimator | success | attempts | clearance | pushes | longest failure run "
        "| picks/h sim. | failures |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, figures in picks.items():
        bin_name, gripper = cell.split("-", 1)
        truth = set(figures.get("ground_truth", []))
        for name in s["estimators"].split(","):
            f = figures[name]
            label = f"`{name}`" + (" (ground truth)" if name in truth else "")
            rows.append(
                f"| {bin_name} | {gripper} | {label} | {_pct(f['success_rate'])} | {f['attempts']} | "
                f"{_pct(f['clearance_rate'])} | {f['pushes']} | {f['longest_failure_run']} | "
                f"{f['picks_per_hour_simulated']:.0f} | {_reasons(f['reasons'])} |"
            )
    return "\n".join(rows) + "\n"


RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench_cells": bench_cells,
    "headline": headline,
    "bench_parts": bench_parts,
    "bench_dense": bench_dense,
    "demo": demo,
}


def render(text: str) -> tuple[str, list[str]]:
    """The text with every marked table rendered from its file, and the names that changed."""
    changed: list[str] = []

    def replace(match: re.Match) -> str:
        name = match.group("name")
        if name not in RENDERERS:
            raise SystemExit(f"table '{name}': no renderer (known: {sorted(RENDERERS)})")
        body = RENDERERS[name](json.loads((RESULTS / f"{name}.json").read_text()))
        if body != match.group("body"):
            changed.append(name)
        return match.group(1) + body + match.group(4)

    return MARKER.sub(replace, text), changed


def documents() -> list[Path]:
    """The files whose tables are rendered: the README and every page of the docs."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--check", action="store_true", help="exit 1 when a table differs from its file")
    parser.add_argument("files", nargs="*", type=Path, help="default: README.md and docs/**/*.md")
    args = parser.parse_args()
    stale = []
    for path in args.files or documents():
        rendered, changed = render(path.read_text())
        if args.check:
            stale += [f"{path}: {name}" for name in changed]
        elif changed:
            path.write_text(rendered)
            print(f"rendered {changed} in {path}")
    if stale:
        print(f"tables out of date with their results files: {stale}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
