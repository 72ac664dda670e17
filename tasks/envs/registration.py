"""Registration of binpick's Gymnasium environments, run by `import binpick` (so by any import of a
binpick module, and by Gymnasium itself for the module-prefixed id `binpick:binpick/BinPick-v0`).

It imports nothing heavy: the environments' own modules load only when `gym.make` builds one.
"""

from gymnasium.envs.registration import register, registry

ENVIRONMENTS: dict[str, str] = {
    "binpick/BinPick-v0": "binpick.tasks.envs.pick:BinPickEnv",
    "binpick/BinPickEEF-v0": "binpick.tasks.envs.eef:BinPickEEFEnv",
}


def register_envs() -> None:
    """Register `binpick/BinPick-v0` and `binpick/BinPickEEF-v0` (again is a no-op)."""
    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)
