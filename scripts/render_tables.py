"""Render the results tables of the README and the docs from the stored results files, never by hand.

Each table sits between `<!-- table: NAME -->` and `<!-- /table -->` in README.md or a page of docs/;
NAME is a results file in scripts/results/ (without .json); its renderer is the one named by NAME up to
its first '-' (`segmenter_score-tote` is rendered by `segmenter_score`). `--check` exits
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
        f"{s['max_attempts']} pick attempts a bin (and as many pushes and stirs), dead ends stirred (`--stir`).",
        "",
        "| bin | gripper | success | attempts | clearance | longest failure run | pushes | set aside "
        "| tools used | picks/h sim. | failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    latest = record["provenance"].get("commit")
    earlier = 0
    for case, f in record["bins"].items():
        contents, bin_name, gripper = case.split("-", 2)
        what = "20 example parts" if contents == "parts" else f"20 x `{contents}`"
        if f.get("provenance", {}).get("commit") != latest:  # kept from an earlier run (`--only`)
            what, earlier = what + " *", earlier + 1
        tools = ", ".join(f"{k} {v}" for k, v in f.get("tools", {}).items()) or "-"
        per_hour = f.get("picks_per_hour_simulated")
        rows.append(
            f"| {what}, {bin_name} | `{gripper}` | {_pct(f['success_rate'])} | {f['attempts']} | "
            f"{_pct(f['clearance_rate'])} | {f['longest_failure_run']} | {f['pushes']} | {f['set_aside']} | "
            f"{tools} | {'-' if per_hour is None else f'{per_hour:.0f}'} | {_reasons(f['reasons'])} |"
        )
    if earlier:
        rows += [
            "",
            "\\* Measured by an earlier run of the benchmark, at the code before the other rows' (kept by "
            "`--only`; each row's provenance is in the results file).",
        ]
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


def bench(record: dict) -> str:
    """`binpick bench`'s one run: build + settle, capture, every estimator on the same targets, picks."""
    from binpick.tasks.bench import table

    s = record["settings"]
    return (
        f"`binpick bench --scenes {s['scenes']} --objects {s['objects']} --seed {s['seed']}` (the "
        f"`{s['planner']}` planner, the `{s['segmenter']}` segmenter for the picks).\n\n{table(record)}\n"
    )


def segmenter_score(record: dict) -> str:
    """`binpick segmenter score --json`: each segmenter's AP50, IoU, recall, identification and time."""
    scores = record["segmenters"]
    b = next(iter(scores.values()))["bins"]
    what = f"the parts of `{b['catalogue']}`" if b.get("catalogue") else f"{b['split']}-split objects"
    rows = [
        f"`binpick segmenter score` on {_machine(record)}: {b['scenes']} {b['bin']} bins of {b['objects']} "
        f"{what} (seeds {b['seed']}-{b['seed'] + b['scenes'] - 1}), "
        f"{next(iter(scores.values()))['instances']} instances at least 10 % visible, masks scored at "
        "camera resolution.",
        "",
        "| segmenter | AP50 | mean IoU (matched) | recall at 0.5 | identification | median s / frame | p90 |",
        "|---|---|---|---|---|---|---|",
    ]
    for spec, r in scores.items():
        label = f"`{spec}`" + (" (ground truth)" if r["uses_ground_truth"] else "")
        rows.append(
            f"| {label} | {r['ap50']:.3f} | {r['mean_iou']:.3f} | {r['recall']:.3f} | "
            f"{_pct(r['identification'])} | {r['median_frame_s']:.3f} | {r['p90_frame_s']:.3f} |"
        )
    return "\n".join(rows) + "\n"


def bench_faults(record: dict) -> str:
    """`scripts/bench_faults.py`: each injected fault, how its rows were recorded; the kill -9 check."""
    faults, kill = record["faults"], record["kill_resume"]
    rows = [
        f"Measured by `scripts/bench_faults.py` on {_machine(record)}: {faults['faults_injected']} faults "
        f"injected, {faults['recorded_with_the_right_reason']} recorded with the right reason; "
        f"{faults['episodes_recorded']} of {faults['episodes_expected']} episodes recorded, the oracle's "
        f"beside them {faults['oracle_successes']} successes.",
        "",
        "| plug-in (`tests/broken_estimators.py`) | rows | recorded as | right reason |",
        "|---|---|---|---|",
    ]
    for name, f in faults["per_fault"].items():
        rows.append(
            f"| `{name.split(':')[-1]}` | {f['rows']} | `{f['expected']}` | {f['right_reason']} / {f['rows']} |"
        )
    rows += [
        "",
        f"`kill -9` mid-run: {kill['rows_before_resume']} rows kept, resumed to {kill['rows_after_resume']} "
        f"(an uninterrupted run: {kill['rows_clean']}); rows lost {kill['rows_lost']}, duplicated "
        f"{kill['rows_duplicated']}; workers left alive {kill['workers_left_after_kill_9']}; the resumed "
        "summary equals the uninterrupted one (timing and provenance aside): "
        f"{'yes' if kill['resumed_summary_equals_clean'] else 'no'}.",
    ]
    return "\n".join(rows) + "\n"


