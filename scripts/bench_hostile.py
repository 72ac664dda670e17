"""Benchmark: hostile and malformed inputs are refused by name, run no code and write nothing outside.

Run: .venv/bin/python scripts/bench_hostile.py [--out runs/bench_hostile] [--only catalogue,mesh,...]

Each case is a file or folder a user (or an attacker) could hand binpick: catalogues, meshes,
checkpoints and run folders. Each runs as the `binpick` command a user would type, in a folder of its
own, and passes when its exit status is the expected one (2: refused), its error is one line that
names the input (no traceback), no marker file was written by code in the input, nothing appeared
outside its folder, and the peak memory of the commands stayed under 2 GB. Prints the table; exits 1
on any miss. `tests/test_hostile_files.py` runs a fast subset.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

MEMORY_LIMIT_MB = 2048
BOX_OBJ = (
    "v -10 -10 -10\nv 10 -10 -10\nv 10 10 -10\nv -10 10 -10\nv -10 -10 10\nv 10 -10 10\nv 10 10 10\nv -10 10 10\n"
    "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n"
)


@dataclass
class Case:
    """One hostile input: `make(folder)` writes it and returns the command's arguments."""

    name: str
    kind: str
    make: Callable[[Path], list[str]]
    expect_status: int = 2
    expect_text: str = ""  # a part of the one-line reason
    env: dict[str, str] = field(default_factory=dict)


def _catalogue(text: str, files: dict[str, str] | None = None, name: str = "catalogue.toml"):
    def make(folder: Path) -> list[str]:
        parts = folder / "parts"
        parts.mkdir()
        (parts / "a.obj").write_text(BOX_OBJ)
        (folder / "outside.obj").write_text(BOX_OBJ)
        for file_name, content in (files or {}).items():
            target = parts / file_name
            if content.startswith("symlink:"):
                target.symlink_to(folder / content[len("symlink:") :])
            else:
                target.write_text(content)
        (parts / name).write_text(text.replace("{folder}", str(folder)))
        return ["objects", "check", "--catalogue", str(parts / name), "--no-grasps"]

    return make


def _mesh(file_name: str, content: bytes | str, units: str = "mm"):
    def make(folder: Path) -> list[str]:
        path = folder / file_name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        return ["objects", "check", str(path), "--units", units, "--no-grasps"]

    return make


def _binary_stl(triangles: int, declared: int | None = None) -> bytes:
    body = b"".join(
        struct.pack("<12fH", *([0.0] * 3), 0, 0, 0, 10, 0, 0, 0, 10, 0, 0) for _ in range(triangles)
    )
    return b"\0" * 80 + struct.pack("<I", declared if declared is not None else triangles) + body


class _WritesAMarker:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _checkpoint(write: Callable[[Path, Path], None]):
    def make(folder: Path) -> list[str]:
        path = folder / "weights.pt"
        write(path, folder)
        (folder / "dataset").mkdir()
        return [
            "estimate", "--estimator", "matchu", "--option", f"checkpoint={path}",
            "--dataset", str(folder / "dataset"), "--out", str(folder / "out.csv"),
        ]  # fmt: skip

    return make


def _torch_save(value_of: Callable[[Path], object]):
    def write(path: Path, folder: Path) -> None:
        import torch

        torch.save(value_of(folder), path)

    return write


def _shipped_prefix(fraction: float):
    def write(path: Path, folder: Path) -> None:
        shipped = (
            Path(__file__).resolve().parents[1] / "perception" / "matchu" / "checkpoints" / "matchu_lft.pt"
        )
        data = shipped.read_bytes()
        path.write_bytes(data[: int(len(data) * fraction)])

    return write


def _run_folder(files: dict[str, str], extra: list[str], command: str = "eval"):
    def make(folder: Path) -> list[str]:
        run = folder / "run"
        run.mkdir()
        for name, content in files.items():
            (run / name).write_text(content)
        return [
            command,
            "--estimators",
            "oracle",
            "--episodes",
            "1",
            "--objects",
            "1",
            "--out",
            str(run),
            *extra,
        ]

    return make


