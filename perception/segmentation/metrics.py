"""Segmentation and identification scores: AP at IoU 0.5 (COCO's 101-point interpolation), the mean
IoU of matched masks, and how often a matched segment was given the right object.

Ground-truth instances below the visibility floor (BOP's 10 %) are neither required nor penalised: a
segment that matches one is ignored, as COCO does with its "crowd" regions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

IOU_THRESHOLD = 0.5


@dataclass
class ImageMatch:
    """One image's predictions against its ground truth."""

    scores: np.ndarray  # (P,) per prediction
    true_positive: np.ndarray  # (P,) bool
    ignored: np.ndarray  # (P,) bool: matched an instance below the visibility floor
    matched_gt: np.ndarray  # (P,) instance id or 0
    ious: np.ndarray  # (P,) IoU with the matched instance (0 when none)
    n_required: int  # ground-truth instances at or above the visibility floor


def iou_matrix(pred: list[np.ndarray], gt: list[np.ndarray]) -> np.ndarray:
    if not pred or not gt:
        return np.zeros((len(pred), len(gt)))
    P = np.stack([p.ravel() for p in pred]).astype(np.float32)
    G = np.stack([g.ravel() for g in gt]).astype(np.float32)
    inter = P @ G.T
    union = P.sum(1)[:, None] + G.sum(1)[None] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def match_image(
    pred_masks: list[np.ndarray],
    scores: np.ndarray,
    gt_mask: np.ndarray,
    required: set[int],
    threshold: float = IOU_THRESHOLD,
) -> ImageMatch:
    """Greedy matching by score (COCO): each prediction takes the unmatched instance it overlaps most,
    if the IoU reaches `threshold`. `gt_mask` holds instance ids; `required` are those that count."""
    ids = [int(i) for i in np.unique(gt_mask) if i != 0]
    gts = [gt_mask == i for i in ids]
    ious = iou_matrix(pred_masks, gts)
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    n = len(pred_masks)
    tp, ignored = np.zeros(n, bool), np.zeros(n, bool)
    matched, best = np.zeros(n, np.int64), np.zeros(n)
    taken: set[int] = set()
    for p in order:
        if not ids:
            break
        candidates = [j for j in range(len(ids)) if j not in taken]
        if not candidates:
            break
        j = max(candidates, key=lambda j: ious[p, j])
        if ious[p, j] < threshold:
            continue
        taken.add(j)
        matched[p], best[p] = ids[j], ious[p, j]
        if ids[j] in required:
            tp[p] = True
        else:
            ignored[p] = True
    return ImageMatch(np.asarray(scores, np.float64), tp, ignored, matched, best, len(required & set(ids)))


def average_precision(matches: list[ImageMatch]) -> float:
    """AP over all images at the matching's IoU threshold (101-point interpolated precision)."""
    n_required = sum(m.n_required for m in matches)
    if n_required == 0:
        return float("nan")
    scores = np.concatenate([m.scores[~m.ignored] for m in matches]) if matches else np.zeros(0)
    tps = np.concatenate([m.true_positive[~m.ignored] for m in matches]) if matches else np.zeros(0, bool)
    order = np.argsort(-scores, kind="stable")
    tps = tps[order]
    cum_tp = np.cumsum(tps)
    precision = cum_tp / np.arange(1, len(tps) + 1)
    recall = cum_tp / n_required
    for k in range(len(precision) - 2, -1, -1):  # precision envelope
        precision[k] = max(precision[k], precision[k + 1])
    ap = 0.0
    for r in np.linspace(0, 1, 101):
        above = np.nonzero(recall >= r)[0]
        ap += precision[above[0]] if len(above) else 0.0
    return float(ap / 101)


@dataclass
class SegmentationScores:
    """Everything the docs and the benchmarks report for a segmenter."""

    ap50: float
    mean_iou: float  # of matched, required instances
    recall: float  # required instances matched at IoU 0.5
    identification: float = float("nan")  # matched segments given the right object
    images: int = 0
    instances: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "ap50": self.ap50,
            "mean_iou": self.mean_iou,
            "recall": self.recall,
            "identification": self.identification,
            "images": self.images,
            "instances": self.instances,
            **self.extra,
        }


def summarise(matches: list[ImageMatch], identity_hits: list[bool] | None = None) -> SegmentationScores:
    n_required = sum(m.n_required for m in matches)
    matched_ious = np.concatenate([m.ious[m.true_positive] for m in matches]) if matches else np.zeros(0)
    hits = identity_hits or []
    return SegmentationScores(
        ap50=average_precision(matches),
        mean_iou=float(matched_ious.mean()) if len(matched_ious) else float("nan"),
        recall=len(matched_ious) / n_required if n_required else float("nan"),
        identification=float(np.mean(hits)) if hits else float("nan"),
        images=len(matches),
        instances=n_required,
    )
