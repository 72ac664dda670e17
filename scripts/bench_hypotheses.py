"""Benchmark: how good the hypotheses are before MatchU's pose step chooses among them.

Run: .venv/bin/python scripts/bench_hypotheses.py [--split val] [--scenes 10] [--seed 3000]
     [--estimators matchu,matchu?sampling=distinct,ppf-verified] [--json runs/bench_hyp.json]

Per estimator, on the ground-truth masks of a held-out export (the same export `bench_estimators.py`
writes): the share of targets with at least one hypothesis within 0.1 d and within 0.2 d (ADD, the
smallest over the object's declared symmetries, d its diameter), the hypotheses per target, and for
the network's estimators the precision of its fine matches (the share whose model point, moved by the
true pose turned by the declared symmetry that fits best, lies within 0.05 d of its observed point).
`--split val` is for choosing; the test split is for final figures only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def closest_add(
    poses: list[np.ndarray], truth: np.ndarray, points: np.ndarray, symmetries: np.ndarray
) -> float:
    """The smallest ADD of any hypothesis to the true pose over the declared symmetries (metres)."""
    from binpick.perception.metrics import add

    return min(add(pose @ turn, truth, points) for pose in poses for turn in symmetries) if poses else np.inf


def fine_precision(model_pts, scene_pts, truth: np.ndarray, context, diameter: float) -> float:
    """Share of matches whose model point, moved by the true pose turned by the declared symmetry that
    fits best, lies within 0.05 d of its observed point."""
    best = 0.0
    for turn in context.symmetries:
        pose = truth @ turn
        moved = model_pts @ pose[:3, :3].T + pose[:3, 3]
        best = max(best, float(np.mean(np.linalg.norm(moved - scene_pts, axis=1) < 0.05 * diameter)))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--estimators", default="matchu,matchu?sampling=distinct,ppf-verified")
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=3000, help="first scene seed of the held-out export")
    parser.add_argument("--split", choices=("test", "val", "val-near-symmetric"), default="val")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_est"), help="where the export lives")
    parser.add_argument(
        "--json",
        type=Path,
        default=None,
        help="also write the figures (with provenance) into this file, beside other exports' (one entry each)",
    )
    args = parser.parse_args()

    from tqdm import tqdm

    from binpick.perception import Target, create
    from binpick.perception.estimator import parse_spec
    from binpick.perception.matchu.estimator import MatchUEstimator, PPFVerifiedEstimator
    from binpick.perception.metrics import ErrorContext
    from binpick.sim.bop import held_out_export
    from binpick.tasks.provenance import provenance

    started = provenance()  # the code and machine the figures come from, taken before they are measured
    dataset = held_out_export(args.out, args.split, args.scenes, args.seed, args.objects)
    root = dataset.root
    contexts: dict[int, ErrorContext] = {}
    figures = {}
    for spec in args.estimators.split(","):
        name, options = parse_spec(spec)
        estimator = create(name, **options)
        if not isinstance(estimator, MatchUEstimator):
            raise SystemExit(f"{spec}: only MatchU's estimators and ppf-verified expose their hypotheses")
        closest, counts, precisions = [], [], []
        for scene_id, im_id in tqdm(list(dataset.images()), desc=spec, unit="img"):
            obs, truths = dataset.load(scene_id, im_id)
            for truth in truths:
                if truth.visib_fract is not None and truth.visib_fract < 0.1:
                    continue
                model = dataset.model(truth.obj_id)
                context = contexts.setdefault(truth.obj_id, ErrorContext.for_model(model))
                target = Target(obs.mask == truth.instance_id, model, truth.obj_id)
                prepared_inputs = estimator.prepare(obs, target)
                if prepared_inputs is None:
                    closest.append(np.inf)
                    counts.append(0)
                    continue
                inputs, prepared, rng = prepared_inputs
                poses = estimator.propose(obs, target, inputs, prepared, rng)
                closest.append(
                    closest_add(poses, truth.T_cam_obj, context.points, context.symmetries) / model.diameter
                )
                counts.append(len(poses))
                if not isinstance(estimator, PPFVerifiedEstimator):
                    model_pts, scene_pts, _ = estimator.matches(inputs, prepared)
                    if len(model_pts):  # the best of the declared symmetries: a turned match is no error
                        precisions.append(
                            fine_precision(model_pts, scene_pts, truth.T_cam_obj, context, model.diameter)
                        )
        closest_d = np.array(closest)
        figures[spec] = {
            "targets": len(closest_d),
            "hit_0.1d": float(np.mean(closest_d <= 0.1)),
            "hit_0.2d": float(np.mean(closest_d <= 0.2)),
            "hypotheses_mean": float(np.mean(counts)),
            "fine_precision_0.05d": float(np.mean(precisions)) if precisions else None,
        }
    print(f"\nhypotheses on the {args.split} export {root} (ground-truth masks)")
    print(
        f"{'estimator':28s} {'targets':>7s} {'hit 0.1d':>9s} {'hit 0.2d':>9s} {'hyp/target':>10s} {'fine prec':>9s}"
    )
    for spec, f in figures.items():
        precision = "-" if f["fine_precision_0.05d"] is None else f"{f['fine_precision_0.05d']:.3f}"
        print(
            f"{spec:28s} {f['targets']:7d} {f['hit_0.1d']:9.3f} {f['hit_0.2d']:9.3f} {f['hypotheses_mean']:10.1f} {precision:>9s}"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        exports = json.loads(args.json.read_text())["exports"] if args.json.exists() else {}
        exports[root.name] = {"provenance": started, "export": str(root), "figures": figures}
        args.json.write_text(json.dumps({"exports": exports}, indent=1) + "\n")


if __name__ == "__main__":
    main()
