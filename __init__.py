"""binpick: a simulated bin-picking testbed (MuJoCo bins, RGB-D, 6D pose of unseen objects, grasping).

The repository root is this package: `sim/`, `perception/`, `tasks/` and `objects/` install as
`binpick.sim`, `binpick.perception`, `binpick.tasks` and `binpick.objects`, and nothing else is
installed at the top level. Importing any part of binpick registers its Gymnasium environments, and
`gym.make("binpick:binpick/BinPick-v0")` (Gymnasium's module-prefixed id) needs no import at all:
Gymnasium 1.x has no entry-point group for environment plug-ins.
"""

import os

# The one place binpick sets environment variables, and only those the user has not set: what the
# libraries read once, when they load, and every binpick module runs this file first. MuJoCo's GL
# backend (headless EGL), and the x86-64 level every numerical library's kernels are pinned to, so
# that a seeded run gives the same rows on another CPU (binpick.tasks.numerics; BINPICK_NUMERICS).
if not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = "egl"

from binpick.tasks.numerics import pin as _pin_numerics

_pin_numerics()

__version__ = "0.1.0"

from binpick.tasks.envs.registration import register_envs  # noqa: E402 (after the backend and the pins)

register_envs()
