"""Simulated bins: MuJoCo scenes with the Panda and dropped objects, RGB-D rendering, BOP export."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; a user's choice wins

from sim.camera import CameraIntrinsics
from sim.config import (
    BinConfig,
    CameraConfig,
    DepthNoiseConfig,
    RandomizationConfig,
    SceneConfig,
    SettleConfig,
)
from sim.errors import RenderError, SceneError
from sim.observation import Capture, GroundTruth, ObjectInstance, Observation
from sim.scene import BinScene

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
