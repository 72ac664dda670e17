"""What a segmenter returns: detections, each a mask, the catalogue object it was identified as, and
how sure it is of both."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from binpick.objects.model import ObjectModel


@dataclass
class Detection:
    """One object found in a frame.

    `mask` is at camera resolution. `model` is the catalogue object it was identified as; `score` is the
    segment's confidence, `identity_score` the identification's (0..1, higher is surer), `runner_up` the
    next identities as (name, score), best first. `colour_scores` says how well the segment's colour
    alone matches each catalogue part (name -> 0..1; empty when the segmenter did not measure it).
    `instance_id` is set by ground-truth segmenters only.
    """

    mask: np.ndarray  # (H, W) bool
    model: ObjectModel
    score: float = 1.0
    identity_score: float = 1.0
    runner_up: tuple[tuple[str, float], ...] = ()
    instance_id: int | None = None
    colour_scores: dict[str, float] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def pixels(self) -> int:
        return int(np.count_nonzero(self.mask))


def label_image(detections: list[Detection], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32: 0 = background, k + 1 where detection k is (later detections do not overwrite)."""
    labels = np.zeros(shape, np.int32)
    for k in range(len(detections) - 1, -1, -1):
        labels[detections[k].mask] = k + 1
    return labels
