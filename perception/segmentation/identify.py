"""Which catalogue object is each segment? Its descriptor against every object's templates (best view),
then one-to-one assignment when the catalogue says how many copies of each object are in the bin."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from binpick.objects.model import ObjectModel
from binpick.perception.segmentation.descriptor import SegmentDescriptor
from binpick.perception.segmentation.templates import Templates, templates_for


@dataclass(frozen=True)
class IdentifyConfig:
    size_slack: float = 1.15  # a segment may be this much larger than its object's largest silhouette
    size_weight: float = 2.0  # score lost per unit of relative excess size
    # Shape: per view, the log-ratios of the segment's surface shape (SegmentDescriptor.shape) to the
    # view's, weighted by this (0: colour and size alone) ...
    shape_weight: float = 1.0
    shape_floor: float = 0.01  # m added to every shape figure: a flat part's depth relief is noise
    # ... a segment smaller than the view counting this much of its ratio (occlusion shrinks it), and
    # the mismatch capped: a merged or split segment's shape says little, and colour keeps its say
    occluded_discount: float = 0.3
    shape_cap: float = 0.3
    assign: bool = True  # one segment per catalogue copy while copies last


def similarity(segment: SegmentDescriptor, templates: Templates, config: IdentifyConfig) -> float:
    """The best view's Bhattacharyya coefficient of colour less its shape mismatch (the segment's
    observed surface against the view's: a part of one colour is told apart by its shape), less a
    penalty for a segment larger than the object can look in any view."""
    per_view = colour_match(segment, templates)
    if config.shape_weight:
        floor = config.shape_floor
        ratio = np.log((segment.shape[None] + floor) / (templates.shape + floor))
        mismatch = np.where(ratio > 0, ratio, -config.occluded_discount * ratio).sum(axis=1)
        per_view = per_view - config.shape_weight * np.minimum(mismatch, config.shape_cap)
    limit = templates.max_extents * config.size_slack
    excess = np.maximum(segment.extents / np.maximum(limit, 1e-6) - 1.0, 0.0)
    return float(per_view.max()) - config.size_weight * float(excess.sum())


def colour_match(segment: SegmentDescriptor, templates: Templates) -> np.ndarray:
    """(V,) per template view: the Bhattacharyya coefficient of the segment's colour histogram and the
    view's."""
    return np.sqrt(templates.colour * segment.colour[None]).sum(axis=1)


def colour_scores(
    segments: Sequence[SegmentDescriptor], catalogue: Sequence[ObjectModel]
) -> list[dict[str, float]]:
    """How well each segment's colour alone matches each part: its best view's `colour_match` (name ->
    0..1), the part of the identity score that size and shape do not move."""
    templates = {m.name: templates_for(m) for m in {m.name: m for m in catalogue}.values()}
    return [{name: float(colour_match(s, t).max()) for name, t in templates.items()} for s in segments]


def colour_likeness(a: ObjectModel, b: ObjectModel) -> float:
    """How alike two objects look in colour: the Bhattacharyya coefficient of their templates' mean
    colour histograms (1: colour cannot tell them apart, as for plain parts of one metal)."""
    mean_a, mean_b = (templates_for(m).colour.mean(axis=0) for m in (a, b))
    return float(np.sqrt(mean_a * mean_b).sum())


def identify(
    segments: Sequence[SegmentDescriptor],
    catalogue: Sequence[ObjectModel],
    config: IdentifyConfig | None = None,
) -> list[tuple[ObjectModel, float, tuple[tuple[str, float], ...]]]:
    """(object, score, runner-ups: every other part, best first) per segment. With `assign`, segments
    are matched one-to-one to the catalogue's copies (Hungarian, best total similarity); segments
    beyond the copies take their best."""
    config = config or IdentifyConfig()
    distinct: dict[str, ObjectModel] = {}
    for model in catalogue:
        distinct.setdefault(model.name, model)
    models = list(distinct.values())
    templates = [templates_for(m) for m in models]
    scores = np.array([[similarity(s, t, config) for t in templates] for s in segments]).reshape(
        len(segments), len(models)
    )
    best = scores.argmax(axis=1) if len(models) else np.zeros(len(segments), int)
    choice = best.copy()
    if config.assign and len(segments):
        counts = Counter(m.name for m in catalogue)
        columns = [j for j, m in enumerate(models) for _ in range(counts[m.name])]
        rows, cols = linear_sum_assignment(-scores[:, columns])
        for r, c in zip(rows, cols, strict=True):
            choice[r] = columns[c]
    results = []
    for i in range(len(segments)):
        order = np.argsort(-scores[i])
        runner_up = tuple((models[j].name, float(scores[i, j])) for j in order if j != choice[i])
        results.append((models[choice[i]], float(scores[i, choice[i]]), runner_up))
    return results
