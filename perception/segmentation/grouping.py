"""From the network's heads to instance masks: centre peaks, then every foreground pixel joins the
peak its predicted offset points to (Panoptic-DeepLab's grouping), then small or thin leftovers go."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F


@dataclass(frozen=True)
class GroupingConfig:
    foreground_threshold: float = 0.5
    centre_threshold: float = 0.15  # heatmap peak (sigmoid) for an instance centre
    peak_window: int = 7  # pixels: a peak is the maximum of its window
    max_instances: int = 40
    min_pixels: int = 30  # at network resolution: smaller segments are dropped
    max_offset_distance: float = 48.0  # pixels: a pixel pointing farther from every centre stays background


@dataclass
class Instances:
    """Instance masks at network resolution, best first."""

    labels: np.ndarray  # (H, W) int32, 0 = background, k = instance k
    scores: np.ndarray  # (K,) per instance k = 1..K


def group(
    foreground: torch.Tensor, centre: torch.Tensor, offset: torch.Tensor, config: GroupingConfig
) -> Instances:
    """One image's logits (H, W), (H, W) and offsets (2, H, W) -> instance labels."""
    fg_prob = torch.sigmoid(foreground)
    heat = torch.sigmoid(centre)
    pooled = F.max_pool2d(heat[None, None], config.peak_window, stride=1, padding=config.peak_window // 2)[
        0, 0
    ]
    peaks = (heat == pooled) & (heat > config.centre_threshold)
    ys, xs = torch.nonzero(peaks, as_tuple=True)
    h, w = foreground.shape
    labels = np.zeros((h, w), np.int32)
    if len(ys) == 0:
        return Instances(labels, np.zeros(0))
    peak_scores = heat[ys, xs]
    order = torch.argsort(peak_scores, descending=True)[: config.max_instances]
    ys, xs, peak_scores = ys[order], xs[order], peak_scores[order]
    fg = fg_prob > config.foreground_threshold
    py, px = torch.nonzero(fg, as_tuple=True)
    if len(py) == 0:
        return Instances(labels, np.zeros(0))
    target_x = px.float() + offset[0, py, px]
    target_y = py.float() + offset[1, py, px]
    d2 = (target_x[:, None] - xs[None].float()) ** 2 + (target_y[:, None] - ys[None].float()) ** 2
    nearest = torch.argmin(d2, dim=1)
    close = d2.gather(1, nearest[:, None])[:, 0] <= config.max_offset_distance**2
    assigned = np.zeros((h, w), np.int32)
    assigned[py[close].numpy(), px[close].numpy()] = nearest[close].numpy() + 1
    fg_np = fg_prob.numpy()
    kept_scores = []
    for index in range(len(ys)):
        member = assigned == index + 1
        count = int(member.sum())
        if count < config.min_pixels:
            continue
        kept_scores.append(float(peak_scores[index]) * float(fg_np[member].mean()))
        labels[member] = len(kept_scores)
    return Instances(labels, np.array(kept_scores))
