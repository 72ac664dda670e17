"""Segmenter plug-ins that misbehave, loaded by import path in the campaign tests."""

from __future__ import annotations

import numpy as np

from binpick.perception.segmentation.types import Detection


class Raises:
    name = "raises"

    def segment(self, obs, catalogue):
        raise RuntimeError("weights not found")


class WrongShape:
    name = "wrong-shape"

    def segment(self, obs, catalogue):
        return [Detection(np.ones((10, 10), bool), catalogue[0])]
