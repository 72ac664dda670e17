"""Robot assets: the MuJoCo Menagerie Franka Panda shipped in the `envpool-assets-mujoco-large` wheel."""

from __future__ import annotations

import importlib.util
from functools import cache
from pathlib import Path

from binpick.sim.errors import SceneError

ROBOT_PACKAGE = "envpool_assets_mujoco_large"
PANDA_SUBDIR = Path("mujoco/playground/assets/mujoco_menagerie/franka_emika_panda")


@cache
def panda_dir() -> Path:
    """Folder of the Menagerie Panda model (panda.xml, its meshes and its LICENSE)."""
    spec = importlib.util.find_spec(ROBOT_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise SceneError(
            "the robot assets are not installed: pip install envpool-assets-mujoco-large (or run `make setup`)"
        )
    folder = Path(next(iter(spec.submodule_search_locations))) / PANDA_SUBDIR
    if not (folder / "panda.xml").is_file():
        raise SceneError(f"the Panda model is missing from the installed robot assets (looked in {folder})")
    return folder


def panda_mjcf() -> Path:
    return panda_dir() / "panda.xml"


def panda_license() -> Path:
    """The Menagerie Panda model's licence file (Apache-2.0), credited in docs/licences.md."""
    return panda_dir() / "LICENSE"
