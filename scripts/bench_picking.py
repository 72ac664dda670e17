"""Benchmark: grasp success of the first attempt on every object of seeded test scenes, for the oracle
and the noisy oracle at several noise levels (success vs. pose error), and wall time per attempt.

Run: .venv/bin/python scripts/bench_picking.py [--scenes 50] [--objects 5] [--levels 0,5,10,20]
     [--planner sensed|privileged] [--segmenter gt|learned]
The default segmenter is `gt` (the renderer's masks: this measures the grasp stack, not the segmenter).
A level L perturbs the true pose by L degrees about a random axis and L millimetres in a random direction.
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument(
        "--levels", default="0,5,10,20", help="noise levels (deg and mm); 0 = the exact oracle"
    )
    parser.add_argument("--estimator", default=None, help="benchmark this estimator instead of the oracles")
    parser.add_argument(
        "--order",
        choices=("highest", "id"),
        default="highest",
        help="pick order: highest detected object first (tasks.grasping.policy.highest_first) or detection order",
    )
    parser.add_argument("--segmenter", default="gt", help="what finds the objects (gt: ground truth)")
    parser.add_argument(
        "--push",
        action="store_true",
        help="push a part no grasp reaches (a push then counts as that part's first attempt); "
        "default: no pushes, so the figure is the first grasp's",
    )
    parser.add_argument(
        "--planner", choices=("sensed", "privileged"), default="sensed", help="what grasps are planned around"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench_picking.json"))
    args = parser.parse_args()

    from binpick.tasks.cell import PickCell, scene_seed
    from binpick.tasks.grasping.policy import AttemptMemory, highest_first
    from binpick.tasks.settings import PickSettings

    runs = []
    if args.estimator:
        runs.append((args.estimator, {}))
    else:
        for level in (float(x) for x in args.levels.split(",")):
            runs.append(
                ("oracle", {})
                if level == 0
                else ("oracle-noisy", {"rotation_deg": level, "translation_mm": level})
            )
    results = {}
    settings = PickSettings(
        objects=args.objects,
        max_attempts=args.objects,
        planner=args.planner,
        segmenter=args.segmenter,
        push=args.push,
    )
    for name, options in runs:
        cell = PickCell()  # the pick engine, driven directly
        estimator, segmenter = cell.estimator(name, options), cell.segmenter(args.segmenter)
        reasons: collections.Counter = collections.Counter()
        walls, successes, attempts = [], 0, 0
        errors: dict[str, list[float]] = {"rotation_deg": [], "translation_mm": [], "mssd_mm": []}
        start = time.perf_counter()
        for scene in range(args.scenes):
            cell.reset(settings, scene_seed(args.seed + scene), estimator, segmenter)
            memory = AttemptMemory()
            while True:  # the first attempt on each detected object, in the chosen order
                detections = cell.detections
                candidates = [k for k, d in enumerate(detections) if memory.tries(d.mask) == 0]
                if not candidates:
                    break
                if args.order == "highest":
                    labels = [k + 1 for k in candidates]
                    index = highest_first(cell.last_observation.depth, cell.labels, labels)[0] - 1
                else:
                    index = candidates[0]
                mask = detections[index].mask
                step = cell.act(index)
                info, reward = step.as_row(), float(step.is_success)
                memory.record(mask, info.get("bin_unchanged", False))
                reasons[info["reason"]] += 1
                for key, values in errors.items():
                    if key in info.get("pose_errors", {}):
                        values.append(float(info["pose_errors"][key]))
                walls.append(info["wall_time"])
                successes += int(reward)
                attempts += 1
                if not cell.detections or cell.attempts >= cell.max_attempts:
                    break
        cell.close()
        label = (
            name if not options else f"{name} {options['rotation_deg']:g}deg/{options['translation_mm']:g}mm"
        )
        planned = attempts - reasons["no_reachable_grasp"] - reasons["no_estimate"]
        results[label] = {
            "attempts": attempts,
            "success_rate": successes / max(attempts, 1),
            "success_rate_when_planned": successes / max(planned, 1),
            "reasons": dict(reasons),
            "median_pose_error": {k: statistics.median(v) if v else None for k, v in errors.items()},
            "median_wall_s": statistics.median(walls) if walls else None,
            "p90_wall_s": sorted(walls)[int(0.9 * (len(walls) - 1))] if walls else None,
            "total_s": time.perf_counter() - start,
        }
        r = results[label]
        print(
            f"{label:28s} success {r['success_rate']:.1%} of {attempts} (when a grasp was planned: "
            f"{r['success_rate_when_planned']:.1%}); median {r['median_wall_s']:.2f} s/attempt; {dict(reasons)}",
            flush=True,
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
