"""report.html: the summary table, the plots and a sample of overlays on one self-contained page (images
are linked from the run folder)."""

from __future__ import annotations

import html
from pathlib import Path

from binpick.tasks.campaign.atomic import write_text_atomically
from binpick.tasks.campaign.plots import PLOT_FILES
from binpick.tasks.campaign.summary import (
    GROUND_TRUTH_MARK,
    _num,
    _pct,
    bin_words,
    objects_source,
    planner_note,
    provenance_note,
    segmenter_note,
)

REPORT_FILE = "report.html"
MAX_CLIPS = 24
MAX_OVERLAYS = 24

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 4px 8px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
img.plot { max-width: 100%; margin: 0.5em 0; }
.grid { display: flex; flex-wrap: wrap; gap: 8px; }
.grid figure { margin: 0; width: 320px; font-size: 12px; }
.grid img { width: 320px; }
.grid figure.clip, .grid figure.clip img { width: 640px; }
.ok { color: #176f2c; } .fail { color: #a11; }
"""


def _rows_with_file(
    folder: Path, rows_by_estimator: dict[str, list[dict]], key: str
) -> list[tuple[str, dict]]:
    """(estimator, row) of the rows whose `key` names a file that exists in the run folder."""
    return [
        (name, row)
        for name, rows in rows_by_estimator.items()
        for row in rows
        if row.get(key) and (folder / row[key]).exists()
    ]


def write_report(folder: Path, summary: dict, rows_by_estimator: dict[str, list[dict]]) -> Path:
    c = summary["config"]
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>binpick campaign</title><style>{_STYLE}</style>"
        "</head><body>",
        "<h1>binpick campaign</h1>",
        f"<p>{c['episodes']} episodes per estimator, seed {c['seed']}, {c['objects']} objects per "
        f"<b>{html.escape(bin_words(c))}</b> from <b>{html.escape(objects_source(c))}</b>; every estimator "
        "saw the same bins. Rows: "
        "<a href='episodes.jsonl'>episodes.jsonl</a>, figures: <a href='summary.json'>summary.json</a>.</p>",
        f"<p><b>{html.escape(planner_note(summary))}</b></p>",
        f"<p><b>{html.escape(segmenter_note(summary))}</b></p>",
        f"<p class='provenance'>{html.escape(provenance_note(summary))}</p>",
        "<table><tr><th>estimator</th><th>grasp success</th><th>95 % CI</th><th>attempts</th><th>AR</th>"
        "<th>ADD(-S)-0.1d</th><th>median rot err (declared / shape symmetries)</th><th>median trans err</th>"
        "<th>median latency</th>"
        "<th>p90 latency</th><th>failure reasons</th></tr>",
    ]
    for name, s in summary["estimators"].items():
        mark = GROUND_TRUTH_MARK if s.get("uses_ground_truth") else ""
        # Escape each reason, then join with non-breaking spaces (escaping the joined text showed "&nbsp;").
        reasons = (
            ", ".join(f"{html.escape(k)}&nbsp;{v}" for k, v in s["reasons"].items() if k != "success") or "-"
        )
        parts.append(
            f"<tr><td><code>{html.escape(name)}</code>{mark}</td>"
            f"<td>{_pct(s['success_rate'])}</td>"
            f"<td>{_pct(s['success_ci95'][0])} - {_pct(s['success_ci95'][1])}</td><td>{s['attempts']}</td>"
            f"<td>{s['ar']:.3f}</td><td>{_pct(s['add_01d'])}</td>"
            f"<td>{_num(s['median_rotation_deg'])} / {_num(s.get('median_rotation_geometric_deg'))} deg</td>"
            f"<td>{_num(s['median_translation_mm'])} mm</td><td>{_num(s['timing']['median_latency_s'], 2)} s</td>"
            f"<td>{_num(s['timing']['p90_latency_s'], 2)} s</td><td>{reasons}</td></tr>"
        )
    parts.append("</table>")
    if summary.get("comparisons"):
        parts.append(
            "<p>Paired comparisons of grasp success over the same bins (95 % bootstrap interval):</p><ul>"
        )
        parts += [f"<li>{html.escape(c['sentence'])}</li>" for c in summary["comparisons"]]
        parts.append("</ul>")
    parts.append(
        "<table><tr><th>estimator</th><th>clearance</th><th>attempts / removed object (pushes)</th>"
        "<th>passed over</th><th>success per executed grasp</th><th>longest failure run</th><th>picks / h (simulated motion)</th>"
        "<th>picks / h (wall, perception included)</th><th>identification</th></tr>"
    )
    for name, s in summary["estimators"].items():
        f = s.get("bin_picking", {})
        mark = GROUND_TRUTH_MARK if s.get("uses_ground_truth") else ""
        parts.append(
            f"<tr><td><code>{html.escape(name)}</code>{mark}</td><td>{_pct(f.get('clearance_rate'))}</td>"
            f"<td>{_num(f.get('attempts_per_removed_object'), 2)} ({f.get('pushes', 0)})</td>"
            f"<td>{s.get('passed_over', 0)}</td>"
            f"<td>{_pct(f.get('success_per_executed_grasp'))} ({f.get('executed_grasps', 0)})</td>"
            f"<td>{f.get('longest_failure_run', '-')}</td><td>{_num(f.get('picks_per_hour_simulated'), 0)}</td>"
            f"<td>{_num(s['timing'].get('picks_per_hour_wall'), 0)}</td><td>{_pct(s.get('identification_rate'))}</td></tr>"
        )
    parts.append("</table>")
    for plot in PLOT_FILES:
        if (folder / plot).exists():
            parts.append(f"<img class='plot' src='{plot}' alt='{plot}'>")
    overlays = _rows_with_file(folder, rows_by_estimator, "overlay")[:MAX_OVERLAYS]
    if overlays:
        parts.append("<h2>Estimated (magenta) vs. true (green) poses</h2><div class='grid'>")
        for name, row in overlays:
            errors = row.get("pose_errors") or {}
            error_text = (
                f"{errors['rotation_deg']:.1f} deg, {errors['translation_mm']:.1f} mm"
                if errors
                else "no estimate"
            )
            css = "ok" if row.get("is_success") else "fail"
            parts.append(
                f"<figure><img src='{html.escape(row['overlay'])}'><figcaption><code>{html.escape(name)}</code> "
                f"episode {row['episode']} attempt {row['attempt']}: {html.escape(str(row.get('object', '?')))}, "
                f"{error_text}, <span class='{css}'>{html.escape(row['reason'])}</span>"
                + (f" (<a href='{html.escape(row['clip'])}'>clip</a>)" if row.get("clip") else "")
                + "</figcaption></figure>"
            )
        parts.append("</div>")
    clips = _rows_with_file(folder, rows_by_estimator, "clip")[:MAX_CLIPS]
    if clips:
        parts.append(
            "<h2>Clips of failed attempts</h2><p>The overhead camera and a side view, the planned grasp in "
            "yellow; any attempt "
            "replays with <code>binpick replay RUN --estimator NAME --episode E --attempt A</code>.</p>"
            "<div class='grid'>"
        )
        for name, row in clips:
            parts.append(
                f"<figure class='clip'><img src='{html.escape(row['clip'])}'><figcaption><code>{html.escape(name)}</code> "
                f"episode {row['episode']} attempt {row['attempt']}: {html.escape(str(row.get('object', '?')))}, "
                f"<span class='fail'>{html.escape(row['reason'])}</span> {html.escape(row.get('detail', ''))}"
                "</figcaption></figure>"
            )
        parts.append("</div>")
    parts.append("</body></html>")
    path = folder / REPORT_FILE
    write_text_atomically(path, "\n".join(parts))
    return path
