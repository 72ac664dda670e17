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


class Sleeps:
    """Hangs in Python on every frame (a camera driver that never answers)."""

    name = "sleeps"

    def segment(self, obs, catalogue):
        import time

        time.sleep(3600)


class HangsInPrepare:
    """Hangs building its templates, where no signal reaches it: only the watchdog ends it."""

    name = "hangs-in-prepare"

    def prepare(self, catalogue):
        import signal
        import time

        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(3600)

    def segment(self, obs, catalogue):
        return []


class OneBox:
    """One detection, a fixed 20 x 30 pixel box, identified as the catalogue's first part."""

    name = "one-box"

    def segment(self, obs, catalogue):
        mask = np.zeros(obs.depth.shape, bool)
        mask[100:120, 200:230] = True
        return [Detection(mask, catalogue[0])]


class TruthAndAGhost:
    """The renderer's detections (ground truth) plus a ghost: a fixed 20 x 20 pixel box in the image's
    corner, identified as the catalogue's first part, that covers no part (a false detection that stays
    when the bin is empty)."""

    name = "truth-and-a-ghost"
    uses_ground_truth = True

    def segment(self, obs, catalogue, truth=None):
        from binpick.perception.segmentation.gt import GroundTruthSegmenter

        found = GroundTruthSegmenter().segment(obs, catalogue, truth=truth)
        mask = np.zeros(obs.depth.shape, bool)
        mask[4:24, 4:24] = True
        return [*found, Detection(mask & (truth.mask == 0), catalogue[0], 0.5, 0.5)]