def bench_hostile(record: dict) -> str:
    """`scripts/bench_hostile.py`: hostile inputs by kind, each refused as it should be."""
    kinds: dict[str, list[dict]] = {}
    for case in record["cases"]:
        kinds.setdefault(case["kind"], []).append(case)
    rows = [
        f"Measured by `scripts/bench_hostile.py` on {_machine(record)}: every case must exit 2 with a "
        "one-line reason naming the input, no traceback, no code run and nothing written outside the "
        f"folder it was given; the peak memory of a command was {record['peak_mb']:.0f} MB.",
        "",
        "| input | cases | as expected |",
        "|---|---|---|",
    ]
    for kind, cases in kinds.items():
        ok = sum(all(c["checks"].values()) for c in cases)
        rows.append(f"| {kind} | {len(cases)} | {ok} / {len(cases)} |")
    return "\n".join(rows) + "\n"


def bench_hypotheses(record: dict) -> str:
    """`scripts/bench_hypotheses.py`: per estimator, how often a hypothesis comes near the truth before
    verification, pooled over the exports in the file."""
    pooled: dict[str, dict[str, float]] = {}
    exports = record["exports"]
    for export in exports.values():
        for name, f in export["figures"].items():
            p = pooled.setdefault(
                name, {"targets": 0, "hit01": 0.0, "hit02": 0.0, "hyp": 0.0, "fine": 0.0, "fine_n": 0}
            )
            n = f["targets"]
            p["targets"] += n
            p["hit01"] += f["hit_0.1d"] * n
            p["hit02"] += f["hit_0.2d"] * n
            p["hyp"] += f["hypotheses_mean"] * n
            if f["fine_precision_0.05d"] is not None:
                p["fine"] += f["fine_precision_0.05d"] * n
                p["fine_n"] += n
    first = next(iter(exports.values()))
    rows = [
        f"Measured by `scripts/bench_hypotheses.py` on {_machine(first)}, the exports "
        + ", ".join(f"`{name}`" for name in exports)
        + " pooled; before verification.",
        "",
        "| estimator | targets | a hypothesis within 0.1 d | within 0.2 d | hypotheses a target "
        "| fine-match precision (0.05 d) |",
        "|---|---|---|---|---|---|",
    ]
    for name, p in pooled.items():
        n = p["targets"]
        fine = "-" if not p["fine_n"] else f"{p['fine'] / p['fine_n']:.3f}"
        rows.append(
            f"| `{name}` | {n} | {p['hit01'] / n:.3f} | {p['hit02'] / n:.3f} | {p['hyp'] / n:.1f} | {fine} |"
        )
    return "\n".join(rows) + "\n"


def bench_estimators_pooled(record: dict) -> str:
    """`scripts/bench_estimators.py --exports ...`: AR per export and pooled; an estimator measured
    with several `seed=K` options is one row, its mean with the seeds' range."""
    s, exports, pooled = record["settings"], record["exports"], record["pooled"]
    groups: dict[str, list[str]] = {}
    for spec in pooled:
        base = re.sub(r"[?&]seed=\d+", "", spec)
        groups.setdefault(base, []).append(spec)
    names = list(exports)
    rows = [
        f"Measured by `scripts/bench_estimators.py --exports {s['exports']}` on {_machine(record)}, targets "
        f"in their `{s['segmenter']}` masks: AR per export (targets) and pooled; ADD(-S) within 0.1 d and "
        "the median time a target, pooled. Several seeds: their mean, their range in brackets.",
        "",
        "| estimator | "
        + " | ".join(f"{n} ({next(iter(exports[n].values()))['targets']})" for n in names)
        + " | pooled AR | ADD(-S)-0.1d | median s |",
        "|---|" + "---|" * (len(names) + 3),
    ]

    def spread(values: list[float]) -> str:
        mean = sum(values) / len(values)
        return f"{mean:.3f}" if len(values) == 1 else f"{mean:.3f} [{min(values):.3f}-{max(values):.3f}]"

    for base, specs in groups.items():
        cells = [spread([exports[n][spec]["ar"] for spec in specs]) for n in names]
        times = [t for spec in specs for t in pooled[spec]["median_time_range"]]
        label = f"`{base}`" + (f" ({len(specs)} seeds)" if len(specs) > 1 else "")
        rows.append(
            f"| {label} | " + " | ".join(cells) + f" | **{spread([pooled[x]['ar'] for x in specs])}** | "
            f"{spread([pooled[x]['add_01d'] for x in specs])} | {min(times):.2f}-{max(times):.2f} |"
        )
    return "\n".join(rows) + "\n"


