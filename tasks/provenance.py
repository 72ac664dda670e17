"""Where a figure came from: binpick's version and commit, the command, the machine (CPU model and
x86-64 instruction-set level), the level its numerical kernels are pinned to (`binpick.tasks.numerics`),
thread settings and the versions of the numerical packages.

Every run folder keeps one (`provenance.json`, shown at the top of `summary.md` and `report.html`), and
so does every benchmark output, so that a difference between two figures can be traced to the code,
the packages or the CPU.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

PROVENANCE_FILE = "provenance.json"
PACKAGES = ("mujoco", "torch", "numpy", "scipy", "open3d-cpu", "trimesh", "gymnasium", "mink")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OPENBLAS_CORETYPE")
# x86-64 micro-architecture levels by the /proc/cpuinfo flags each adds (psABI)
ISA_LEVELS = (
    ("x86-64-v2", {"cx16", "lahf_lm", "popcnt", "sse4_1", "sse4_2", "ssse3"}),
    ("x86-64-v3", {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"}),
    ("x86-64-v4", {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}),
)
# What must agree for a resumed run's rows to be comparable with its first rows.
ENVIRONMENT_KEYS = ("binpick", "cpu", "isa", "numerics", "packages", "python")


def cpu() -> tuple[str, set[str]]:
    """(model name, instruction-set flags) of the first CPU in /proc/cpuinfo."""
    model, flags = None, set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and model is None:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split())
    except OSError:
        pass
    return model or platform.processor() or "unknown", flags


def isa_level(flags: set[str]) -> str:
    """The highest x86-64 level whose flags are all present (plus `+amx` where AMX tiles are), or
    'unknown' off x86."""
    level = "x86-64" if "sse2" in flags else "unknown"
    for name, needed in ISA_LEVELS:
        if not needed <= flags:
            break
        level = name
    return level + ("+amx" if "amx_tile" in flags else "")


def _commit() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git work tree binpick runs from; (None, None) for an installed wheel."""
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD", "--show-toplevel"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        lines = commit.stdout.split()
        if commit.returncode != 0 or len(lines) != 2 or Path(lines[1]).resolve() != root:
            return None, None  # not binpick's own work tree (an installed copy inside another repository)
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        return lines[0], bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return None, None


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _command_line() -> list[str]:
    """This process's command line, `binpick ...` for the CLI however it was started."""
    program = Path(sys.argv[0])
    if (
        program.name == "binpick"
        or program.parts[-3:] == ("binpick", "tasks", "cli.py")
        or (program.name == "cli.py" and program.parent.name == "tasks")
    ):
        return ["binpick", *sys.argv[1:]]
    return [program.name, *sys.argv[1:]]


def provenance(command: list[str] | None = None) -> dict:
    """This process's provenance: binpick, the command line, the machine, threads and packages.

    Args:
        command: the command line to record (default: this process's `sys.argv`).

    Returns:
        A JSON-ready dictionary.
    """
    import torch

    from binpick.tasks import numerics

    model, flags = cpu()
    pins = numerics.state()
    commit, dirty = _commit()
    return {
        "binpick": _version("binpick"),
        "commit": commit,
        "dirty": dirty,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": shlex.join(command if command is not None else _command_line()),
        "cpu": model,
        "isa": isa_level(flags),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numerics": pins.pop("level"),  # the x86-64 level the numerical libraries are pinned to
        "numerics_detail": pins,
        "cores": os.cpu_count(),
        "threads": {"torch": torch.get_num_threads(), **{v: os.environ.get(v) for v in THREAD_VARIABLES}},
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
    }


def describe(record: dict) -> str:
    """One line for a report's head: version and commit, CPU and level, the packages."""
    commit = record.get("commit")
    where = (
        f"commit {commit[:12]}{' (uncommitted changes)' if record.get('dirty') else ''}"
        if commit
        else "no git tree"
    )
    packages = ", ".join(f"{k} {v}" for k, v in record.get("packages", {}).items() if v)
    return (
        f"binpick {record.get('binpick')} ({where}), {record.get('date')}; {record.get('cpu')} "
        f"({record.get('isa')}, {record.get('cores')} cores, torch {record.get('threads', {}).get('torch')} "
        f"threads, kernels: {record.get('numerics', '?')}); Python {record.get('python')}, {packages}; "
        f"command: `{record.get('command')}`"
    )


def environment_differences(first: dict, now: dict) -> list[str]:
    """'key: first -> now' for every part of the environment that differs between two records."""
    changes = []
    for key in ENVIRONMENT_KEYS:
        if first.get(key) != now.get(key):
            if isinstance(first.get(key), dict) and isinstance(now.get(key), dict):
                changes += [
                    f"{name}: {first[key].get(name)} -> {now[key].get(name)}"
                    for name in sorted(set(first[key]) | set(now[key]))
                    if first[key].get(name) != now[key].get(name)
                ]
            else:
                changes.append(f"{key}: {first.get(key)} -> {now.get(key)}")
    return changes
