"""What a camera sees, kept apart from what only the simulator knows.

- `Observation`: the sensor data a robot has, and all that pose estimators (and segmenters) receive:
  `rgb`, `depth`, `K`, `T_world_cam` and the camera's name.
- `GroundTruth`: what the renderer knows about the same frame: every instance's visible mask, the
  visible ids, the names, the true poses, the unoccluded (amodal) silhouettes. Only scorers, overlays,
  oracles and the `privileged` planning mode use it.
- `Capture`: one rendered frame, both together (`scene.capture()`, `BopDataset.load()`); its
  `.observation` is what goes past the sensor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Observation:
    """One RGB-D frame in the OpenCV camera convention: sensor data only.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 metres, 0 where there is no reading.
        K: (3, 3) the intrinsics.
        T_world_cam: (4, 4) the camera's pose in the world.
        camera: the camera's name ("overhead", "hand").
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = no reading
    K: np.ndarray  # (3, 3)
    T_world_cam: np.ndarray  # (4, 4)
    camera: str = "overhead"

    @property
    def height(self) -> int:
        """Rows, pixels."""
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        """Columns, pixels."""
        return int(self.depth.shape[1])


@dataclass
class GroundTruth:
    """The renderer's knowledge of one frame. `mask` holds 0 for background and the instance id
    elsewhere; `ids` lists the visible instance ids, `names` maps every instance id to its object name,
    `poses` every instance still in the scene to its true T_world_obj at the frame.

    Attributes:
        mask: (H, W) int32 instance ids, 0 for the background.
        ids: (M,) the visible instance ids.
        names: every instance id's object name.
        full_masks: amodal silhouettes by instance id, where they were rendered.
        poses: (4, 4) T_world_obj of every instance still in the scene.
    """

    mask: np.ndarray  # (H, W) int32 instance ids
    ids: np.ndarray  # (M,) visible instance ids
    names: dict[int, str] = field(default_factory=dict)
    full_masks: dict[int, np.ndarray] = field(default_factory=dict)  # amodal silhouettes, if rendered
    poses: dict[int, np.ndarray] = field(default_factory=dict)  # (4, 4) T_world_obj

    def instance_mask(self, instance_id: int) -> np.ndarray:
        """(H, W) bool, the visible pixels of one instance."""
        return self.mask == instance_id

    def covered(self, segment: np.ndarray, instance_id: int | None = None) -> tuple[int | None, float]:
        """The instance a segment covers most, among those in the scene, and their IoU.

        Args:
            segment: (H, W) bool.
            instance_id: the instance a ground-truth segmenter's segment names: scored against it.

        Returns:
            (instance id, IoU of the segment with its visible mask), or (None, 0.0) for a segment on no
            object.
        """
        if instance_id is None:
            counts = np.bincount(self.mask[segment], minlength=1)
            counts[0] = 0
            for other in range(1, len(counts)):
                if other not in self.poses:
                    counts[other] = 0
            if counts.max() == 0:
                return None, 0.0
            instance_id = int(counts.argmax())
        truth = self.mask == instance_id
        union = np.count_nonzero(truth | segment)
        return instance_id, float(np.count_nonzero(truth & segment) / max(union, 1))


@dataclass
class Capture:
    """A rendered frame: the sensor `observation` and the `truth` behind it. The sensor fields and the
    truth's fields read through (`capture.depth`, `capture.mask`) for the simulator's own code.

    Attributes:
        observation: what the sensor saw (the only part an estimator, a segmenter or a planner gets).
        truth: the renderer's ground truth of the frame (for evaluation and the oracles).
    """

    observation: Observation
    truth: GroundTruth

    # sensor
    @property
    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8, the sensor's colour image."""
        return self.observation.rgb

    @property
    def depth(self) -> np.ndarray:
        """(H, W) float32 metres, the sensor's depth (0: no reading)."""
        return self.observation.depth

    @property
    def K(self) -> np.ndarray:
        """(3, 3) the intrinsics."""
        return self.observation.K

    @property
    def T_world_cam(self) -> np.ndarray:
        """(4, 4) the camera's pose in the world."""
        return self.observation.T_world_cam

    @property
    def camera(self) -> str:
        """The camera's name."""
        return self.observation.camera

    @property
    def height(self) -> int:
        """Rows, pixels."""
        return self.observation.height

    @property
    def width(self) -> int:
        """Columns, pixels."""
        return self.observation.width

    # ground truth
    @property
    def mask(self) -> np.ndarray:
        """(H, W) int32 instance ids (ground truth)."""
        return self.truth.mask

    @property
    def ids(self) -> np.ndarray:
        """The visible instance ids (ground truth)."""
        return self.truth.ids

    @property
    def names(self) -> dict[int, str]:
        """Every instance id's object name (ground truth)."""
        return self.truth.names

    @property
    def full_masks(self) -> dict[int, np.ndarray]:
        """Amodal silhouettes by instance id (ground truth, where rendered)."""
        return self.truth.full_masks

    def instance_mask(self, instance_id: int) -> np.ndarray:
        """(H, W) bool, the visible pixels of one instance (ground truth)."""
        return self.truth.instance_mask(instance_id)


def sensor_view(frame: Observation | Capture) -> Observation:
    """The sensor part of a frame: what may go past the sensor to an estimator or a planner."""
    return frame.observation if isinstance(frame, Capture) else frame


@dataclass
class ObjectInstance:
    """Ground truth of one object in a scene.

    Attributes:
        instance_id: 1, 2, ... in the order the objects were dropped.
        name: the object's name.
        T_world_obj: (4, 4) the pose at rest after the settle.
        visib_fract: the visible fraction of the object, per camera.
    """

    instance_id: int
    name: str
    T_world_obj: np.ndarray  # (4, 4) at rest
    visib_fract: dict[str, float] = field(default_factory=dict)  # per camera
