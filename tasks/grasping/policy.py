"""Which object to pick next, decided from the observation alone (no ground truth)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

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
# ... compared on both masks grown by this many pixels (~4 mm at the overhead camera): a thin part an
# attempt nudged still overlaps its earlier segment (traced: 12 mm pins a cup pressed off their crest
# rolled 3-5 mm, their plain masks' IoU fell under 0.5, and pins whose seals failed 6-8 times were never
# set aside). Two parts lying side by side are still told apart (two touching pins' grown masks: 0.25).
MATCH_GROWTH_PX = 4
# A declined segment is tried again once the bin changed near it: the depth within CHANGE_RADIUS_PX of
# the segment (8 cm at the overhead camera's ~1 mm a pixel: a neighbour's room, a push's reach) differs
# by more than CHANGE_DEPTH (5 sigma of the depth noise) on more than CHANGE_FRACTION of those pixels.
CHANGE_RADIUS_PX = 80
# A part whose grasps reached it and failed this many times where it lies (missed, slipped, no seal,
# dropped) is set aside for the rest of the bin: each retry already changes the grasp (GraspMemory),
# and a part that still fails is wedged or beyond the tool; the cell goes on with the others.
SET_ASIDE_AFTER = 3
CHANGE_DEPTH = 0.008
# At a dead end (every part in view declined or set aside, parts still there) the cell stirs the pile
# (`tasks.grasping.stir`); after this many stirs in a row with no pick between them, the episode ends.
STIRS_WITHOUT_PICK = 3
CHANGE_FRACTION = 0.005


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 0.0


def grown(mask: np.ndarray) -> np.ndarray:
    """A segment grown by MATCH_GROWTH_PX, as segments are compared across frames."""
    return ndimage.binary_dilation(mask, iterations=MATCH_GROWTH_PX)


def _same(a_grown: np.ndarray, b_grown: np.ndarray) -> bool:
    """Whether two grown segments (`grown`) are taken for the same object."""
    return _iou(a_grown, b_grown) >= SAME_OBJECT_IOU


def changed_near(mask: np.ndarray, before: np.ndarray, after: np.ndarray) -> bool:
    """Whether the depth image changed near a segment between two frames (see CHANGE_RADIUS_PX)."""
    near = ndimage.distance_transform_edt(~mask) <= CHANGE_RADIUS_PX
    seen_before, seen_after = near & (before > 0), near & (after > 0)
    both = seen_before & seen_after
    differs = np.count_nonzero(np.abs(after[both] - before[both]) > CHANGE_DEPTH)
    return differs + np.count_nonzero(seen_before != seen_after) > CHANGE_FRACTION * np.count_nonzero(near)


class AttemptMemory:
    """What a robot remembers between attempts, from its own segments and depth images only: how often
    it tried the object at a segment, and which segments' attempts left the bin unchanged (so trying them
    again would only repeat the attempt) while nothing near them changed since. Segments are matched
    across frames by the IoU of their grown masks (MATCH_GROWTH_PX)."""

    def __init__(self) -> None:
        self._tried: list[tuple[np.ndarray, int]] = []  # (grown segment, tries)
        self._declined: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []  # (+ the segment)
        self._failed: list[tuple[np.ndarray, int]] = []  # grasps that reached the part and failed
        self.set_aside_count = 0  # parts set aside so far (SET_ASIDE_AFTER)

    def tries(self, mask: np.ndarray) -> int:
        near = grown(mask)
        return max((n for m, n in self._tried if _same(m, near)), default=0)

    def failures(self, mask: np.ndarray) -> int:
        """How often a grasp reached the part at this segment and failed."""
        near = grown(mask)
        return max((n for m, n in self._failed if _same(m, near)), default=0)

    def set_aside(self, mask: np.ndarray) -> bool:
        """Whether the part at this segment failed SET_ASIDE_AFTER times: left for the rest of the bin."""
        return self.failures(mask) >= SET_ASIDE_AFTER

    def record_failure(self, mask: np.ndarray) -> None:
        """A grasp reached the part at `mask` and failed (call after `record`)."""
        near, count = grown(mask), self.failures(mask) + 1
        self._failed = [(m, n) for m, n in self._failed if not _same(m, near)] + [(near, count)]
        if count == SET_ASIDE_AFTER:
            self.set_aside_count += 1

    def declined(self, mask: np.ndarray) -> bool:
        near = grown(mask)
        return any(_same(m, near) for m, _, _ in self._declined)

    def record(self, mask: np.ndarray, left_bin_unchanged: bool, depth: np.ndarray | None = None) -> None:
        """An attempt on the segment `mask`, and the depth image after it (optional: without it, any
        change of the bin makes every declined segment worth another try)."""
        near = grown(mask)
        tries = self.tries(mask) + 1
        self._tried = [(m, n) for m, n in self._tried if not _same(m, near)] + [(near, tries)]
        if left_bin_unchanged:
            self._declined.append((near, mask, depth))
        else:
            self.bin_changed(depth)

    def bin_changed(self, depth: np.ndarray | None) -> None:
        """The bin changed (a pick, a push, a stir; `depth`: the frame after it): the declined segments
        near what changed are worth another try (all of them without `depth`)."""
        self._declined = [
            (m, segment, before)
            for m, segment, before in self._declined
            if before is not None and depth is not None and not changed_near(segment, before, depth)
        ]


@dataclass(frozen=True)
class FailedGrasp:
    """A grasp that reached the part and failed: where the hand was, and which of the model's grasps
    it was (`index` into the grasp set of the model named `model`; None where not known)."""

    T_world_tcp: np.ndarray
    index: int | None = None
    model: str = ""
    # suction: the hold margin it was planned with, when the part dropped (the next grasp wants more)
    dropped_at: float | None = None
    tool: str = ""  # the tool it was made with ("parallel", "suction")


def failed_indices(avoid: Iterable[FailedGrasp], model: str, tool: str) -> set[int]:
    """Which of the model's grasps for `tool` (by index into its grasp set) already failed on this
    segment (a failed grasp of unknown tool counts for every tool)."""
    return {g.index for g in avoid if g.index is not None and g.model == model and g.tool in ("", tool)}


class GraspMemory:
    """The grasps that failed once the hand reached the part (missed, slipped, no seal, dropped), by the
    segment they were planned on: the same grasp on the same object would most likely fail again, so
    the planner avoids them (a robot's memory of its own actions; matched as AttemptMemory matches). A grasp is
    the same by its pose or by the model's grasp it was: a missed grasp nudges the part, and the same
    contacts come back centimetres away."""

    def __init__(self) -> None:
        self._failed: list[tuple[np.ndarray, FailedGrasp]] = []

    def avoid(self, mask: np.ndarray) -> list[FailedGrasp]:
        near = grown(mask)
        return [grasp for m, grasp in self._failed if _same(m, near)]

    def record(self, mask: np.ndarray, grasp: FailedGrasp) -> None:
        self._failed.append((grown(mask), grasp))


STILL_IOU = 0.9  # a segment this close to the one a push was made on: the part did not move (~3 mm)
SAME_PUSH_COS = float(np.cos(np.radians(10)))  # pushes this close in direction (and of one kind) are one


@dataclass(frozen=True)
class PastPush:
    """A push the robot made: which way (unit, horizontal, world) and whether from the part's top."""

    direction: tuple[float, float]
    on_top: bool = False

    def same_as(self, direction: np.ndarray, on_top: bool) -> bool:
        return on_top == self.on_top and float(np.dot(self.direction, direction[:2])) >= SAME_PUSH_COS


class PushMemory:
    """The pushes made, by the segment they were made on. A part whose segment is still where it was
    when a push was made on it (IoU >= STILL_IOU) did not move: that push is not made again (the
    simulation predicted a motion the real contact did not give, e.g. fingertips slipping on a mug's
    rim). A part that moved is free to be pushed the same way again (pushes go a step at a time)."""

    def __init__(self) -> None:
        self._made: list[tuple[np.ndarray, PastPush]] = []

    def still(self, mask: np.ndarray) -> list[PastPush]:
        """The pushes made on this segment that left it where it is."""
        return [push for m, push in self._made if _iou(m, mask) >= STILL_IOU]

    def record(self, mask: np.ndarray, push: PastPush) -> None:
        self._made.append((mask, push))


def choose_detection(
    depth: np.ndarray, labels: np.ndarray, candidates: list[int], memory: AttemptMemory
) -> int:
    """The least-tried detection (index into the frame's detections), highest first among equals."""
    tries = {k: memory.tries(labels == k + 1) for k in candidates}
    fewest = min(tries.values())
    least = [k + 1 for k in candidates if tries[k] == fewest]
    return highest_first(depth, labels, least)[0] - 1
