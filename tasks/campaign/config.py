"""What defines a campaign: the estimators, the seeded episodes and the scene settings."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from binpick.tasks.campaign.atomic import write_text_atomically
from binpick.tasks.errors import CampaignError

CONFIG_FILE = "config.json"
__all__ = ["CONFIG_FILE", "CampaignConfig", "CampaignError"]


@dataclass(frozen=True)
class CampaignConfig:
    """Episode e of every estimator runs the scene of seed `seed + e`: all estimators see the same bins.

    Estimators are registry names or import paths, optionally with options: 'matchu?hypotheses=5'.
    `max_attempts` defaults to twice the number of objects. `overlay_episodes`: the first this many
    episodes of each estimator save estimated-vs-true overlay images of their attempts. `planner`:
    "sensed" plans around what the depth image shows; "privileged" around the other objects' true
    geometry (ground truth: every report marks it). `segmenter`: "learned" finds and identifies the
    objects from the camera; "gt" hands over the renderer's masks and identities (ground truth: every
    report marks it). `catalogue`: bins of the user's parts (a mesh folder, a .toml/.json catalogue or
    bop:DIR) instead of the split's objects. `bin`: "tray" (default) or "tote" (sim.config.BIN_PRESETS).
    `gripper`: "parallel" (default), "suction" or "parallel+suction" (a tool changer:
    tasks.grasping.tools). `push`: with the parallel jaw, a target no grasp
    reaches is pushed into free space (a `pushed` row, counted apart from pick attempts) instead of
    being refused. `pass_over`: when no grasp reaches the chosen target, the other detections are
    planned for (highest first) and the first one a grasp reaches is picked instead (a row's
    `passed_over` lists the detections left); the target is pushed or refused only when none has one.
    """

    estimators: tuple[str, ...]
    episodes: int = 10
    seed: int = 0
    objects: int = 3
    split: str = "test"
    max_attempts: int | None = None
    depth_noise: bool = True
    overlay_episodes: int = 2
    planner: str = "sensed"  # "sensed" (the depth image) or "privileged" (ground-truth neighbours)
    segmenter: str = "learned"  # "learned" (the camera) or "gt" (the renderer's masks: ground truth)
    catalogue: str | None = None  # the user's parts (objects.catalogue) instead of `split`
    object_names: tuple[str, ...] | None = None  # these objects in every bin instead of a draw
    bin: str = "tray"  # the bin preset: "tray" or "tote"
    gripper: str = "parallel"  # "parallel" (the Franka hand), "suction" (a 22 mm cup) or "parallel+suction"
    push: bool = True  # parallel jaw: push a target no grasp reaches into free space
    pass_over: bool = True  # pick another detection a grasp reaches before pushing or refusing one
    attempt_timeout: float = 120.0  # s for estimation and for planning of one attempt; 0 = no limit

    def __post_init__(self) -> None:
        if not self.estimators:
            raise CampaignError("a campaign needs at least one estimator")
        if len(set(self.estimators)) != len(self.estimators):
            raise CampaignError(f"estimators repeat: {list(self.estimators)}")
        if self.episodes < 1 or self.objects < 1:
            raise CampaignError("episodes and objects must be at least 1")
        if self.attempt_timeout < 0:
            raise CampaignError(
                f"attempt_timeout must be >= 0 seconds (0: no limit), got {self.attempt_timeout}"
            )
        if self.object_names is not None and len(self.object_names) != self.objects:
            raise CampaignError(
                f"object_names lists {len(self.object_names)} objects but objects is {self.objects}"
            )
        if self.planner not in ("sensed", "privileged"):
            raise CampaignError(f"unknown planner '{self.planner}'; expected 'sensed' or 'privileged'")

    @property
    def attempts_per_episode(self) -> int:
        return self.max_attempts or 2 * self.objects

    def as_dict(self) -> dict:
        data = asdict(self)
        data["estimators"] = list(self.estimators)
        data["object_names"] = list(self.object_names) if self.object_names else None
        return data

    @classmethod
    def from_dict(cls, data: dict) -> CampaignConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise CampaignError(f"unknown campaign settings {sorted(unknown)}")
        names = data.get("object_names")
        # run folders from before pushes and passing over existed ran without them
        data = {"push": False, "pass_over": False, **data}
        return cls(
            **{
                **data,
                "estimators": tuple(data["estimators"]),
                "object_names": tuple(names) if names else None,
            }
        )

    def write(self, folder: Path) -> None:
        write_text_atomically(folder / CONFIG_FILE, json.dumps(self.as_dict(), indent=1) + "\n")

    @classmethod
    def read(cls, folder: Path) -> CampaignConfig:
        return cls.from_dict(json.loads((folder / CONFIG_FILE).read_text()))

    def differences(self, other: CampaignConfig) -> list[str]:
        """'key: ours -> theirs' for every setting that differs."""
        mine, theirs = self.as_dict(), other.as_dict()
        return [f"{k}: {mine[k]!r} -> {theirs[k]!r}" for k in mine if mine[k] != theirs[k]]
