"""Which object to pick next, decided from the observation alone (no ground truth)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

MIN_VISIBLE_PIXELS = 50


def highest_first(depth: np.ndarray, segmentation: np.ndarray, candidates: Iterable[int]) -> list[int]:
    """Instance ids ordered by the height of their visible top, highest first: the usual bin-picking
    order, since the object on top is the least covered and uncovers others when it goes. Instances
    with fewer than MIN_VISIBLE_PIXELS valid depth pixels go last, in id order. The camera looks down,
    so the highest point is the nearest valid depth reading (its 5th percentile, against noise)."""
    ranked, hidden = [], []
    for instance in candidates:
        values = depth[(segmentation == instance) & (depth > 0)]
        if len(values) < MIN_VISIBLE_PIXELS:
            hidden.append(instance)
        else:
            ranked.append((float(np.percentile(values, 5)), instance))
    return [instance for _, instance in sorted(ranked)] + sorted(hidden)


SAME_OBJECT_IOU = 0.5  # a segment this close to an earlier one is taken for the same object


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 0.0


class AttemptMemory:
    """What a robot remembers between attempts, from its own segments only: how often it tried the
    object at a segment, and which segments' attempts left the bin unchanged since it last changed (so
    trying them again would only repeat the attempt). Segments are matched across frames by IoU."""

    def __init__(self) -> None:
        self._tried: list[tuple[np.ndarray, int]] = []
        self._declined: list[np.ndarray] = []

    def tries(self, mask: np.ndarray) -> int:
        return max((n for m, n in self._tried if _iou(m, mask) >= SAME_OBJECT_IOU), default=0)

    def declined(self, mask: np.ndarray) -> bool:
        return any(_iou(m, mask) >= SAME_OBJECT_IOU for m in self._declined)

    def record(self, mask: np.ndarray, left_bin_unchanged: bool) -> None:
        self._tried = [(m, n) for m, n in self._tried if _iou(m, mask) < SAME_OBJECT_IOU] + [
            (mask, self.tries(mask) + 1)
        ]
        if left_bin_unchanged:
            self._declined.append(mask)
        else:
            self._declined.clear()


@dataclass(frozen=True)
class FailedGrasp:
    """A grasp that reached the part and failed: where the hand was, and which of the model's grasps
    it was (`index` into the grasp set of the model named `model`; None where not known)."""

    T_world_tcp: np.ndarray
    index: int | None = None
    model: str = ""


def failed_indices(avoid: Iterable[FailedGrasp], model: str) -> set[int]:
    """Which of the model's grasps (by index) already failed on this segment."""
    return {g.index for g in avoid if g.index is not None and g.model == model}


class GraspMemory:
    """The grasps that failed once the hand reached the part (missed, slipped, no seal, dropped), by the
    segment they were planned on: the same grasp on the same object would most likely fail again, so
    the planner avoids them (a robot's memory of its own actions; matched by segment IoU). A grasp is
    the same by its pose or by the model's grasp it was: a missed grasp nudges the part, and the same
    contacts come back centimetres away."""

    def __init__(self) -> None:
        self._failed: list[tuple[np.ndarray, FailedGrasp]] = []

    def avoid(self, mask: np.ndarray) -> list[FailedGrasp]:
        return [grasp for m, grasp in self._failed if _iou(m, mask) >= SAME_OBJECT_IOU]

    def record(self, mask: np.ndarray, grasp: FailedGrasp) -> None:
        self._failed.append((mask, grasp))


def choose_detection(
    depth: np.ndarray, labels: np.ndarray, candidates: list[int], memory: AttemptMemory
) -> int:
    """The least-tried detection (index into the frame's detections), highest first among equals."""
    tries = {k: memory.tries(labels == k + 1) for k in candidates}
    fewest = min(tries.values())
    least = [k + 1 for k in candidates if tries[k] == fewest]
    return highest_first(depth, labels, least)[0] - 1
