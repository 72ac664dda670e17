"""Closed-loop picking: grasp planning from estimated poses, the mink arm controller, Gymnasium tasks.

Importing this package registers `binpick/BinPick-v0` and `binpick/BinPickEEF-v0` with Gymnasium.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported; a user's choice wins

from gymnasium.envs.registration import register as _register

_register(id="binpick/BinPick-v0", entry_point="tasks.env:BinPickEnv")
_register(id="binpick/BinPickEEF-v0", entry_point="tasks.env_eef:BinPickEEFEnv")
