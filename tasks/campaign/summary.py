"""Per-estimator figures of a campaign: grasp success with a 95 % confidence interval, pose accuracy of
the estimates that were used (BOP AR, ADD(-S)-0.1d), latency and failure reasons."""

from __future__ import annotations

import json
import math
import statistics
from collections import Counter
from pathlib import Path

from binpick.tasks.campaign.atomic import write_text_atomically
from binpick.tasks.campaign.config import CampaignConfig
from binpick.tasks.grasping.outcome import Reason

SUMMARY_JSON, SUMMARY_MD = "summary.json", "summary.md"


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sensible at 0 %, 100 % and small counts)."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def median(values: list[float]) -> float | None:
    """The median, None for no values."""
    return float(statistics.median(values)) if values else None


def percentile(values: list[float], q: float) -> float | None:
    """The value at rank round(q x (n - 1)) of the sorted values, None for no values."""
    if not values:
        return None
    ordered = sorted(values)
    return float(ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))])


def is_push(row: dict) -> bool:
    """A row of a push (no grasp reached the target, a tool pushed it) or of a stir (a sweep through the
    pile at a dead end), whatever stopped it: an action, not a pick attempt."""
    return row.get("reason") == str(Reason.PUSHED) or row.get("push") is not None


def is_stir(row: dict) -> bool:
    """A row of a stir (`tasks.grasping.stir`)."""
    return (row.get("push") or {}).get("kind") == "stir"


def bin_picking_figures(rows: list[dict]) -> dict:
    """The field's figures: clearance (objects removed / objects in the bins), attempts per removed
    object (pushes counted too: every action the robot made), reliability per executed grasp
    (Dex-Net's), the longest run of consecutive failed pick attempts in an episode (pushes neither
    break nor extend it), and picks per hour on simulated motion time, pushes' motion included (this
    machine's wall-time figure is in the summary's `timing`, with the other figures that differ between
    identical runs)."""
    objects = sum(r.get("objects_in_bin", 0) for r in rows if r.get("attempt") == 1)
    removed = sum(r.get("grasp_outcome") == "success" or bool(r.get("is_success")) for r in rows)
    successes = sum(bool(r.get("is_success")) for r in rows)
    executed = [r for r in rows if r.get("grasp_outcome")]
    longest = 0
    by_episode: dict[int, list[dict]] = {}
    for row in rows:
        by_episode.setdefault(row["episode"], []).append(row)
    for group in by_episode.values():
        run = 0
        for row in sorted(group, key=lambda r: r["attempt"]):
            if is_push(row):
                continue
            run = 0 if row.get("is_success") else run + 1
            longest = max(longest, run)
    simulated = sum(sum((r.get("timings") or {}).values()) for r in rows)
    phases: dict[str, float] = {}
    moved = [r for r in rows if r.get("timings")]  # the actions the arm made (not the refusals)
    for row in moved:
        for phase, seconds in row["timings"].items():
            phases[phase] = phases.get(phase, 0.0) + seconds
    # parts each episode set aside after repeated failures (tasks.grasping.policy.SET_ASIDE_AFTER)
    set_aside = sum(max(int(r.get("set_aside") or 0) for r in group) for group in by_episode.values())
    # the robot's belief (its sensors after the hold: `believed_picked`) against the truth (the part it
    # identified left the bin): a wrong_object lift is believed a pick, a slipped part still held too
    believed = [r for r in executed if "believed_picked" in r]
    belief_wrong = sum(
        bool(r["believed_picked"])
        != (r.get("grasp_outcome") == "success" and r.get("identity_correct", True))
        for r in believed
    )
    return {
        "clearance_rate": removed / objects if objects else None,
        "attempts_per_removed_object": len(rows) / removed if removed else None,
        "pushes": sum(is_push(r) for r in rows),
        "stirs": sum(is_stir(r) for r in rows),
        "executed_grasps": len(executed),
        "success_per_executed_grasp": sum(r.get("is_success", False) for r in executed) / len(executed)
        if executed
        else None,
        "longest_failure_run": longest,
        "set_aside": set_aside,
        "belief_wrong": belief_wrong,
        "belief_wrong_rate": belief_wrong / len(believed) if believed else None,
        # actions by the tool that made them, and the tool changes among them (parallel+suction)
        "tools": dict(sorted(Counter(r["tool"] for r in rows if r.get("tool")).items())),
        "tool_changes": sum("tool_change" in (r.get("timings") or {}) for r in rows),
        "picks_per_hour_simulated": 3600 * successes / simulated if simulated else None,
        # where the simulated seconds go: mean per action the arm made (pick or push), by phase
        "seconds_per_action": {k: round(v / len(moved), 3) for k, v in phases.items()} if moved else {},
    }


