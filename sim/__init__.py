"""Simulated bins: MuJoCo scenes with the Panda and dropped objects, RGB-D rendering, BOP export."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; a user's choice wins

from sim.camera import CameraIntrinsics  # noqa: E402
from sim.config import (  # noqa: E402
    BinConfig,
    CameraConfig,
    DepthNoiseConfig,
    RandomizationConfig,
    SceneConfig,
    SettleConfig,
)
from sim.errors import RenderError, SceneError  # noqa: E402
from sim.observation import ObjectInstance, Observation  # noqa: E402
from sim.scene import BinScene  # noqa: E402

__all__ = [
    "BinConfig",
    "BinScene",
    "CameraConfig",
    "CameraIntrinsics",
    "DepthNoiseConfig",
    "ObjectInstance",
    "Observation",
    "RandomizationConfig",
    "RenderError",
    "SceneConfig",
    "SceneError",
    "SettleConfig",
]
