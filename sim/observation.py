"""What a camera sees: the Observation handed to pose estimators, and per-object ground truth."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Observation:
    """One RGB-D frame with instance masks, in the OpenCV camera convention.

    `mask` holds 0 for background and the object instance id elsewhere; `ids` lists the instance ids
    visible in this frame and `names` maps every instance id in the scene to its object name.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = no reading
    mask: np.ndarray  # (H, W) int32 instance ids
    K: np.ndarray  # (3, 3)
    T_world_cam: np.ndarray  # (4, 4)
    ids: np.ndarray  # (M,) visible instance ids
    names: dict[int, str] = field(default_factory=dict)
    camera: str = "overhead"
    full_masks: dict[int, np.ndarray] = field(default_factory=dict)  # unoccluded silhouettes, if rendered

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    def instance_mask(self, instance_id: int) -> np.ndarray:
        return self.mask == instance_id


@dataclass
class ObjectInstance:
    """Ground truth of one object in a scene."""

    instance_id: int
    name: str
    T_world_obj: np.ndarray  # (4, 4) at rest
    visib_fract: dict[str, float] = field(default_factory=dict)  # per camera
