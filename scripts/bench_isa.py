"""Where do runs on two x86-64 instruction sets first part ways? Imitate an older CPU on this one and
find the first stage of a seeded pipeline whose output moves.

A short seeded campaign (the demo's bins) runs once natively and once under each imitation: the
environment variables that make each numerical library use an older instruction set (torch's ATen
kernels, MKL and oneDNN, NumPy's SIMD loops, OpenBLAS's kernels, Mesa's software rasteriser), one
library at a time and all together. Every stage's output is taped in order (physics after the settle
and after each execution, the rendered frame, the segmenter's network and its detections, the pose
estimate, the grasp plan, each IK step); the comparison names the first taped output that differs from
the native run (binpick's own pins off: BINPICK_NUMERICS=native), its size, and whether the campaign's
rows (outcomes, poses, grasps) moved. Then binpick's pins (`binpick.tasks.numerics`) at each level,
against the native run and the x86-64-v2 ones against the imitation of everything: the same rows
means the pins cover every library the imitation does. Wall times are those of the taped runs.

Run: .venv/bin/python scripts/bench_isa.py [--episodes 2] [--estimators oracle,ppf,matchu]
         [--results scripts/results/bench_isa.json]
     .venv/bin/python scripts/bench_isa.py --cost --results scripts/results/bench_isa_cost.json
         (`binpick bench` at each level in turn, twice: what the pins cost)
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# Each imitation: the variables that make one library dispatch to x86-64-v2 (SSE4.2) code on a newer CPU.
IMITATIONS: dict[str, dict[str, str]] = {
    "torch (ATen kernels)": {"ATEN_CPU_CAPABILITY": "default"},
    "MKL + oneDNN (torch's BLAS and convolutions)": {
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "MKL_CBWR": "SSE4_2",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
    },
    "NumPy SIMD loops": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
    "OpenBLAS (NumPy's and SciPy's BLAS)": {"OPENBLAS_CORETYPE": "Nehalem"},
    "Mesa llvmpipe (the renderer)": {"GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1"},
    "glibc's libm (MuJoCo's and Python's sin, exp, ...)": {
        "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"
    },
}
ALL = "everything above together"
NATIVE = "native"  # binpick.tasks.numerics.NATIVE (binpick is imported here only after USER_ENVIRONMENT)


# ---- the taped run (in a child process) --------------------------------------------------------------
def _install_taps(tape: list[tuple[str, dict[str, np.ndarray]]]) -> None:
    """Wrap each stage so that its output is appended to `tape` as arrays."""
    from binpick.perception.matchu import estimator as matchu
    from binpick.perception.segmentation import learned, segmenter
    from binpick.sim import scene as scene_module
    from binpick.tasks.grasping import attempt, controller, ik, planner, push, suction_planner

    def record(stage: str, **arrays) -> None:
        tape.append((stage, {k: np.array(v) for k, v in arrays.items()}))

    def wrap(owner, name: str, after) -> None:
        inner = getattr(owner, name)

        def tapped(*args, **kwargs):
            out = inner(*args, **kwargs)
            after(out, *args)
            return out

        setattr(owner, name, tapped)

    scene_init = scene_module.BinScene.__init__

    def init(self, *args, **kwargs):
        scene_init(self, *args, **kwargs)
        record("physics (settle)", qpos=self.data.qpos)

    scene_module.BinScene.__init__ = init
    wrap(scene_module.BinScene, "capture", lambda c, *a: record("render", rgb=c.rgb, depth=c.depth))
    wrap(
        learned.LearnedSegmenter,
        "masks",
        lambda out, *a: record("segmenter network + grouping", masks=np.array(out[0]), scores=out[1]),
    )
    wrap(
        segmenter,
        "segment_frame",
        lambda ds, *a: record(
            "identification",
            identity=[d.identity_score for d in ds],
            names=[zlib.crc32(d.model.name.encode()) for d in ds],
        ),
    )
    wrap(
        matchu.MatchUEstimator,
        "matches",
        lambda out, *a: record("matchu network", model=out[0], scene=out[1], weights=out[2]),
    )
    wrap(
        attempt,
        "estimate_target",
        lambda out, *a: record("pose estimate", pose=out[0].T_cam_obj if out[0] is not None else np.nan),
    )

    def plan_tap(out, *a) -> None:
        grasp = getattr(out, "grasp", None) or getattr(out, "push", None)
        pose = getattr(grasp, "T_world_tcp", None) if grasp is not None else None
        record("grasp / push plan", pose=pose if pose is not None else np.nan)

    for cls in (planner.GraspPlanner, suction_planner.SuctionPlanner, push.PushPlanner):
        wrap(cls, "plan", plan_tap)
    wrap(ik.ArmIK, "step", lambda q, *a: record("IK step (mink + daqp)", q=q))
    wrap(
        controller.PickController,
        "execute",
        lambda out, self, *a: record("physics (execution)", qpos=self.scene.data.qpos),
    )


def taped_run(args: argparse.Namespace) -> None:
    """Run the campaign in this process with every stage taped; pickle (rows, tape) to `args.tape`."""
    from binpick.tasks.campaign.config import CampaignConfig
    from binpick.tasks.campaign.episode import run_episode

    tape: list = []
    _install_taps(tape)
    config = CampaignConfig.of(args.estimators.split(","), episodes=args.episodes, seed=args.seed, objects=3)
    rows = []
    start = time.perf_counter()
    for estimator in config.estimators:
        for episode in range(config.episodes):
            rows += run_episode(config, estimator, episode)
    wall = time.perf_counter() - start
    with open(args.tape, "wb") as f:
        pickle.dump({"rows": rows, "tape": tape, "wall_s": wall}, f)


# ---- the comparison -----------------------------------------------------------------------------------
def _differs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float | None:
    """The largest absolute difference between two taped outputs (inf for a shape change), None if equal."""
    worst = None
    for key in a.keys() | b.keys():
        x, y = a.get(key), b.get(key)
        if x is None or y is None or x.shape != y.shape:
            return float("inf")
        if not np.array_equal(x, y, equal_nan=True):
            delta = np.abs(x.astype(np.float64) - y.astype(np.float64))
            worst = max(worst or 0.0, float(np.nanmax(delta)) if np.isfinite(delta).any() else float("inf"))
    return worst


def _row_key(row: dict) -> tuple:
    return row["estimator"], row["episode"], row["attempt"]


def compare(native: dict, other: dict) -> dict:
    """The first taped output that differs, each stage's first differing call before any earlier stage
    moved, and how many rows and outcomes moved."""
    first = None
    for index, ((stage, a), (stage_b, b)) in enumerate(zip(native["tape"], other["tape"], strict=False)):
        size = _differs(a, b) if stage == stage_b else float("inf")
        if size is not None:
            first = {"index": index, "stage": stage, "max_abs_difference": size, "of": len(native["tape"])}
            break
    from binpick.tasks.campaign.episode import seeded_fields

    rows_a = {_row_key(r): seeded_fields(r, ("clip", "overlay")) for r in native["rows"]}
    rows_b = {_row_key(r): seeded_fields(r, ("clip", "overlay")) for r in other["rows"]}
    outcomes = lambda rows: sorted((k, r["reason"]) for k, r in rows.items())  # noqa: E731
    return {
        "first_difference": first,
        "rows": len(rows_a),
        "rows_identical": sum(rows_a.get(k) == r for k, r in rows_b.items()),
        "row_count_changed": len(rows_a) != len(rows_b),
        "outcomes_identical": outcomes(rows_a) == outcomes(rows_b),
        "successes": [
            sum(r["is_success"] for r in rows_a.values()),
            sum(r["is_success"] for r in rows_b.values()),
        ],
        "wall_s": [round(native["wall_s"], 1), round(other["wall_s"], 1)],
    }


USER_ENVIRONMENT = dict(os.environ)  # before binpick is imported here (its import pins this process)


def _run_child(args: argparse.Namespace, env_extra: dict[str, str], tape: Path) -> dict:
    """One taped run in a fresh process: binpick's pins off (BINPICK_NUMERICS=native) unless `env_extra`
    names a level, plus `env_extra`."""
    env = {"MUJOCO_GL": "egl", **USER_ENVIRONMENT, "BINPICK_NUMERICS": "native", **env_extra}
    command = [
        sys.executable, __file__, "--child", str(tape), "--episodes", str(args.episodes),
        "--estimators", args.estimators, "--seed", str(args.seed),
    ]  # fmt: skip
    subprocess.run(command, env=env, check=True)
    with open(tape, "rb") as f:
        return pickle.load(f)


def pins(level: str) -> dict[str, str]:
    """What binpick sets for `level` in a fresh process: the environment its campaign workers start
    with (the rows come from them; a variable read at a process's start holds there)."""
    code = "import json, binpick.tasks.numerics as n; print(json.dumps(n.state()['set_by_binpick']))"
    env = {**USER_ENVIRONMENT, "BINPICK_NUMERICS": level}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return {"BINPICK_NUMERICS": level, **json.loads(out.stdout)}


def cost(args: argparse.Namespace) -> int:
    """`binpick bench` under each level's pins, the levels in turn `--repeats` times on this machine
    (each run's figures kept; the renderer takes each figure's best over the repeats)."""
    runs: dict[str, list[dict]] = {level: [] for level in (NATIVE, "x86-64-v3", "x86-64-v2")}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for level in runs:
                env = {"MUJOCO_GL": "egl", **USER_ENVIRONMENT, **(pins(level) if level != NATIVE else {})}
                env["BINPICK_NUMERICS"] = level
                out = Path(tmp) / f"{level}-{repeat}.json"
                command = [sys.executable, "-m", "binpick.tasks.cli", "bench", "--out", str(out)]
                subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
                runs[level].append(json.loads(out.read_text()))
                print(level, repeat, "done", flush=True)
    from binpick.tasks.provenance import provenance

    record = {"provenance": provenance(), "repeats": args.repeats, "levels": runs}
    if args.results is not None:
        args.results.write_text(json.dumps(record, indent=1) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=2, help="seeded bins per estimator (default: 2)")
    parser.add_argument("--estimators", default="oracle,ppf,matchu", help="default: oracle,ppf,matchu")
    parser.add_argument("--seed", type=int, default=0, help="episode e uses seed + e (default: 0)")
    parser.add_argument("--only", help="comma-separated imitation names (default: each, then all)")
    parser.add_argument("--results", type=Path, help="write the comparison (with provenance) here")
    parser.add_argument(
        "--cost",
        action="store_true",
        help="instead: `binpick bench` at each level (native, x86-64-v3, x86-64-v2), side by side",
    )
    parser.add_argument(
        "--repeats", type=int, default=2, help="with --cost: rounds of the levels (default: 2)"
    )
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        args.tape = args.child
        taped_run(args)
        return 0
    if args.cost:
        return cost(args)
    imitations = dict(IMITATIONS)
    imitations[ALL] = {k: v for env in IMITATIONS.values() for k, v in env.items()}
    if args.only:
        imitations = {k: v for k, v in imitations.items() if any(o in k for o in args.only.split(","))}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        native = _run_child(args, {}, Path(tmp) / "native.pkl")
        results["native, run again"] = compare(native, _run_child(args, {}, Path(tmp) / "again.pkl"))
        imitated_all = None
        for name, env in imitations.items():
            run = _run_child(args, env, Path(tmp) / f"{len(results)}.pkl")
            imitated_all = run if name == ALL else imitated_all
            results[name] = {"environment": env, **compare(native, run)}
            print(name, json.dumps(results[name]), flush=True)
        for level in ("x86-64-v3", "x86-64-v2"):
            env = pins(level)
            run = _run_child(args, env, Path(tmp) / f"{len(results)}.pkl")
            name = f"binpick's {level} pins"
            results[name] = {"environment": env, **compare(native, run)}
            if level == "x86-64-v2" and imitated_all is not None:
                results[f"binpick's {level} pins against {ALL}"] = compare(imitated_all, run)
            print(name, json.dumps(results[name]), flush=True)
    from binpick.tasks.provenance import provenance

    record = {
        "provenance": provenance(),
        "settings": {"episodes": args.episodes, "estimators": args.estimators, "seed": args.seed},
        "imitations": results,
    }
    print(json.dumps(record["imitations"], indent=1))
    if args.results is not None:
        args.results.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
