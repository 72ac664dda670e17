"""pytest plugin `binpick` (registered through the pytest11 entry point): fixtures for seeded scenes,
environments and pick-rate checks, so a team's CI can test its own estimator end to end:

    def test_my_estimator_picks(assert_pick_rate):
        assert_pick_rate("my_package.pose:MyEstimator", min_rate=0.8, episodes=3, seed=0)

Everything heavy is imported inside the fixtures: loading the plugin costs nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest


@pytest.fixture
def binpick_scene() -> Iterator[Callable[..., Any]]:
    """Factory: `binpick_scene(seed=0, objects=3, split="test", **scene_config)` -> a settled
    sim.BinScene (closed after the test)."""
    made = []

    def make(seed: int = 0, objects: int = 3, split: str = "test", **config: Any) -> Any:
        from binpick.sim import BinScene, SceneConfig

        scene = BinScene(SceneConfig(num_objects=objects, split=split, **config), seed=seed)
        made.append(scene)
        return scene

    yield make
    for scene in made:
        scene.close()


@pytest.fixture
def binpick_env() -> Iterator[Callable[..., Any]]:
    """Factory: `binpick_env(estimator="oracle", objects=3, **kwargs)` -> a `binpick/BinPick-v0`
    environment (closed after the test); reset it with a seed."""
    made = []

    def make(estimator: str = "oracle", objects: int = 3, **kwargs: Any) -> Any:
        import gymnasium as gym

        env = gym.make("binpick/BinPick-v0", estimator=estimator, num_objects=objects, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture
def assert_pick_rate(tmp_path: Path) -> Callable[..., dict]:
    """`assert_pick_rate(estimator, min_rate, episodes=3, seed=0, objects=3, ...)`: a seeded pick
    campaign in a run folder under the test's tmp_path; fails with the rate reached, the failure
    reasons and the folder (see tasks.testing.assert_pick_rate)."""
    from binpick.tasks.testing import assert_pick_rate as check

    def run(estimator: str, min_rate: float, **kwargs: Any) -> dict:
        kwargs.setdefault("out", tmp_path / "pick-rate")
        return check(estimator, min_rate, **kwargs)

    return run


@pytest.fixture
def assert_not_worse(tmp_path: Path) -> Callable[..., Any]:
    """`assert_not_worse(candidate, baseline, episodes=10, seed=0, margin=0.0, objects=3, ...)`: both on
    the same seeded bins in a run folder under the test's tmp_path; fails only when the candidate is
    worse beyond the paired 95 % interval (see tasks.testing.assert_not_worse)."""
    from binpick.tasks.testing import assert_not_worse as check

    def run(candidate: str, baseline: str, **kwargs: Any) -> Any:
        kwargs.setdefault("out", tmp_path / "not-worse")
        return check(candidate, baseline, **kwargs)

    return run
