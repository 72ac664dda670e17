"""The object catalogue: names, splits, and loading any object by name.

Splits are fixed by `splits.json` beside this file (written by `binpick objects splits --write`):
`test` holds the HOPE grocery scans and nothing else ever trains on them; `val` holds a few other
shipped scans (whole mesh families) and procedural objects from seed `VAL_PROCEDURAL_BASE` on, for model
selection and tuning (`val-near-symmetric`, a part of it kept out of the default draw: textured cans and
boxes whose flip only the texture tells apart, `objects.procedural.NEAR_SYMMETRIC_BASE` on); `train`
holds the remaining shipped objects that fit the hand and the bin, plus procedural objects `proc-0`,
`proc-1`, ...
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from binpick.objects.errors import ObjectLoadError, UnknownObjectError
from binpick.objects.model import ObjectModel
from binpick.objects.procedural import (
    NEAR_SYMMETRIC_BASE,
    parse_procedural_name,
    procedural_name,
    procedural_object,
)
from binpick.objects.shipped import load_shipped, shipped_objects

SPLITS_FILE = Path(__file__).with_name("splits.json")
SPLITS = ("train", "val", "test")
DEFAULT_PROCEDURAL = 500
# Validation: procedural seeds far from the training ones (proc-0 .. proc-<n_procedural - 1>).
VAL_PROCEDURAL_BASE = 1_000_000
DEFAULT_VAL_PROCEDURAL = 100
VAL_NEAR_SYMMETRIC = 40  # near-symmetric validation parts, NEAR_SYMMETRIC_BASE on
# Shipped mesh families held out of training for validation (every texture variant of each mesh).
VAL_SHIPPED = (
    "glazed_rim_porcelain_ramekin",
    "red_ramekin",
    "yellow_book",
    "red_yellow_book",
    "libero_mug",
    "libero_mug_yellow",
)
# An object fits when its thinnest side fits the open hand and its longest side fits the bin.
MAX_THIN_SIDE = 0.075
MAX_LONG_SIDE = 0.25


@dataclass(frozen=True)
class SplitFile:
    test: tuple[str, ...]
    train_shipped: tuple[str, ...]
    excluded: dict[str, str]
    val_shipped: tuple[str, ...] = ()
    # Test objects the Panda hand cannot pick from a bin (name -> why), left out of pick scenes.
    test_not_pickable: dict[str, str] = field(default_factory=dict)


@cache
def split_file() -> SplitFile:
    data = json.loads(SPLITS_FILE.read_text())
    return SplitFile(
        tuple(data["test"]),
        tuple(data["train_shipped"]),
        dict(data["excluded"]),
        val_shipped=tuple(data.get("val_shipped", ())),
        test_not_pickable=dict(data.get("test_not_pickable", {})),
    )


def split_names(split: str, n_procedural: int = DEFAULT_PROCEDURAL, pickable_only: bool = False) -> list[str]:
    """Object names in a split.

    Train ends with `n_procedural` procedural ones (proc-0 ...), val with `DEFAULT_VAL_PROCEDURAL` from
    `VAL_PROCEDURAL_BASE` on; 'val-near-symmetric' is `VAL_NEAR_SYMMETRIC` validation parts of their own
    (`split_of` says 'val'), out of the default validation draw.

    Args:
        split: 'train', 'val', 'test', 'val-near-symmetric' or 'all'.
        n_procedural: the procedural objects at the end of the train split.
        pickable_only: leave out the test objects the Panda hand cannot pick from a bin (every training
            object fits the hand by construction of the split).

    Raises:
        ValueError: an unknown split.
    """
    splits = split_file()
    if split == "test":
        return [n for n in splits.test if not (pickable_only and n in splits.test_not_pickable)]
    if split == "train":
        return list(splits.train_shipped) + [procedural_name(i) for i in range(n_procedural)]
    if split == "val":
        return list(splits.val_shipped) + [
            procedural_name(VAL_PROCEDURAL_BASE + i) for i in range(DEFAULT_VAL_PROCEDURAL)
        ]
    if split == "val-near-symmetric":
        return [procedural_name(NEAR_SYMMETRIC_BASE + i) for i in range(VAL_NEAR_SYMMETRIC)]
    if split == "all":
        return (
            split_names("test", pickable_only=pickable_only)
            + split_names("train", n_procedural)
            + split_names("val")
        )
    raise ValueError(f"unknown split '{split}'; expected one of {(*SPLITS, 'val-near-symmetric', 'all')}")


def split_of(name: str) -> str:
    """Which split an object belongs to.

    Args:
        name: a shipped or procedural object's name.

    Returns:
        'train', 'val', 'test', or 'excluded' (shipped objects that fit no split).

    Raises:
        UnknownObjectError: a name no split knows.
    """
    splits = split_file()
    if name in splits.test:
        return "test"
    if name in splits.val_shipped:
        return "val"
    seed = parse_procedural_name(name)
    if seed is not None:
        return "val" if seed >= VAL_PROCEDURAL_BASE else "train"
    if name in splits.train_shipped:
        return "train"
    if name in splits.excluded:
        return "excluded"
    raise UnknownObjectError(f"unknown object '{name}'")


@cache
def _load_cached(name: str) -> ObjectModel:
    seed = parse_procedural_name(name)
    if seed is not None:
        return procedural_object(seed)
    if name in shipped_objects():
        return load_shipped(name)
    known = ", ".join(sorted(shipped_objects())[:8])
    raise UnknownObjectError(
        f"unknown object '{name}': expected a shipped object ({known}, ...; see `binpick objects list`) "
        f"or a procedural one like 'proc-12'"
    )


def load_object(name: str) -> ObjectModel:
    """Load a shipped or procedural object by name (memoised per process; on-disk caches make a fresh
    process fast too).

    Args:
        name: a name of a split (`split_names`) or `proc-N`.

    Raises:
        UnknownObjectError: a name no split knows.
        ObjectLoadError: its mesh could not be read.
    """
    return _load_cached(name)


def oriented_extents(model: ObjectModel) -> np.ndarray:
    """Sorted side lengths of the minimum-volume oriented bounding box."""
    import trimesh

    from binpick.objects.geometry import hull_vertices

    hull = trimesh.points.PointCloud(hull_vertices(model.vertices))
    return np.sort(np.asarray(hull.bounding_box_oriented.primitive.extents))


def fit_reason(model: ObjectModel) -> str | None:
    """Why a shipped object cannot be a bin object, or None if it fits the hand and the bin."""
    extents = oriented_extents(model)
    if extents[0] > MAX_THIN_SIDE:
        return f"thinnest side {extents[0] * 1000:.0f} mm exceeds the hand opening ({MAX_THIN_SIDE * 1000:.0f} mm)"
    if extents[-1] > MAX_LONG_SIDE:
        return (
            f"longest side {extents[-1] * 1000:.0f} mm does not fit the bin ({MAX_LONG_SIDE * 1000:.0f} mm)"
        )
    return None


def build_split_file(why_not_pickable: Callable[[ObjectModel], str | None]) -> dict:
    """Recompute splits.json from the installed assets: HOPE -> test, other fitting objects -> train.

    Args:
        why_not_pickable: why the robot cannot pick a test object from a bin, or None (the gripper's
            business: `tasks.grasping.jaw_grasps.why_not_pickable`).
    """
    test, train, val, excluded, not_pickable = [], [], [], {}, {}
    for name, entry in shipped_objects().items():
        if entry.source == "hope":
            test.append(name)
            if (why := why_not_pickable(load_shipped(name))) is not None:
                not_pickable[name] = why
            continue
        try:
            reason = fit_reason(load_shipped(name))
        except ObjectLoadError as error:
            reason = f"does not load: {error}"
        if reason is None:
            (val if name in VAL_SHIPPED else train).append(name)
        else:
            excluded[name] = reason
    return {
        "_comment": "Written by `binpick objects splits --write`. test = HOPE grocery objects only.",
        "test": test,
        "train_shipped": train,
        "val_shipped": val,
        "excluded": excluded,
        "test_not_pickable": not_pickable,
    }
