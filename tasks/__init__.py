"""Closed-loop picking: grasping from estimated poses (`tasks.grasping`), the Gymnasium environments
(`tasks.envs`), campaigns (`tasks.campaign`) and the entry points (cli, demo, bench, pytest plugin,
`tasks.testing`).

Importing this package registers `binpick/BinPick-v0` and `binpick/BinPickEEF-v0` with Gymnasium; the
public classes below import lazily, so `import tasks` stays light.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; a user's choice wins

from gymnasium.envs.registration import register as _register

from tasks.errors import CampaignError, SimulationUnstable

_register(id="binpick/BinPick-v0", entry_point="tasks.envs.pick:BinPickEnv")
_register(id="binpick/BinPickEEF-v0", entry_point="tasks.envs.eef:BinPickEEFEnv")

_LAZY = {
    "BinPickEnv": "tasks.envs.pick",
    "BinPickEEFEnv": "tasks.envs.eef",
    "CampaignConfig": "tasks.campaign",
    "run_campaign": "tasks.campaign",
    "assert_pick_rate": "tasks.testing",
    "GraspPlanner": "tasks.grasping",
    "PickController": "tasks.grasping",
    "Reason": "tasks.grasping",
}

__all__ = ["CampaignError", "SimulationUnstable", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tasks' has no attribute '{name}'")
