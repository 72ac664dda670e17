"""Which object to pick next, decided from the observation alone (no ground truth)."""

from __future__ import annotations

from collections.abc import Iterable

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
