"""Closed-loop picking: grasping from estimated poses (`binpick.tasks.grasping`), the Gymnasium
environments (`binpick.tasks.envs`), campaigns (`binpick.tasks.campaign`) and the entry points (cli,
demo, bench, pytest plugin, `binpick.tasks.testing`).

`binpick/BinPick-v0` and `binpick/BinPickEEF-v0` are registered by `import binpick`
(`binpick.tasks.envs.registration`); the public names below import lazily, so importing this package
loads nothing heavy.
"""

import importlib
from typing import Any

_LAZY = {
    "CampaignError": "binpick.tasks.errors",
    "SimulationUnstable": "binpick.tasks.errors",
    "BinPickEnv": "binpick.tasks.envs.pick",
    "BinPickEEFEnv": "binpick.tasks.envs.eef",
    "CampaignConfig": "binpick.tasks.campaign",
    "run_campaign": "binpick.tasks.campaign",
    "assert_pick_rate": "binpick.tasks.testing",
    "GraspPlanner": "binpick.tasks.grasping",
    "PickController": "binpick.tasks.grasping",
    "Reason": "binpick.tasks.grasping",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'binpick.tasks' has no attribute '{name}'")