def picks_per_hour_wall(rows: list[dict]) -> float | None:
    """Successful picks per hour of this machine's wall time: segmentation, estimation, planning and the
    simulated motion, as the campaign ran them."""
    wall = sum(r.get("wall_time", 0.0) + r.get("segmenter_runtime", 0.0) for r in rows)
    return 3600 * sum(bool(r.get("is_success")) for r in rows) / wall if wall else None


def summarize_estimator(actions: list[dict]) -> dict:
    """Figures of one estimator's rows: pick attempts (episode errors count as failed ones) and pushes,
    counted apart (`pushes`; the field's figures in `bin_picking` count every action)."""
    rows = [r for r in actions if not is_push(r)]
    attempts = len(rows)
    successes = sum(bool(r.get("is_success")) for r in rows)
    low, high = wilson_interval(successes, attempts)
    first = [r for r in rows if r.get("first_try")]
    estimated = [r for r in rows if r.get("pose_errors")]
    episodes = {r["episode"] for r in rows}
    objects = sum(r.get("objects_in_bin", 0) for r in rows if r.get("attempt") == 1)
    identified = [r for r in rows if r.get("identified") and r.get("instance_id")]
    return {
        # an oracle: the true pose reached the estimator (ground truth; every report marks it)
        "uses_ground_truth": any(bool(r.get("uses_ground_truth")) for r in rows),
        "episodes": len(episodes),
        "attempts": attempts,
        "successes": successes,
        "success_rate": successes / attempts if attempts else 0.0,
        "success_ci95": [low, high],
        "first_try_success_rate": sum(bool(r.get("is_success")) for r in first) / len(first)
        if first
        else 0.0,
        "objects": objects,
        # Pose accuracy over the attempts: an attempt without an estimate scores 0, as in BOP.
        "ar": sum(r["pose_errors"]["ar"] for r in estimated) / attempts if attempts else 0.0,
        "add_01d": sum(bool(r["pose_errors"]["add_01d"]) for r in estimated) / attempts if attempts else 0.0,
        "median_rotation_deg": median([r["pose_errors"]["rotation_deg"] for r in estimated]),
        # the same against the shape's own symmetries too (a flipped box the gripper picks anyway is no error)
        "median_rotation_geometric_deg": median(
            [
                r["pose_errors"]["rotation_geometric_deg"]
                for r in estimated
                if "rotation_geometric_deg" in r["pose_errors"]
            ]
        ),
        "median_translation_mm": median([r["pose_errors"]["translation_mm"] for r in estimated]),
        # attempts on a real object whose segment was identified as that object
        "pushes": len(actions) - attempts,
        # detections planned for and left for another a grasp reached (not attempts; see pass_over)
        "passed_over": sum(len(r.get("passed_over") or []) for r in actions),
        "bin_picking": bin_picking_figures(actions),
        "identification_rate": sum(bool(r.get("identity_correct")) for r in identified) / len(identified)
        if identified
        else None,
        "reasons": dict(sorted(Counter(r["reason"] for r in rows).items(), key=lambda kv: (-kv[1], kv[0]))),
        "timing": {  # wall-clock: differs between identical runs
            "median_latency_s": median([r["estimator_runtime"] for r in rows if "estimator_runtime" in r]),
            "p90_latency_s": percentile(
                [r["estimator_runtime"] for r in rows if "estimator_runtime" in r], 0.9
            ),
            "median_attempt_s": median([r["wall_time"] for r in rows if "wall_time" in r]),
            "picks_per_hour_wall": picks_per_hour_wall(actions),
            "median_segmenter_s": median([r["segmenter_runtime"] for r in rows if "segmenter_runtime" in r]),
        },
    }


