"""Shared fixtures: small meshes written to disk, and one settled scene reused by the sim tests."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import numpy as np
import pytest
import trimesh

pytest_plugins = ["pytester"]  # the binpick plugin's own tests run user test files with it


@pytest.fixture
def box_file(tmp_path: Path):
    """Write a box of the given extents (in the given file units) and return its path."""

    def write(extents=(40.0, 60.0, 80.0), suffix: str = ".obj", name: str = "box") -> Path:
        mesh = trimesh.creation.box(extents=extents)
        path = tmp_path / f"{name}{suffix}"
        mesh.export(path)
        return path

    return write


@pytest.fixture(scope="session")
def clean_scene():
    """A settled 5-object test-split scene with the noise model off (session-wide, read-only)."""
    from binpick.sim import BinScene, SceneConfig

    scene = BinScene(SceneConfig(num_objects=5, split="test", depth_noise=None), seed=3)
    yield scene
    scene.close()


@pytest.fixture(scope="session")
def clean_obs(clean_scene):
    return clean_scene.capture()


def pytest_configure(config: pytest.Config) -> None:
    np.set_printoptions(precision=4, suppress=True)
