"""`binpick bench`: the testbed's speed and the estimators' accuracy side by side, in one run on one
machine: scene build + settle, capture, per-estimator latency (median, p90) and BOP AR on the same
targets, and the wall time of a pick attempt. Ratios are against `fpfh`."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

MIN_VISIB_FRACT = 0.1


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="measure scene build, capture, estimator latency and AR, and pick wall time side by side",
        description=__doc__,
    )
    parser.add_argument("--scenes", type=int, default=6, help="seeded test scenes for the estimators")
    parser.add_argument("--objects", type=int, default=5, help="objects per scene")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument(
        "--estimators", default="fpfh,ppf,matchu-fast,matchu,oracle", help="comma-separated specs"
    )
    parser.add_argument("--picks", type=int, default=30, help="pick attempts (oracle in the loop) to time")
    parser.add_argument(
        "--planner", choices=("sensed", "privileged"), default="sensed", help="the pick attempts' planner"
    )
    parser.add_argument(
        "--catalogue",
        default=None,
        help="scenes of your parts for the estimators instead of the test split (mesh folder, .toml, bop:DIR)",
    )
    parser.add_argument(
        "--segmenter",
        default="learned",
        help="what finds the objects in the pick attempts (gt: ground truth)",
    )
    parser.add_argument("--out", type=Path, default=Path("bench.json"))
    parser.set_defaults(func=run)


def _stats(values: list[float]) -> dict:
    from binpick.tasks.campaign.summary import median, percentile

    return {"median_s": median(values), "p90_s": percentile(values, 0.9), "n": len(values)}


def machine() -> dict:
    """The run's provenance (`binpick.tasks.provenance`) with the GPU and the GL backend."""
    import torch

    from binpick.tasks.provenance import provenance

    return {
        **provenance(),
        "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "gl": os.environ.get("MUJOCO_GL", "egl"),
    }


def measure_sim(scenes: int, objects: int, seed: int, catalogue: str | None = None) -> tuple[dict, list]:
    """Build + settle and capture times; returns the captured scenes' targets for the estimators."""
    from binpick.sim import BinScene, SceneConfig

    builds, captures, targets = [], [], []
    for index in range(scenes):
        start = time.perf_counter()
        scene = BinScene(
            SceneConfig(num_objects=objects, split="test", catalogue=catalogue), seed=seed + index
        )
        builds.append(time.perf_counter() - start)
        scene.capture(visibility=False)  # the first frame uploads textures
        for _ in range(3):
            start = time.perf_counter()
            obs = scene.capture(visibility=False)
            captures.append(time.perf_counter() - start)
        obs = scene.capture(visibility=True)
        T_cam_world = np.linalg.inv(obs.T_world_cam)
        for instance in scene.instances:
            if instance.visib_fract.get("overhead", 0.0) >= MIN_VISIB_FRACT:
                model = scene.object_models[instance.instance_id - 1]
                targets.append(
                    (obs, instance.instance_id, model, T_cam_world @ scene.object_pose(instance.instance_id))
                )
        scene.close()
    return {"build_and_settle": _stats(builds), "capture": _stats(captures)}, targets


def measure_estimator(spec: str, targets: list) -> dict:
    from binpick.perception.estimator import EstimatorRef
    from binpick.perception.metrics import ErrorContext, pose_errors, recall_scores
    from binpick.perception.runner import estimate_target
    from binpick.perception.types import Target

    estimator = EstimatorRef.parse(spec).create()
    contexts: dict[str, ErrorContext] = {}
    latencies, errors = [], []
    for obs, instance_id, model, T_true in targets:
        target = Target(obs.mask == instance_id, model, T_cam_obj_true=T_true)
        estimate, elapsed, _ = estimate_target(estimator, obs, target)
        latencies.append(elapsed)
        if estimate is None:
            errors.append(None)
            continue
        context = contexts.setdefault(model.name, ErrorContext.for_model(model))
        errors.append(pose_errors(estimate.T_cam_obj, T_true, context, obs.K, obs.depth))
    scores = recall_scores(errors)
    return {"latency": _stats(latencies), "ar": scores.ar, "add_01d": scores.add_01d, "targets": scores.count}


