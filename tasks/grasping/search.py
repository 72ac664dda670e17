"""The one search every planner uses (jaw and suction grasps, pushes): candidates ranked best first by an
upper bound of their score, their clearance checked a chunk at a time only as far as the ranking needs,
then the first that no failure rules out and the arm reaches (`first_reachable`, for grasps; the push
planner walks `best_first` itself, asking the jaw's search where each push would leave the part)."""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from binpick.tasks.grasping.planner import Grasp, PlanResult


@dataclass(frozen=True)
class Ranking:
    """Candidates to search: their TCP poses, an upper bound of each score, and how to score them.

    `order` holds the candidates worth checking in descending `upper`; `gaps` gives the clearance of
    several candidates (below `min_clearance`: a collision); `score` the exact score at a clearance,
    never above `upper`."""

    poses: np.ndarray  # (N, 4, 4) T_world_tcp
    upper: np.ndarray  # (N,)
    order: Sequence[int]
    gaps: Callable[[list[int]], list[float]]
    score: Callable[[int, float], float]
    min_clearance: float
    chunk: int = 16


def best_first(ranking: Ranking) -> Iterator[tuple[float, int, float]]:
    """(score, k, gap) of the collision-free candidates in descending exact score (ties: lower k first),
    checking candidates in `ranking.order` a chunk at a time, only as far as the ranking needs."""
    heap: list[tuple[float, int, float]] = []
    order, upper, i = ranking.order, ranking.upper, 0
    while i < len(order) or heap:
        bound = upper[order[i]] if i < len(order) else -np.inf
        while heap and -heap[0][0] > bound:
            negative, k, gap = heapq.heappop(heap)
            yield -negative, k, gap
        if i >= len(order):
            continue
        ks = [int(k) for k in order[i : i + ranking.chunk]]
        i += ranking.chunk
        for k, gap in zip(ks, ranking.gaps(ks), strict=True):
            if gap >= ranking.min_clearance:
                heapq.heappush(heap, (-ranking.score(k, gap), k, gap))


def poses_near(a: np.ndarray, b: np.ndarray, distance: float = 0.015, angle_deg: float = 15.0) -> bool:
    """Whether two poses (4x4) are within `distance` and `angle_deg` of each other."""
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2
    return bool(np.linalg.norm(a[:3, 3] - b[:3, 3]) < distance and cos > np.cos(np.radians(angle_deg)))


def first_reachable(
    result: PlanResult,
    ranking: Ranking,
    make: Callable[[int, float, float], Grasp],
    reachable: Callable[[Grasp], bool],
    ruled_out: Callable[[int], bool],
    failed: list[np.ndarray],
    max_checks: int,
) -> int:
    """Walk the ranking's collision-free candidates best first (counted in `result.collision_free`) and
    put the first the arm reaches into `result.grasp`; a candidate `ruled_out` (its annotation failed here) or near a
    pose in `failed` (one that failed, or that the arm did not reach: its variants are skipped) is not
    checked. Stops after `max_checks` IK checks; returns how many were made."""
    checks, poses = 0, ranking.poses
    for total, k, gap in best_first(ranking):
        result.collision_free += 1
        if checks >= max_checks:
            break
        if ruled_out(k) or any(poses_near(poses[k], p) for p in failed):
            continue
        checks += 1
        grasp = make(k, total, gap)
        if reachable(grasp):
            result.grasp = grasp
            return checks
        failed.append(poses[k])
    return checks


def refusal(result: PlanResult, checks: int, collides: str, grasps: str, sensed: bool) -> PlanResult:
    """`result` failed with why no grasp was taken: every candidate `collides` (a phrase, completed by
    what the obstacles were: `sensed` ones or the known objects), the failure memory ruled out every
    collision-free one, or the arm reached none of the `checks` best `grasps`."""
    if result.collision_free == 0:
        return result.fail(f"{collides} {'the objects the camera sees' if sensed else 'other objects'}")
    if checks == 0:
        return result.fail(
            f"the {result.collision_free} collision-free {grasps} are all like ones that already failed here"
        )
    return result.fail(f"none of the {checks} best distinct collision-free {grasps} is reachable")
