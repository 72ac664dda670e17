"""What identification compares: a segment's colour histogram (hue and saturation for coloured pixels,
brightness for grey ones, so shading moves little) and its metric extents (from depth: a segment can be
smaller than its object's silhouette, when occluded, but not larger)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

DESCRIPTOR_VERSION = 1
HUE_BINS = 18
SATURATION_EDGES = (0.25, 0.5, 0.75)  # below the first: achromatic
VALUE_BINS = 4  # for achromatic pixels
MIN_PIXELS = 20


@dataclass
class SegmentDescriptor:
    colour: np.ndarray  # (HUE_BINS * 3 + VALUE_BINS,) normalised histogram
    extents: np.ndarray  # (2,) metres: (major, minor) extent of the segment on the image plane


def colour_histogram(rgb_pixels: np.ndarray) -> np.ndarray:
    hsv = cv2.cvtColor(rgb_pixels.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_RGB2HSV).reshape(-1, 3)
    hue = hsv[:, 0].astype(np.float64) / 180.0
    sat = hsv[:, 1].astype(np.float64) / 255.0
    val = hsv[:, 2].astype(np.float64) / 255.0
    chromatic = (sat >= SATURATION_EDGES[0]) & (val >= 0.15)
    hist = np.zeros(HUE_BINS * 3 + VALUE_BINS)
    hue_bin = np.minimum((hue * HUE_BINS).astype(int), HUE_BINS - 1)
    sat_bin = np.digitize(sat, SATURATION_EDGES[1:])
    np.add.at(hist, (hue_bin * 3 + sat_bin)[chromatic], 1.0)
    val_bin = np.minimum((val * VALUE_BINS).astype(int), VALUE_BINS - 1)
    np.add.at(hist, HUE_BINS * 3 + val_bin[~chromatic], 1.0)
    total = hist.sum()
    return hist / total if total else hist


def metric_extents(depth: np.ndarray, K: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(major, minor) extents in metres of the masked pixels lifted onto the image plane at their depth
    (2nd to 98th percentile along the principal axes, against stray pixels)."""
    v, u = np.nonzero(mask & (depth > 0))
    if len(u) < 3:
        return np.zeros(2)
    z = depth[v, u]
    points = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1]], axis=1)
    points -= points.mean(axis=0)
    _, _, axes = np.linalg.svd(points, full_matrices=False)
    projected = points @ axes.T
    low, high = np.percentile(projected, [2, 98], axis=0)
    return np.sort(high - low)[::-1]


def describe(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, mask: np.ndarray) -> SegmentDescriptor | None:
    """The descriptor of one masked segment (None if it has fewer than MIN_PIXELS pixels)."""
    if np.count_nonzero(mask) < MIN_PIXELS:
        return None
    return SegmentDescriptor(colour_histogram(rgb[mask]), metric_extents(depth, K, mask))
