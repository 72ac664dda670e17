"""Simulated bins: MuJoCo scenes with the Panda and dropped objects, RGB-D rendering, BOP export."""

from binpick.sim.camera import CameraIntrinsics
from binpick.sim.config import (
    BinConfig,
    CameraConfig,
    DepthNoiseConfig,
    RandomizationConfig,
    SceneConfig,
    SettleConfig,
)
from binpick.sim.errors import RenderError, SceneError
from binpick.sim.observation import Capture, GroundTruth, ObjectInstance, Observation
from binpick.sim.scene import BinScene

__all__ = [
    "BinConfig",
    "BinScene",
    "CameraConfig",
    "CameraIntrinsics",
    "Capture",
    "DepthNoiseConfig",
    "GroundTruth",
    "ObjectInstance",
    "Observation",
    "RandomizationConfig",
    "RenderError",
    "SceneConfig",
    "SceneError",
    "SettleConfig",
]
