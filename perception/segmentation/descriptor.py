"""What identification compares: a segment's colour histogram (hue and saturation for coloured pixels,
brightness for grey ones, so shading moves little), its metric extents on the image plane (from depth: a
segment can be smaller than its object's silhouette, when occluded, but not larger) and the shape of its
observed surface (the extents of its lifted points along their principal axes, and its metric area),
which tells apart parts of one colour."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

DESCRIPTOR_VERSION = 2
HUE_BINS = 18
SATURATION_EDGES = (0.25, 0.5, 0.75)  # below the first: achromatic
VALUE_BINS = 4  # for achromatic pixels
MIN_PIXELS = 20


@dataclass
class SegmentDescriptor:
    colour: np.ndarray  # (HUE_BINS * 3 + VALUE_BINS,) normalised histogram
    extents: np.ndarray  # (2,) metres: (major, minor) extent of the segment on the image plane
    # (4,) metres: the lifted points' extents along their three principal axes, largest first, and the
    # square root of the segment's metric area on the image plane
    shape: np.ndarray = field(default_factory=lambda: np.zeros(4))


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


def surface_shape(depth: np.ndarray, K: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(e1, e2, e3, sqrt(area)) in metres: the masked pixels lifted to 3D, their extents along their
    principal axes (2nd to 98th percentile, largest first), and the square root of the segment's
    metric area on the image plane (each pixel's footprint at its depth)."""
    v, u = np.nonzero(mask & (depth > 0))
    if len(u) < 4:
        return np.zeros(4)
    z = depth[v, u].astype(np.float64)
    points = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)
    points -= points.mean(axis=0)
    _, _, axes = np.linalg.svd(points, full_matrices=False)
    low, high = np.percentile(points @ axes.T, [2, 98], axis=0)
    area = float((z**2).sum() / (K[0, 0] * K[1, 1]))
    return np.array([*np.sort(high - low)[::-1], np.sqrt(area)])


def describe(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, mask: np.ndarray) -> SegmentDescriptor | None:
    """The descriptor of one masked segment (None if it has fewer than MIN_PIXELS pixels)."""
    if np.count_nonzero(mask) < MIN_PIXELS:
        return None
    return SegmentDescriptor(
        colour_histogram(rgb[mask]), metric_extents(depth, K, mask), surface_shape(depth, K, mask)
    )
