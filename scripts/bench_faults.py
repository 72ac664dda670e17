"""Fault-injection benchmark: one campaign with plug-ins that raise, return NaN or None, hang (in
Python, and where no signal reaches them), allocate until the allocator refuses and crash the
interpreter, beside the oracle; then a `kill -9` of a running campaign, a resume, and a comparison with
an uninterrupted run of the same seed.

Prints how many faults were injected, how many were recorded with the right reason, how many rows were
lost (must be 0), and whether the resumed summary equals the clean one.

Run: .venv/bin/python scripts/bench_faults.py [--out runs/bench_faults] [--timeout 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"  # the misbehaving plug-ins live with the tests (tests/broken_estimators.py)

# plug-in -> (the reason its attempts or episodes must be recorded with, a phrase of the detail)
FAULTS = {
    "broken_estimators:Raises": ("no_estimate", "estimator raised RuntimeError"),
    "broken_estimators:ReturnsNaN": ("no_estimate", "non-finite"),
    "broken_estimators:ReturnsNone": ("no_estimate", "no pose"),
    "broken_estimators:Sleeps": ("timeout", "ran past the"),
    "broken_estimators:HangsIgnoringSignals": ("episode_error", "stuck in 'estimate'"),
    "broken_estimators:AllocatesUntilItFails": ("no_estimate", "MemoryError"),
    "broken_estimators:CrashesTheInterpreter": ("episode_error", "worker process died"),
}
NOISY = "oracle-noisy?rotation_deg=8&translation_mm=8"


def fault_campaign(out: Path, timeout: float, episodes: int) -> dict:
    from binpick.tasks.campaign import CampaignConfig, run_campaign
    from binpick.tasks.campaign.store import read_rows

    config = CampaignConfig.of(
        estimators=("oracle", *FAULTS),
        episodes=episodes,
        objects=2,
        max_attempts=2,
        attempt_timeout=timeout,
        overlay_episodes=0,
    )
    start = time.perf_counter()
    run_campaign(config, out, workers=2, progress=False)
    wall = time.perf_counter() - start
    rows = read_rows(out / "episodes.jsonl")
    injected = recorded = 0
    per_fault = {}
    for name, (reason, phrase) in FAULTS.items():
        mine = [r for r in rows if r["estimator"] == name]
        right = [r for r in mine if r["reason"] == reason and phrase in r.get("detail", "")]
        injected += len(mine)
        recorded += len(right)
        per_fault[name.split(":")[1]] = {"rows": len(mine), "right_reason": len(right), "expected": reason}
    episodes_done = {(r["estimator"], r["episode"]) for r in rows}
    return {
        "wall_s": round(wall, 1),
        "faults_injected": injected,
        "recorded_with_the_right_reason": recorded,
        "episodes_expected": len(config.estimators) * episodes,
        "episodes_recorded": len(episodes_done),
        "oracle_successes": sum(bool(r["is_success"]) for r in rows if r["estimator"] == "oracle"),
        "per_fault": per_fault,
    }


def _eval(out: Path, extra: list[str]) -> subprocess.Popen:
    args = ["eval", "--estimators", f"oracle,{NOISY}", "--episodes", "4", "--objects", "2", "--workers", "2"]
    env = {**os.environ, "PYTHONPATH": f"{TESTS}{os.pathsep}{ROOT}"}
    return subprocess.Popen(
        [sys.executable, "-m", "binpick.tasks.cli", *args, "--no-progress", "--out", str(out), *extra],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def kill_and_resume(out: Path) -> dict:
    from binpick.tasks.campaign.store import read_rows

    killed, clean = out / "killed", out / "clean"
    process = _eval(killed, [])
    deadline = time.time() + 600
    while not read_rows(killed / "episodes.jsonl") and time.time() < deadline:
        time.sleep(0.2)
    children = _children(process.pid)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    time.sleep(3)
    orphans = [pid for pid in children if _alive(pid)]
    before = len(read_rows(killed / "episodes.jsonl"))
    assert _eval(killed, ["--resume"]).wait() == 0
    assert _eval(clean, []).wait() == 0
    resumed_rows, clean_rows = read_rows(killed / "episodes.jsonl"), read_rows(clean / "episodes.jsonl")

    def key(r: dict) -> tuple:
        return r["estimator"], r["episode"], r["attempt"]

    def without_timing(path: Path) -> dict:
        """The summary less what differs between two runs of the same rows: wall-clock timing and
        the provenance (dates, commands, a resume's record)."""
        summary = json.loads((path / "summary.json").read_text())
        summary.pop("provenance", None)
        for figures in summary["estimators"].values():
            figures.pop("timing")
        return summary

    return {
        "rows_before_resume": before,
        "rows_after_resume": len(resumed_rows),
        "rows_clean": len(clean_rows),
        "rows_lost": len({key(r) for r in clean_rows} - {key(r) for r in resumed_rows}),
        "rows_duplicated": len(resumed_rows) - len({key(r) for r in resumed_rows}),
        "workers_left_after_kill_9": len(orphans),
        "resumed_summary_equals_clean": without_timing(killed) == without_timing(clean),
    }


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_faults")
    parser.add_argument("--timeout", type=float, default=3.0, help="the campaign's attempt time limit (s)")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per plug-in")
    parser.add_argument("--json", type=Path, default=None, help="write the figures (with provenance) here")
    args = parser.parse_args()
    sys.path.insert(0, str(TESTS))
    from binpick.tasks.provenance import provenance

    started = provenance()
    if args.out.exists():
        shutil.rmtree(args.out)
    faults = fault_campaign(args.out / "faults", args.timeout, args.episodes)
    print(
        f"faults injected {faults['faults_injected']} (rows), recorded with the right reason "
        f"{faults['recorded_with_the_right_reason']}; episodes recorded {faults['episodes_recorded']} of "
        f"{faults['episodes_expected']}; oracle successes beside them {faults['oracle_successes']}; "
        f"{faults['wall_s']} s"
    )
    for name, figures in faults["per_fault"].items():
        print(f"  {name:24s} {figures['right_reason']}/{figures['rows']} recorded as {figures['expected']}")
    kill = kill_and_resume(args.out)
    print(
        f"kill -9 mid-run: {kill['rows_before_resume']} rows kept, resumed to {kill['rows_after_resume']} "
        f"(clean run {kill['rows_clean']}); rows lost {kill['rows_lost']}, duplicated {kill['rows_duplicated']}; "
        f"workers left after the kill {kill['workers_left_after_kill_9']}; resumed summary equals the clean "
        f"one: {kill['resumed_summary_equals_clean']}"
    )
    record = {"provenance": started, "faults": faults, "kill_resume": kill}
    for path in (args.out / "bench_faults.json", args.json):
        if path is not None:
            path.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
