"""Scoring BOP results against a BOP dataset: per-object and overall AR, ADD(-S)-0.1d and latency."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from binpick.perception.metrics import ErrorContext, PoseErrors, pose_errors, recall_scores
from binpick.perception.runner import MIN_VISIB_FRACT, ResultRow


@dataclass
class ObjectScore:
    name: str
    targets: int
    estimated: int
    ar_vsd: float
    ar_mssd: float
    ar_mspd: float
    ar: float
    add_01d: float
    median_time: float | None
    p90_time: float | None

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class ScoreReport:
    overall: ObjectScore
    per_object: dict[int, ObjectScore] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "overall": self.overall.as_dict(),
            "per_object": {str(k): v.as_dict() for k, v in self.per_object.items()},
        }


def _summary(name: str, errors: list[PoseErrors | None], times: list[float], width: int) -> ObjectScore:
    recall = recall_scores(errors, image_width=width)
    return ObjectScore(
        name=name,
        targets=len(errors),
        estimated=sum(e is not None for e in errors),
        ar_vsd=recall.ar_vsd,
        ar_mssd=recall.ar_mssd,
        ar_mspd=recall.ar_mspd,
        ar=recall.ar,
        add_01d=recall.add_01d,
        median_time=float(np.median(times)) if times else None,
        p90_time=float(np.percentile(times, 90)) if times else None,
    )


def score_results(dataset, rows: list[ResultRow], progress: bool = True) -> ScoreReport:
    """Match estimates to ground-truth instances (greedy by score, per image and object) and score them.

    Targets are the instances with visib_fract >= 0.1; a target without a matching estimate is a miss.
    """
    by_image: dict[tuple[int, int, int], list[ResultRow]] = defaultdict(list)
    for row in rows:
        by_image[(row.scene_id, row.im_id, row.obj_id)].append(row)
    contexts: dict[int, ErrorContext] = {}
    errors: dict[int, list[PoseErrors | None]] = defaultdict(list)
    times: dict[int, list[float]] = defaultdict(list)
    width = 640
    for scene_id, im_id in tqdm(list(dataset.images()), desc="scoring", unit="img", disable=not progress):
        obs, truths = dataset.load(scene_id, im_id)
        width = obs.width
        targets = [t for t in truths if t.visib_fract is None or t.visib_fract >= MIN_VISIB_FRACT]
        for obj_id in sorted({t.obj_id for t in targets}):
            instances = [t for t in targets if t.obj_id == obj_id]
            if obj_id not in contexts:
                contexts[obj_id] = ErrorContext.for_model(dataset.model(obj_id))
            context = contexts[obj_id]
            estimates = sorted(by_image.get((scene_id, im_id, obj_id), []), key=lambda r: -r.score)[
                : len(instances)
            ]
            unmatched = list(instances)
            for estimate in estimates:
                candidates = [
                    pose_errors(estimate.T_cam_obj, t.T_cam_obj, context, obs.K, obs.depth) for t in unmatched
                ]
                best = int(np.argmin([c.mssd for c in candidates]))
                errors[obj_id].append(candidates[best])
                unmatched.pop(best)
                if estimate.time >= 0:
                    times[obj_id].append(estimate.time)
            errors[obj_id].extend([None] * len(unmatched))
    per_object = {
        obj_id: _summary(dataset.names.get(obj_id, str(obj_id)), errs, times[obj_id], width)
        for obj_id, errs in sorted(errors.items())
    }
    all_errors = [e for errs in errors.values() for e in errs]
    all_times = [t for ts in times.values() for t in ts]
    return ScoreReport(overall=_summary("all", all_errors, all_times, width), per_object=per_object)


def format_report(report: ScoreReport) -> str:
    """A table per object, then the overall line, ending with `AR <value>`."""
    columns = [
        ("obj", 4),
        ("name", -24),
        ("n", 4),
        ("est", 4),
        ("AR_VSD", 7),
        ("AR_MSSD", 7),
        ("AR_MSPD", 7),
        ("AR", 6),
        ("ADD.1d", 6),
        ("med s", 6),
    ]
    lines = [" ".join(f"{name:<{-w}s}" if w < 0 else f"{name:>{w}s}" for name, w in columns)]

    def line(key: str, score: ObjectScore) -> str:
        median = f"{score.median_time:6.3f}" if score.median_time is not None else "     -"
        return (
            f"{key:>4s} {score.name[:24]:24s} {score.targets:4d} {score.estimated:4d} {score.ar_vsd:7.3f} "
            f"{score.ar_mssd:7.3f} {score.ar_mspd:7.3f} {score.ar:6.3f} {score.add_01d:6.3f} {median}"
        )

    for obj_id, score in report.per_object.items():
        lines.append(line(str(obj_id), score))
    lines.append(line("all", report.overall))
    lines.append(f"AR {report.overall.ar:.4f}")
    return "\n".join(lines)
