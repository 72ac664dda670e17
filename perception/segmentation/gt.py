"""`gt`: the renderer's instance masks and identities. Ground truth, the upper bound: every report that
uses it says so."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from binpick.objects.model import ObjectModel
from binpick.perception.errors import SegmenterError
from binpick.perception.segmentation.types import Detection
from binpick.sim.observation import GroundTruth, Observation

MIN_PIXELS = 1


class GroundTruthSegmenter:
    """Every visible instance, identified by the renderer's name for it."""

    name = "gt"
    uses_ground_truth = True

    def __init__(self, min_pixels: int = MIN_PIXELS) -> None:
        self.min_pixels = int(min_pixels)

    def segment(
        self, obs: Observation, catalogue: Sequence[ObjectModel], truth: GroundTruth | None = None
    ) -> list[Detection]:
        if truth is None:
            raise SegmenterError("the gt segmenter needs the renderer's ground truth")
        by_name = {model.name: model for model in catalogue}
        detections = []
        for instance_id in truth.ids:
            mask = truth.mask == int(instance_id)
            name = truth.names.get(int(instance_id))
            if name not in by_name or np.count_nonzero(mask) < self.min_pixels:
                continue
            detections.append(Detection(mask, by_name[name], 1.0, 1.0, (), int(instance_id)))
        return detections