def summarize(config: CampaignConfig, episodes: dict[tuple[str, int], list[dict]]) -> dict:
    from binpick.tasks.campaign.compare import compare_estimators

    per_estimator, rows_by_estimator = {}, {}
    for estimator in config.estimators:
        rows = [row for (name, _), group in sorted(episodes.items()) if name == estimator for row in group]
        per_estimator[estimator] = summarize_estimator(rows)
        rows_by_estimator[estimator] = rows
    return {
        "config": config.as_dict(),
        "planner": config.settings.planner,
        "segmenter": config.settings.segmenter,
        "estimators": per_estimator,
        # every pair over the bins both saw (binpick compare RUN --baseline NAME for one baseline)
        "comparisons": [c.as_dict() for c in compare_estimators(rows_by_estimator)],
    }


def headline(summary: dict, estimator: str) -> dict:
    """One estimator's headline figures of a campaign summary, for benchmarks' results files: pick
    attempts, successes and rate, clearance, the longest failure run, pushes, parts set aside, tool use
    and the failure reasons."""
    figures = summary["estimators"][estimator]
    picking = figures["bin_picking"]
    return {
        "attempts": figures["attempts"],
        "successes": figures["successes"],
        "success_rate": figures["success_rate"],
        "clearance_rate": picking["clearance_rate"],
        "longest_failure_run": picking["longest_failure_run"],
        "pushes": figures["pushes"],
        "set_aside": picking.get("set_aside", 0),
        "belief_wrong": picking.get("belief_wrong", 0),
        "tools": picking.get("tools", {}),
        "picks_per_hour_simulated": picking["picks_per_hour_simulated"],
        "reasons": figures["reasons"],
    }


def comparison_lines(summary: dict) -> str:
    """The paired comparisons as Markdown bullets ("" with fewer than two estimators)."""
    comparisons = summary.get("comparisons") or []
    if not comparisons:
        return ""
    return (
        "\n\nPaired comparisons of grasp success over the same bins (95 % bootstrap interval over bins):\n\n"
        + "\n".join(f"- {c['sentence']}" for c in comparisons)
    )


GROUND_TRUTH_MARK = " (ground truth)"


def planner_note(summary: dict) -> str:
    """One line that says what the grasps were planned around, so no figure can be misread."""
    if summary.get("planner", summary["config"].get("planner", "sensed")) == "privileged":
        return (
            "Planner: privileged (ground truth: the hand was checked against the other objects' true "
            "geometry; an upper bound, not what a robot can do)."
        )
    return "Planner: sensed (the hand was checked against what the depth image shows)."


def segmenter_note(summary: dict) -> str:
    """One line that says how the objects were found and identified."""
    name = summary.get("segmenter", summary["config"].get("segmenter", "gt"))
    if name == "gt":
        return (
            "Segmenter: gt (ground truth: the renderer's instance masks and identities; an upper bound, "
            "not what a robot can do)."
        )
    return f"Segmenter: {name} (objects found and identified from the camera image)."


