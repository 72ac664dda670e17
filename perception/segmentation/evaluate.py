"""Scoring a segmenter on seeded rendered bins: AP50 and mean IoU of the masks of objects >= 10 %
visible, identification accuracy of the matched segments, and the time per frame (segmentation and
identification together), at camera resolution."""

from __future__ import annotations

import statistics
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from binpick.perception.segmentation.metrics import match_image, summarise
from binpick.perception.segmentation.segmenter import Segmenter, segment_frame

MIN_VISIB_FRACT = 0.1


@dataclass(frozen=True)
class BinSet:
    """Which bins: `scenes` seeded bins of `objects` objects of `split` (seeds seed, seed + 1, ...) in the
    `bin` preset."""

    split: str = "test"
    scenes: int = 20
    objects: int = 5
    seed: int = 4000
    bin: str = "tray"  # the bin preset (sim.config.BIN_PRESETS)
    catalogue: str | None = None  # a user's parts (objects.catalogue) instead of `split`
    object_names: tuple[str, ...] | None = None  # exactly these objects in every bin (copies repeat a name)


def score_segmenter(segmenter: Segmenter, bins: BinSet, progress: bool = True) -> dict:
    """Figures of one segmenter on the bins (the catalogue of each bin is its manifest)."""
    from binpick.sim import BinConfig, BinScene, SceneConfig

    matches, identity_hits, seconds = [], [], []
    confusions: Counter[tuple[str, str]] = Counter()  # (true name, identified as) of wrong identities
    for k in tqdm(range(bins.scenes), desc=f"segmenter {segmenter.name}", unit="bin", disable=not progress):
        config = SceneConfig(
            num_objects=bins.objects,
            split=bins.split,
            pickable_only=True,
            bin=BinConfig.preset(bins.bin),
            catalogue=bins.catalogue,
            object_names=bins.object_names,
        )
        with BinScene(config, seed=bins.seed + k) as scene:
            capture = scene.capture()
            catalogue = list(scene.object_models)
            prepare = getattr(segmenter, "prepare", None)
            if prepare is not None:  # templates are built once per object, not per frame: not timed
                prepare(catalogue)
            start = time.perf_counter()
            detections = segment_frame(segmenter, capture, catalogue)
            seconds.append(time.perf_counter() - start)
            visib = {i.instance_id: i.visib_fract.get("overhead", 0.0) for i in scene.instances}
            required = {i for i, v in visib.items() if v >= MIN_VISIB_FRACT}
            match = match_image(
                [d.mask for d in detections], np.array([d.score for d in detections]), capture.mask, required
            )
            matches.append(match)
            for d, tp, instance in zip(detections, match.true_positive, match.matched_gt, strict=True):
                if tp:
                    identity_hits.append(d.name == capture.names[int(instance)])
                    if d.name != capture.names[int(instance)]:
                        confusions[(capture.names[int(instance)], d.name)] += 1
    scores = summarise(matches, identity_hits).as_dict()
    scores.update(
        {
            "segmenter": segmenter.name,
            "uses_ground_truth": bool(getattr(segmenter, "uses_ground_truth", False)),
            "median_frame_s": statistics.median(seconds),
            "p90_frame_s": float(np.percentile(seconds, 90)),
            "bins": vars(bins),
            "confusions": [
                {"object": true, "identified_as": taken, "count": count}
                for (true, taken), count in confusions.most_common()
            ],
        }
    )
    return scores
