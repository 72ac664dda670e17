"""binpick: a simulated bin-picking testbed (MuJoCo bins, RGB-D, 6D pose of unseen objects, grasping).

The repository root is this package: `sim/`, `perception/`, `tasks/` and `objects/` install as
`binpick.sim`, `binpick.perception`, `binpick.tasks` and `binpick.objects`, and nothing else is
installed at the top level. Importing any part of binpick registers its Gymnasium environments, and
`gym.make("binpick:binpick/BinPick-v0")` (Gymnasium's module-prefixed id) needs no import at all:
Gymnasium 1.x has no entry-point group for environment plug-ins.
"""

import os

# The one environment variable binpick sets: MuJoCo picks its GL backend when it is first imported, and
# every binpick module that imports mujoco runs this file first. Headless EGL unless the user chose.
if not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = "egl"

__version__ = "0.1.0"

from binpick.tasks.envs.registration import register_envs  # after the GL backend is chosen

register_envs()
