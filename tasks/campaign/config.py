"""What defines a campaign: the estimators, the seeded episodes and the scene settings."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from binpick.perception.errors import EstimatorError
from binpick.perception.estimator import EstimatorRef
from binpick.tasks.campaign.atomic import write_text_atomically
from binpick.tasks.errors import CampaignError
from binpick.tasks.settings import NAMES as SETTING_NAMES
from binpick.tasks.settings import PickSettings

CONFIG_FILE = "config.json"
__all__ = ["CONFIG_FILE", "CampaignConfig", "CampaignError", "PickSettings"]


@dataclass(frozen=True)
class CampaignConfig:
    """The estimators, the seeded episodes and the pick settings of a campaign.

    Episode e of every estimator runs the scene of seed `seed + e`: all estimators see the same bins.
    `config.json` holds them all at one level. `CampaignConfig.of` takes the settings by name.

    Attributes:
        estimators: registry names or import paths, optionally with options: 'matchu?hypotheses=5'.
        episodes: seeded bins per estimator.
        seed: the first episode's seed.
        overlay_episodes: the first this many episodes of each estimator save estimated-vs-true overlay
            images of their attempts and clips of their failures.
        settings: what the bins hold, the bin, the gripper, the segmenter, the planner and the
            episode's rules (`tasks.settings.PickSettings`).

    Raises:
        CampaignError: no estimator, a repeated or malformed one, or fewer than one episode.
    """

    estimators: tuple[str, ...]
    episodes: int = 10
    seed: int = 0
    overlay_episodes: int = 2
    settings: PickSettings = field(default_factory=PickSettings)

    def __post_init__(self) -> None:
        object.__setattr__(self, "estimators", tuple(self.estimators))
        if not self.estimators:
            raise CampaignError("a campaign needs at least one estimator")
        if len(set(self.estimators)) != len(self.estimators):
            raise CampaignError(f"estimators repeat: {list(self.estimators)}")
        try:  # parsed here, at the door: the campaign hands typed references inwards
            refs = {text: EstimatorRef.parse(text) for text in self.estimators}
        except EstimatorError as error:
            raise CampaignError(str(error)) from None
        object.__setattr__(self, "_refs", refs)
        if self.episodes < 1:
            raise CampaignError("episodes must be at least 1")

    @classmethod
    def of(
        cls,
        estimators: Sequence[str],
        episodes: int = 10,
        seed: int = 0,
        overlay_episodes: int = 2,
        **settings: Any,
    ) -> CampaignConfig:
        """A campaign with the pick settings given by name.

        Args:
            estimators: registry names or import paths, with options ('matchu?hypotheses=5').
            episodes: seeded bins per estimator.
            seed: episode e of every estimator runs the scene of seed `seed + e`.
            overlay_episodes: the first this many episodes save overlays and clips.
            **settings: `PickSettings`' fields (objects, bin, gripper, segmenter, planner, ...).

        Raises:
            CampaignError: no estimator, a repeated or malformed one, or a bad setting.
        """
        return cls(tuple(estimators), episodes, seed, overlay_episodes, PickSettings().with_(**settings))

    def ref(self, estimator: str) -> EstimatorRef:
        """The parsed reference of one of the campaign's estimators (by its text)."""
        return self._refs[estimator]

    @property
    def refs(self) -> tuple[EstimatorRef, ...]:
        """The parsed references of all the campaign's estimators, in order."""
        return tuple(self._refs.values())

    def as_dict(self) -> dict:
        """Every setting at one level (what config.json holds)."""
        return {
            "estimators": list(self.estimators),
            "episodes": self.episodes,
            "seed": self.seed,
            "overlay_episodes": self.overlay_episodes,
            **self.settings.as_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> CampaignConfig:
        """The campaign of a config.json's settings.

        Raises:
            CampaignError: an unknown setting.
        """
        own = ("estimators", "episodes", "seed", "overlay_episodes")
        unknown = set(data) - set(own) - set(SETTING_NAMES)
        if unknown:
            raise CampaignError(f"unknown campaign settings {sorted(unknown)}")
        # run folders from before pushes, passing over and stirs existed ran without them
        before = {"push": False, "pass_over": False, "stir": False}
        settings = {**before, **{k: v for k, v in data.items() if k not in own}}
        return cls.of(data["estimators"], **{k: data[k] for k in own[1:] if k in data}, **settings)

    def write(self, folder: Path) -> None:
        """Write config.json into `folder` (atomically)."""
        write_text_atomically(folder / CONFIG_FILE, json.dumps(self.as_dict(), indent=1) + "\n")

    @classmethod
    def read(cls, folder: Path) -> CampaignConfig:
        """The campaign of `folder`'s config.json."""
        return cls.from_dict(json.loads((folder / CONFIG_FILE).read_text()))

    def differences(self, other: CampaignConfig) -> list[str]:
        """'key: ours -> theirs' for every setting that differs from `other`'s."""
        mine, theirs = self.as_dict(), other.as_dict()
        return [f"{k}: {mine[k]!r} -> {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]