def cases() -> list[Case]:
    toml = '[[object]]\nmesh = "a.obj"\nunits = "mm"\n'
    c = [
        Case(
            "name with ..",
            "catalogue",
            _catalogue('[[object]]\nname = "../x"\nmesh = "a.obj"\n'),
            2,
            "not a safe name",
        ),
        Case(
            "absolute name",
            "catalogue",
            _catalogue('[[object]]\nname = "/x"\nmesh = "a.obj"\n'),
            2,
            "not a safe name",
        ),
        Case(
            "hidden name",
            "catalogue",
            _catalogue('[[object]]\nname = ".x"\nmesh = "a.obj"\n'),
            2,
            "not a safe name",
        ),
        Case(
            "mesh in ..", "catalogue", _catalogue('[[object]]\nmesh = "../outside.obj"\n'), 2, "lies outside"
        ),
        Case(
            "absolute mesh",
            "catalogue",
            _catalogue('[[object]]\nmesh = "{folder}/outside.obj"\n'),
            2,
            "lies outside",
        ),
        Case(
            "symlink out",
            "catalogue",
            _catalogue('[[object]]\nmesh = "l.obj"\n', {"l.obj": "symlink:outside.obj"}),
            2,
            "lies outside",
        ),
        Case("texture in ..", "catalogue", _catalogue(toml + 'texture = "../t.png"\n'), 2, "lies outside"),
        Case("mass nan", "catalogue", _catalogue(toml + "mass = nan\n"), 2, "finite positive"),
        Case("density inf", "catalogue", _catalogue(toml + "density = inf\n"), 2, "finite positive"),
        Case("mass negative", "catalogue", _catalogue(toml + "mass = -1\n"), 2, "finite positive"),
        Case("weight nan", "catalogue", _catalogue(toml + "weight = nan\n"), 2, "finite number"),
        Case("copies bool", "catalogue", _catalogue(toml + "copies = true\n"), 2, "whole number"),
        Case("copies negative", "catalogue", _catalogue(toml + "copies = -2\n"), 2, "whole number"),
        Case(
            "mesh not a name",
            "catalogue",
            _catalogue("[[object]]\nmesh = 5\n"),
            2,
            "mesh must be a file name",
        ),
        Case("symmetry key", "catalogue", _catalogue(toml + "symmetries = {turns = 2}\n"), 2, "unknown keys"),
        Case(
            "symmetry length",
            "catalogue",
            _catalogue(toml + "symmetries = {discrete = [[1, 2]]}\n"),
            2,
            "16 finite",
        ),
        Case(
            "symmetry scale",
            "catalogue",
            _catalogue(toml + "symmetries = {discrete = [[2,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]]}\n"),
            2,
            "not a rotation",
        ),
        Case(
            "symmetry axis",
            "catalogue",
            _catalogue(toml + "symmetries = {continuous = [{axis = [0, 0, 0]}]}\n"),
            2,
            "non-zero axis",
        ),
        Case(
            "symmetry entry",
            "catalogue",
            _catalogue(toml + "symmetries = {continuous = [3]}\n"),
            2,
            "continuous entries",
        ),
        Case("not toml", "catalogue", _catalogue("[[object]\nmesh = "), 2, "not valid TOML"),
        Case("no parts", "catalogue", _catalogue('title = "x"\n'), 2, "lists no parts"),
        Case("unknown key", "catalogue", _catalogue(toml + "colour = [1, 2, 3]\n"), 2, "unknown keys"),
        Case("duplicate name", "catalogue", _catalogue(toml + toml), 2, "used twice"),
        Case("missing mesh", "catalogue", _catalogue('[[object]]\nmesh = "gone.obj"\n'), 2, "does not exist"),
        Case(
            "json NaN",
            "catalogue",
            _catalogue('{"objects": [{"mesh": "a.obj", "mass": NaN}]}', name="c.json"),
            2,
            "finite positive",
        ),
        Case("colour range", "catalogue", _catalogue(toml + "color = [300, 0, 0]\n"), 2, "three integers"),
        Case(
            "NaN vertex",
            "mesh",
            _mesh("nan.obj", BOX_OBJ.replace("v -10 -10 -10", "v nan 0 0")),
            2,
            "NaN or infinite",
        ),
        Case(
            "inf vertex",
            "mesh",
            _mesh("inf.obj", BOX_OBJ.replace("v -10 -10 -10", "v inf 0 0")),
            2,
            "NaN or infinite",
        ),
        Case("empty STL", "mesh", _mesh("empty.stl", "solid x\nendsolid x\n"), 2, "0 faces"),
        Case(
            "10 M faces declared",
            "mesh",
            _mesh("huge.stl", _binary_stl(1, declared=10_000_000)),
            2,
            "declares 10,000,000 faces",
        ),
        Case(
            "flat",
            "mesh",
            _mesh("flat.obj", "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 10 10 0\nf 1 2 3\nf 2 4 3\n"),
            2,
            "zero volume",
        ),
        Case("huge units", "mesh", _mesh("big.obj", BOX_OBJ.replace("10", "5000"), units="m"), 2, "m across"),
        Case("garbage glb", "mesh", _mesh("x.glb", os.urandom(2048)), 2, "could not be read"),
        Case("bad face index", "mesh", _mesh("idx.obj", BOX_OBJ + "f 1 2 99\n"), 2, "mesh"),
        Case(
            "file too large",
            "mesh",
            _mesh("pad.obj", BOX_OBJ + "# pad\n" * 3000),
            2,
            "can be",
            {"BINPICK_MAX_MESH_FACES": "12"},
        ),
        Case("open box (non-manifold)", "mesh", _mesh("open.obj", BOX_OBJ.rsplit("f ", 2)[0]), 0, ""),
        Case(
            "pickled code",
            "checkpoint",
            _checkpoint(_torch_save(lambda f: {"network": {}, "state_dict": _WritesAMarker(f / "MARKER")})),
            2,
            "refused to load",
        ),
        Case("truncated", "checkpoint", _checkpoint(_shipped_prefix(0.5)), 2, "not a readable"),
        Case("header only", "checkpoint", _checkpoint(_shipped_prefix(0.001)), 2, "not a readable"),
        Case(
            "random bytes",
            "checkpoint",
            _checkpoint(lambda p, f: p.write_bytes(os.urandom(4096))),
            2,
            "not a readable",
        ),
        Case("empty file", "checkpoint", _checkpoint(lambda p, f: p.write_bytes(b"")), 2, "not a readable"),
        Case("a list", "checkpoint", _checkpoint(_torch_save(lambda f: [1, 2])), 2, "not a dictionary"),
        Case("foreign dict", "checkpoint", _checkpoint(_torch_save(lambda f: {"weights": 1})), 2, "has no"),
        Case(
            "wrong shapes",
            "checkpoint",
            _checkpoint(_torch_save(lambda f: {"network": {}, "inputs": {}, "state_dict": {"x": 1}})),
            2,
            "does not hold weights",
        ),
        Case(
            "log without config",
            "run folder",
            _run_folder({"episodes.jsonl": '{"estimator": "oracle"}\n'}, []),
            2,
            "already holds",
        ),
        Case(
            "corrupt config",
            "run folder",
            _run_folder({"config.json": "{not json", "episodes.jsonl": ""}, ["--resume"]),
            2,
            "config",
        ),
        Case(
            "foreign folder for demo",
            "run folder",
            _run_folder({"notes.txt": "mine"}, [], command="demo"),
            2,
            "did not write",
        ),
    ]
    return c


