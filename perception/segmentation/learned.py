"""`learned`: the project's trained segmenter. Class-agnostic instance masks from the network trained on
training-split bins (`binpick segmenter train`), each identified against the catalogue's templates."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import torch

from binpick.objects.model import ObjectModel
from binpick.perception.checkpoint_file import read_checkpoint
from binpick.perception.errors import SegmenterError
from binpick.perception.segmentation.descriptor import describe
from binpick.perception.segmentation.grouping import GroupingConfig, group
from binpick.perception.segmentation.identify import IdentifyConfig, colour_scores, identify
from binpick.perception.segmentation.inputs import network_input, resample
from binpick.perception.segmentation.network import SegNet, SegNetConfig
from binpick.perception.segmentation.types import Detection
from binpick.sim.observation import Observation

DEFAULT_CHECKPOINT = Path(__file__).with_name("checkpoints") / "segmenter.pt"
MIN_DEPTH_PIXELS = 20  # a segment with fewer valid depth readings cannot be estimated: dropped
# How large the network's training parts look: the median footprint (the square root of the product of
# the two longest sides) of the training split's parts, 0.074 m, in network pixels at the training frames'
# median depth (0.66 m) through the training camera (307.5 px focal length at network resolution).
TRAINED_FOOTPRINT_PX = 34.5
TRAINED_SMALL_FOOTPRINT_PX = 25.6  # the training parts' 10th percentile (0.055 m): smaller needs a zoom
MAX_ZOOM = 2.0  # a catalogue of parts smaller than the training parts is enlarged at most this much
ZOOM_STEP = 0.125  # zooms are rounded to this, so a bin that empties keeps its zoom


def load_network(path: Path) -> tuple[SegNet, GroupingConfig, int]:
    path = Path(path)
    if not path.exists():
        raise SegmenterError(
            f"no segmenter checkpoint at {path}; train one with `binpick segmenter train --out RUN` and "
            "pass checkpoint=RUN/best.pt"
        )
    payload = read_checkpoint(path, "segmenter checkpoint", ("network", "state_dict"), error=SegmenterError)
    try:
        network = dict(payload["network"])
        network["widths"] = tuple(network["widths"])
        net = SegNet(SegNetConfig(**network))
        net.load_state_dict(payload["state_dict"])
    except (KeyError, RuntimeError, TypeError, ValueError) as error:
        reason = " ".join(str(error).split())[:300]  # torch's message spans lines
        raise SegmenterError(f"{path} is not a segmenter checkpoint: {reason}") from error
    net.eval()
    return net, GroupingConfig(**payload.get("grouping", {})), int(payload.get("stride", 2))


class LearnedSegmenter:
    """Instance masks from the trained network, identified among the catalogue's objects.

    | option | default | meaning |
    |---|---|---|
    | checkpoint | the shipped `segmenter.pt` | weights from `binpick segmenter train` |
    | min_score | 0.2 | segments below this confidence are dropped |
    | assign | True | one segment per catalogue copy while copies last |
    | threads | 1 | torch threads of the network (1: the same masks in any process, to the last bit) |
    | zoom | "auto" | enlarge the frame before the network ("auto": parts as large as the training parts) |
    """

    name = "learned"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        min_score: float = 0.2,
        assign: bool = True,
        threads: int = 1,
        zoom: float | str = "auto",
    ) -> None:
        self.checkpoint = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
        self.net, self.grouping, self.stride = load_network(self.checkpoint)
        self.min_score = float(min_score)
        self.identify_config = IdentifyConfig(assign=bool(assign))
        self.threads = int(threads)
        if zoom != "auto" and not 1.0 <= float(zoom) <= 4.0:
            raise SegmenterError(f"zoom must be 'auto' or a number from 1 to 4, got {zoom!r}")
        self.zoom = zoom if zoom == "auto" else float(zoom)
        self._footprints: dict[str, float] = {}

    def config(self) -> dict:
        return {
            "checkpoint": str(self.checkpoint),
            "grouping": asdict(self.grouping),
            "min_score": self.min_score,
            "zoom": self.zoom,
        }

    def zoom_for(self, obs: Observation, catalogue: Sequence[ObjectModel]) -> float:
        """How much to enlarge this frame so that the catalogue's median part looks as large to the
        network as its median training part did (at the frame's median depth): 1 for parts within the
        training parts' sizes (down to their 10th percentile), at most MAX_ZOOM. Small parts at the
        training stride are a few pixels across, and touching ones merge."""
        if self.zoom != "auto":
            return float(self.zoom)
        self._measure_footprints(catalogue)
        footprint = float(np.median([self._footprints[name] for name in {m.name for m in catalogue}]))
        valid = obs.depth > 0
        if not valid.any() or footprint <= 0:
            return 1.0
        pixels = obs.K[0, 0] / self.stride * footprint / float(np.median(obs.depth[valid]))
        if pixels >= TRAINED_SMALL_FOOTPRINT_PX:
            return 1.0  # within the sizes the network learnt on
        zoom = float(np.clip(TRAINED_FOOTPRINT_PX / pixels, 1.0, MAX_ZOOM))
        return round(zoom / ZOOM_STEP) * ZOOM_STEP

    @torch.no_grad()
    def masks(self, obs: Observation, zoom: float = 1.0) -> tuple[list[np.ndarray], np.ndarray]:
        """Class-agnostic instance masks at camera resolution and their scores, best first; the network
        sees the frame enlarged `zoom` times over its training stride."""
        rgb, depth, K = resample(obs, self.stride, zoom)
        h, w = depth.shape
        ph, pw = (-h) % 32, (-w) % 32  # the network needs multiples of 32: pad, then crop back
        x = network_input(rgb, depth, K)
        x = np.pad(x, ((0, 0), (0, ph), (0, pw)))
        before = torch.get_num_threads()
        torch.set_num_threads(self.threads)  # results must not depend on the process's thread count
        try:
            out = self.net(torch.from_numpy(x)[None])
        finally:
            torch.set_num_threads(before)
        heads = {k: v[0][..., :h, :w] for k, v in out.items()}
        instances = group(heads["foreground"], heads["centre"], heads["offset"], self.grouping)
        full = cv2.resize(instances.labels, (obs.width, obs.height), interpolation=cv2.INTER_NEAREST)
        masks, scores = [], []
        valid = obs.depth > 0
        for k, score in enumerate(instances.scores):
            mask = full == k + 1
            if score < self.min_score or np.count_nonzero(mask & valid) < MIN_DEPTH_PIXELS:
                continue
            masks.append(mask)
            scores.append(float(score))
        order = np.argsort(-np.asarray(scores), kind="stable")
        return [masks[i] for i in order], np.asarray(scores)[order]

    def _measure_footprints(self, catalogue: Sequence[ObjectModel]) -> None:
        from binpick.objects.library import oriented_extents

        for model in catalogue:
            if model.name not in self._footprints:
                sides = oriented_extents(model)
                self._footprints[model.name] = float(np.sqrt(sides[-1] * sides[-2]))

    def prepare(self, catalogue: Sequence[ObjectModel]) -> None:
        """Build (or read from the cache) every catalogue object's templates, and measure its parts'
        footprints for the zoom, ahead of the first frame."""
        from binpick.perception.segmentation.templates import templates_for

        for model in {m.name: m for m in catalogue}.values():
            templates_for(model)
        self._measure_footprints(catalogue)

    def segment(self, obs: Observation, catalogue: Sequence[ObjectModel]) -> list[Detection]:
        masks, scores = self.masks(obs, self.zoom_for(obs, catalogue))
        descriptors = [describe(obs.rgb, obs.depth, obs.K, m) for m in masks]
        kept = [i for i, d in enumerate(descriptors) if d is not None]
        segments = [descriptors[i] for i in kept]
        identities = identify(segments, catalogue, self.identify_config)
        colours = colour_scores(segments, catalogue)
        return [
            Detection(masks[i], model, float(scores[i]), score, runner_up, colour_scores=colour)
            for i, (model, score, runner_up), colour in zip(kept, identities, colours, strict=True)
        ]