def display_name(name: str, figures: dict) -> str:
    """The estimator's name, marked when it was given the true pose."""
    return f"`{name}`" + (GROUND_TRUTH_MARK if figures.get("uses_ground_truth") else "")


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _num(x: float | None, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def table(summary: dict) -> str:
    """The summary as a Markdown table (also what `binpick eval` prints)."""
    lines = [
        "| estimator | grasp success | 95 % CI | attempts | AR | ADD(-S)-0.1d | median rot err (declared / shape "
        "symmetries) / trans err | "
        "median latency | failure reasons |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary["estimators"].items():
        reasons = ", ".join(f"{k} {v}" for k, v in s["reasons"].items() if k != "success") or "-"
        low, high = s["success_ci95"]
        lines.append(
            f"| {display_name(name, s)} | {_pct(s['success_rate'])} | {_pct(low)} - {_pct(high)} "
            f"| {s['attempts']} | {s['ar']:.3f} | {_pct(s['add_01d'])} | {_num(s['median_rotation_deg'])} / "
            f"{_num(s.get('median_rotation_geometric_deg'))} deg / {_num(s['median_translation_mm'])} mm "
            f"| {_num(s['timing']['median_latency_s'], 2)} s | {reasons} |"
        )
    return planner_note(summary) + "\n" + segmenter_note(summary) + "\n\n" + "\n".join(lines)


def field_table(summary: dict) -> str:
    """The bin-picking figures as a Markdown table (summary.md and report.html)."""
    lines = [
        "| estimator | clearance | attempts / removed object (pushes) | passed over | success per executed grasp "
        "| longest failure run | set aside | believed wrongly | picks / h (simulated motion) "
        "| picks / h (wall, perception included) | identification |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary["estimators"].items():
        f = s.get("bin_picking", {})
        lines.append(
            f"| {display_name(name, s)} | {_pct(f.get('clearance_rate'))} | {_num(f.get('attempts_per_removed_object'), 2)} "
            f"({f.get('pushes', 0)}) | {s.get('passed_over', 0)} "
            f"| {_pct(f.get('success_per_executed_grasp'))} ({f.get('executed_grasps', 0)}) "
            f"| {f.get('longest_failure_run', '-')} | {f.get('set_aside', 0)} | {f.get('belief_wrong', 0)} "
            f"| {_num(f.get('picks_per_hour_simulated'), 0)} | {_num(s['timing'].get('picks_per_hour_wall'), 0)} "
            f"| {_pct(s.get('identification_rate'))} |"
        )
    return "\n".join(lines)


def phase_lines(summary: dict) -> str:
    """Where each estimator's simulated motion time goes, one line each (Markdown)."""
    lines = []
    for name, s in summary["estimators"].items():
        phases = s.get("bin_picking", {}).get("seconds_per_action") or {}
        if phases:
            spent = ", ".join(f"{phase} {seconds:.2f}" for phase, seconds in phases.items())
            lines.append(f"- {display_name(name, s)}: {sum(phases.values()):.2f} s an action ({spent})")
    if not lines:
        return ""
    head = "\nSimulated seconds per action, by phase (mean over the picks and pushes the arm made):\n\n"
    return head + "\n".join(lines) + "\n"


def objects_source(config: dict) -> str:
    """Where the bins' objects came from, in words."""
    if config.get("catalogue"):
        return f"the catalogue '{config['catalogue']}'"
    return f"the '{config['split']}' split"


def bin_words(config: dict) -> str:
    """The bin, in words: its preset and inner size."""
    from binpick.sim.config import BinConfig

    name = config.get("bin", "tray")
    x, y, z = BinConfig.preset(name).inner_size
    return f"{name} ({x:.2f} x {y:.2f} x {z:.2f} m inside), {config.get('gripper', 'parallel')} gripper"


def provenance_note(summary: dict) -> str:
    """Where the figures came from (provenance.json): the first run's environment, and each resume's."""
    from binpick.tasks.provenance import describe

    record = summary.get("provenance")
    if not record:
        return "Provenance: not recorded (a run folder from before provenance.json)."
    resumed = record.get("resumed", [])
    return (
        "Provenance: "
        + describe(record["first"])
        + (f"; resumed {len(resumed)} time(s), last: " + describe(resumed[-1]) if resumed else "")
    )


def write_summary(folder: Path, summary: dict) -> None:
    write_text_atomically(folder / SUMMARY_JSON, json.dumps(summary, indent=1) + "\n")
    c = summary["config"]
    header = (
        f"# Campaign summary\n\n{c['episodes']} episodes per estimator, seed {c['seed']}, {c['objects']} objects "
        f"per {bin_words(c)} from {objects_source(c)}, at most {c['max_attempts'] or 2 * c['objects']} attempts per "
        "episode. Success rates count every pick attempt (refusals included; a push, made when no grasp "
        "reached the target, is no pick attempt: pushes are counted apart); AR and ADD(-S)-0.1d are over the "
        "same attempts (no estimate scores 0)."
        + (
            " A target no grasp reaches is passed over for another detection a grasp reaches before it is "
            "pushed or refused (the rows' `passed_over`)."
            if c.get("pass_over")
            else ""
        )
        + "\n\n"
        + provenance_note(summary)
        + "\n\n"
    )
    write_text_atomically(
        folder / SUMMARY_MD,
        header
        + table(summary)
        + comparison_lines(summary)
        + "\n\nBin picking:\n\n"
        + field_table(summary)
        + "\n"
        + phase_lines(summary),
    )