def bench_isa(record: dict) -> str:
    """`scripts/bench_isa.py`: an older CPU imitated one library at a time, the first stage that moves,
    how many rows did; then binpick's pins."""
    s = record["settings"]
    rows = [
        f"Measured by `scripts/bench_isa.py` on {_machine(record)}: {s['episodes']} seeded bins of 3 test "
        f"objects for each of {s['estimators'].replace(',', ', ')} (seed {s['seed']}), in one process, "
        "every stage's output taped in order; each run against the native one (binpick's pins off) unless "
        "it says otherwise. The wall time is the taped run's (native, then this one).",
        "",
        "| run | first output that differs | its largest difference | rows identical | outcomes identical "
        "| wall time |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in record["imitations"].items():
        first = r["first_difference"]
        stage = "none" if first is None else f"{first['stage']} (output {first['index']} of {first['of']})"
        size = "-" if first is None else f"{first['max_abs_difference']:.2g}"
        wall = f"{r['wall_s'][0]:.0f} -> {r['wall_s'][1]:.0f} s"
        rows.append(
            f"| {name} | {stage} | {size} | {r['rows_identical']} / {r['rows']} | "
            f"{'yes' if r['outcomes_identical'] else 'no'} | {wall} |"
        )
    return "\n".join(rows) + "\n"


def bench_isa_cost(record: dict) -> str:
    """`scripts/bench_isa.py --cost`: `binpick bench` at each level of binpick's pins, the levels in turn
    (several rounds: each figure's best, the least disturbed by whatever else ran)."""
    levels = record["levels"]
    names = list(levels)
    first = levels[names[0]][0]

    def medians(r: dict) -> dict[str, float]:
        out = {
            "scene build + settle": r["sim"]["build_and_settle"]["median_s"],
            "capture (render RGB-D)": r["sim"]["capture"]["median_s"],
        }
        out |= {f"`{k}` a target": e["latency"]["median_s"] for k, e in r["estimators"].items()}
        out["pick attempt, oracle in the loop"] = r["pick"]["attempt"]["median_s"]
        out["segment + identify a frame"] = r["pick"]["segmenter_frame"]["median_s"]
        return out

    def best(runs: list[dict]) -> dict[str, float]:
        figures = [medians(r) for r in runs]
        return {what: min(f[what] for f in figures) for what in figures[0]}

    table = {name: best(levels[name]) for name in names}
    rows = [
        f"Measured by `scripts/bench_isa.py --cost` on {_machine(record)}: `binpick bench` "
        f"({first['settings']['scenes']} scenes x {first['settings']['objects']} objects, seed "
        f"{first['settings']['seed']}) with each level's pins, the levels in turn, {record['repeats']} "
        f"rounds; each median's best round, and each level's against `{names[0]}`.",
        "",
        "| median | " + " | ".join(f"`{n}`" for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for what, base in table[names[0]].items():
        if base < 1e-3:  # the oracle: no time to compare
            continue
        cells = [f"{base:.3f} s"]
        for n in names[1:]:
            value = table[n][what]
            cells.append(f"{value:.3f} s ({value / base:.2f}x)")
        rows.append(f"| {what} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


RENDERERS: dict[str, Callable[[dict], str]] = {
    "bench_isa_cost": bench_isa_cost,
    "bench_isa": bench_isa,
    "bench_estimators_pooled": bench_estimators_pooled,
    "bench": bench,
    "segmenter_score": segmenter_score,
    "bench_faults": bench_faults,
    "bench_hostile": bench_hostile,
    "bench_hypotheses": bench_hypotheses,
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
        kind = name.split("-")[0]  # several files of one kind: segmenter_score-tote.json
        if kind not in RENDERERS:
            raise SystemExit(f"table '{name}': no renderer (known: {sorted(RENDERERS)})")
        body = RENDERERS[kind](json.loads((RESULTS / f"{name}.json").read_text()))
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