def run_case(case: Case, root: Path) -> dict:
    folder = root / case.name.replace(" ", "_").replace("(", "").replace(")", "")
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    args = case.make(folder)
    before = {p for p in root.parent.rglob("*") if not p.is_relative_to(root)}
    env = {**os.environ, **case.env}
    result = subprocess.run(
        [sys.executable, "-m", "binpick.tasks.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    after = {p for p in root.parent.rglob("*") if not p.is_relative_to(root)}
    error_lines = [line for line in result.stderr.splitlines() if line.strip() and "Warning" not in line]
    checks = {
        "status": result.returncode == case.expect_status,
        "reason": case.expect_status == 0 or (len(error_lines) == 1 and case.expect_text in error_lines[0]),
        "no traceback": "Traceback" not in result.stderr,
        "no marker": not (folder / "MARKER").exists(),
        "nothing outside": after == before,
    }
    reason = error_lines[-1][:160] if error_lines else ""
    return {
        "case": case.name,
        "kind": case.kind,
        "status": result.returncode,
        "checks": checks,
        "reason": reason,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench_hostile"), help="a folder for the cases")
    parser.add_argument(
        "--only", default=None, help="comma-separated kinds: catalogue, mesh, checkpoint, run folder"
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    kinds = None if args.only is None else {k.strip() for k in args.only.split(",")}
    from binpick.tasks.provenance import provenance

    started = provenance()  # taken before the cases run
    root = args.out.resolve() / "cases"
    root.mkdir(parents=True, exist_ok=True)
    results = [run_case(case, root) for case in cases() if kinds is None or case.kind in kinds]
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print("| case | kind | exit | passed | reason |\n|---|---|---|---|---|")
    for r in results:
        failed = [name for name, ok in r["checks"].items() if not ok]
        verdict = "yes" if not failed else "NO: " + ", ".join(failed)
        print(f"| {r['case']} | {r['kind']} | {r['status']} | {verdict} | {r['reason']} |")
    misses = sum(not all(r["checks"].values()) for r in results)
    print(
        f"\n{len(results) - misses} of {len(results)} cases as expected; peak memory of a command {peak_mb:.0f} MB"
    )
    if args.json:
        args.json.write_text(
            json.dumps({"provenance": started, "peak_mb": peak_mb, "cases": results}, indent=1) + "\n"
        )
    return 1 if misses or peak_mb > MEMORY_LIMIT_MB else 0


if __name__ == "__main__":
    sys.exit(main())