def measure_picks(attempts: int, seed: int, planner: str = "sensed", segmenter: str = "learned") -> dict:
    """Wall time of pick attempts with the oracle in the loop, episodes as a campaign runs them, and the
    segmenter's time per frame."""
    from binpick.tasks.campaign import CampaignConfig
    from binpick.tasks.campaign.episode import close_cells, run_episode

    config = CampaignConfig.of(
        estimators=("oracle",), seed=seed, objects=3, overlay_episodes=0, planner=planner, segmenter=segmenter
    )
    rows: list[dict] = []
    episode = 0
    while len(rows) < attempts:
        rows += run_episode(config, "oracle", episode)
        episode += 1
    close_cells()
    walls = [r["wall_time"] for r in rows if "wall_time" in r]
    return {
        "planner": planner,
        "segmenter": segmenter,
        "attempt": _stats(walls),
        "segmenter_frame": _stats([r["segmenter_runtime"] for r in rows if "segmenter_runtime" in r]),
        "success_rate": sum(bool(r.get("is_success")) for r in rows) / len(rows),
    }


def _fmt(x: float | None, unit: str = " s") -> str:
    return "-" if x is None else f"{x:.3f}{unit}"


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    specs = [s.strip() for s in args.estimators.split(",") if s.strip()]
    steps = tqdm(total=2 + len(specs), desc="bench", unit="step")
    steps.set_postfix_str("scenes")
    sim, targets = measure_sim(args.scenes, args.objects, args.seed, args.catalogue)
    steps.update(1)
    estimators = {}
    for spec in specs:
        steps.set_postfix_str(spec)
        estimators[spec] = measure_estimator(spec, targets)
        steps.update(1)
    steps.set_postfix_str("picks")
    picks = measure_picks(args.picks, args.seed, args.planner, args.segmenter)
    steps.update(1)
    steps.close()
    result = {
        "machine": machine(),
        "settings": vars(args) | {"out": str(args.out), "func": None},
        "sim": sim,
        "estimators": estimators,
        "pick": picks,
    }
    result["settings"].pop("func")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(table(result))
    print(f"\nwritten to {args.out}")
    return 0


def table(result: dict) -> str:
    """The bench as a Markdown table with ratios against fpfh (latency: x times fpfh's median)."""
    m = result["machine"]
    lines = [
        f"Machine: {m['cpu']} ({m.get('isa', '?')}), {m['cores']} cores, GPU: {m['gpu'] or 'none'}, "
        f"MuJoCo {m['packages']['mujoco']}, torch {m['packages']['torch']}",
        "",
    ]
    lines += [
        "| what | median | p90 | AR | ADD(-S)-0.1d | latency vs fpfh | AR vs fpfh |",
        "|---|---|---|---|---|---|---|",
    ]
    sim = result["sim"]
    build, capture = sim["build_and_settle"], sim["capture"]
    objects = result["settings"]["objects"]
    lines.append(
        f"| scene build + settle ({objects} objects) | {_fmt(build['median_s'])} | {_fmt(build['p90_s'])} |||||"
    )
    lines.append(
        f"| capture RGB + depth + mask | {_fmt(capture['median_s'])} | {_fmt(capture['p90_s'])} |||||"
    )
    reference = result["estimators"].get("fpfh")
    for spec, e in result["estimators"].items():
        lat = e["latency"]
        ratio = ar_ratio = ""
        if reference and reference["latency"]["median_s"]:
            ratio = f"{lat['median_s'] / reference['latency']['median_s']:.2f}x"
        if reference and reference["ar"]:
            ar_ratio = f"{e['ar'] / reference['ar']:.2f}x"
        lines.append(
            f"| `{spec}` ({e['targets']} targets) | {_fmt(lat['median_s'])} | {_fmt(lat['p90_s'])} | {e['ar']:.3f} | "
            f"{e['add_01d']:.3f} | {ratio} | {ar_ratio} |"
        )
    pick = result["pick"]
    lines.append(
        f"| pick attempt, oracle in the loop ({pick['attempt']['n']} attempts, {pick['success_rate']:.0%} success) | "
        f"{_fmt(pick['attempt']['median_s'])} | {_fmt(pick['attempt']['p90_s'])} | | | | |"
    )
    frame = pick.get("segmenter_frame")
    if frame and frame["n"]:
        lines.append(
            f"| segment + identify one frame (`{pick['segmenter']}`) | {_fmt(frame['median_s'])} | "
            f"{_fmt(frame['p90_s'])} | | | | |"
        )
    return "\n".join(lines)
