"""The settings of a pick cell and its bins, in one place: what the bins hold, the bin and the gripper, how
the robot finds and plans (segmenter, planner), and the episode's rules. `BinPick-v0`, campaigns, the
command line (its flags are generated from the fields here), the pytest plugin and the benchmarks all
take a `PickSettings`; a new setting is one field here (with its help) plus its use."""

from __future__ import annotations

import argparse
import math
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from enum import StrEnum
from typing import Any

from binpick.tasks.errors import SettingsError

DEFAULT_ATTEMPT_TIMEOUT = 120.0  # s for estimation and for planning of one attempt; 0 = no limit


class Planner(StrEnum):
    """What the hand is checked against besides the known workcell."""

    SENSED = "sensed"  # what the depth image shows (what a robot has)
    PRIVILEGED = "privileged"  # the other objects' true geometry (ground truth, marked in every report)


def _setting(default: Any, help: str, flag: str | None = None, choices: tuple[str, ...] | None = None) -> Any:
    """A field with its command-line help (its flag, when not --name-with-dashes; its choices)."""
    return field(default=default, metadata={"help": help, "flag": flag, "choices": choices})


@dataclass(frozen=True)
class PickSettings:
    """One pick cell's settings, validated when made (a `SettingsError` names the setting and what it
    may be)."""

    objects: int = _setting(3, "objects per bin")
    split: str = _setting("test", "object split", choices=("test", "val", "train"))
    catalogue: str | None = _setting(
        None,
        "bins of your own parts instead of --split: a folder of meshes, a .toml/.json catalogue "
        "(objects/examples/parts/catalogue.toml) or bop:DIR (a BOP dataset's models/)",
    )
    object_names: tuple[str, ...] | None = _setting(
        None,
        "the same objects in every bin instead of a draw: comma-separated names, 'name*N' for N copies "
        "(e.g. 'cream_cheese*20'; from --catalogue when given); sets --objects",
    )
    bin: str = _setting(
        "tray", "the bin: 'tray' (0.44 x 0.34 x 0.05 m inside) or 'tote' (0.40 x 0.30 x 0.20 m inside)"
    )
    gripper: str = _setting(
        "parallel",
        "the end effector: 'parallel' (the Franka hand), 'suction' (a 22 mm cup on a 0.3 m tool, with a "
        "seal model and the vacuum's force limits; 'suction10', 'suction16', 'suction32', 'suction40': "
        "other cups), or several joined by '+' on a tool changer ('parallel+suction', "
        "'suction+suction10'): the first mounted, another when only it reaches a part or the mounted one "
        "failed on it; a tool change counts 4 s, a cup change 2 s",
    )
    segmenter: str = _setting(
        "learned",
        "what finds and identifies the objects: 'learned' (the trained segmenter and template "
        "identification: the camera only), 'gt' (the renderer's masks and identities: ground truth, "
        "marked in the report), or 'package.module:Class'",
    )
    planner: str = _setting(
        Planner.SENSED.value,
        "what the hand is checked against: the depth image (sensed) or the other objects' true geometry "
        "(privileged: ground truth, marked in the report)",
        choices=tuple(Planner),
    )
    max_attempts: int | None = _setting(
        None, "pick attempts per episode (default 2 x objects); pushes and stirs are bounded by as many"
    )
    push: bool = _setting(
        True,
        "parallel jaw: refuse a target no grasp reaches (no_reachable_grasp) instead of pushing it into "
        "free space first (a 'pushed' row, counted apart from pick attempts)",
        flag="--no-push",
    )
    stir: bool = _setting(
        False,
        "at a dead end (nothing in view has a grasp or a push), sweep a tool through the pile, up to 3 "
        "times without a pick between, instead of ending the episode (rows with a push of kind 'stir', "
        "counted with the pushes; each stir's next attempt may find no grasp again, a refusal that counts)",
        flag="--stir",
    )
    pass_over: bool = _setting(
        True,
        "act on the chosen target even when no grasp reaches it (push or refuse it) instead of first "
        "picking another detection a grasp reaches (by default a cell plans its parts before it moves; a "
        "row's 'passed_over' lists the detections left)",
        flag="--no-pass-over",
    )
    depth_noise: bool = _setting(True, "perfect depth instead of sensor noise", flag="--no-depth-noise")
    attempt_timeout: float = _setting(
        DEFAULT_ATTEMPT_TIMEOUT,
        "seconds allowed for the estimates and plans of one attempt together (0: no limit); past it the "
        "attempt is recorded as 'timeout' and a worker that does not respond is replaced",
    )

    def __post_init__(self) -> None:
        from binpick.objects.library import SPLITS
        from binpick.sim.config import MAX_OBJECTS, BinConfig, check_gripper

        if self.object_names is not None:
            object.__setattr__(self, "object_names", tuple(self.object_names))
            if len(self.object_names) != self.objects:
                raise SettingsError(
                    f"object_names lists {len(self.object_names)} objects but objects is {self.objects}"
                )
        if not 1 <= int(self.objects) <= MAX_OBJECTS:
            raise SettingsError(f"objects must be 1 to {MAX_OBJECTS}, got {self.objects}")
        if self.split not in SPLITS:
            raise SettingsError(f"unknown split '{self.split}'; expected one of {SPLITS}")
        try:
            BinConfig.preset(self.bin)
            check_gripper(self.gripper)
        except ValueError as error:
            raise SettingsError(str(error)) from error
        if self.planner not in tuple(Planner):
            raise SettingsError(
                f"unknown planner '{self.planner}'; expected one of {[str(p) for p in Planner]}"
            )
        if self.max_attempts is not None and int(self.max_attempts) < 1:
            raise SettingsError(f"max_attempts must be at least 1 (or None), got {self.max_attempts}")
        if not math.isfinite(self.attempt_timeout) or self.attempt_timeout < 0:
            raise SettingsError(
                f"attempt_timeout must be >= 0 seconds (0: no limit), got {self.attempt_timeout}"
            )

    @property
    def attempts_per_episode(self) -> int:
        return self.max_attempts or 2 * self.objects

    def check_catalogue(self) -> None:
        """Load the catalogue once (a CatalogueError names what is wrong with it): done where a run
        starts, not each time settings are made."""
        if self.catalogue is not None:
            from binpick.objects.catalogue import load_catalogue

            load_catalogue(str(self.catalogue))

    def as_dict(self) -> dict:
        data = asdict(self)
        data["object_names"] = list(self.object_names) if self.object_names else None
        return data

    def with_(self, **changes: Any) -> PickSettings:
        """A copy with some settings changed (validated; an unknown name is a SettingsError)."""
        unknown = set(changes) - set(NAMES)
        if unknown:
            raise SettingsError(f"unknown settings {sorted(unknown)}; expected some of {sorted(NAMES)}")
        return replace(self, **changes)


NAMES: tuple[str, ...] = tuple(f.name for f in fields(PickSettings))


def add_arguments(parser: argparse.ArgumentParser, **defaults: Any) -> None:
    """One command-line flag per setting, its help from the field (`defaults` override the fields')."""
    for f in fields(PickSettings):
        default = defaults.get(f.name, f.default if f.default is not MISSING else None)
        flag = f.metadata.get("flag") or "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):  # flags that turn a default-on setting off, or a default-off one on
            words = f"{f.metadata['help']} ({f.name}: %(default)s)"
            action = "store_false" if f.default else "store_true"
            parser.add_argument(flag, dest=f.name, action=action, default=default, help=words)
        elif f.name == "object_names":
            parser.add_argument(
                flag, dest=f.name, type=parse_object_names, default=default, help=f.metadata["help"]
            )
        else:
            kind = {"int": int, "int | None": int, "float": float}.get(str(f.type), str)
            parser.add_argument(
                flag,
                dest=f.name,
                type=kind,
                default=default,
                choices=f.metadata["choices"],
                help=f.metadata["help"],
            )


def from_arguments(args: argparse.Namespace) -> PickSettings:
    """The settings the flags of `add_arguments` gave (`--object-names` sets the number of objects)."""
    return PickSettings(
        **objects_follow_names({name: getattr(args, name) for name in NAMES if hasattr(args, name)})
    )


def objects_follow_names(values: dict[str, Any]) -> dict[str, Any]:
    """Settings by name where a list of `object_names` also sets `objects` (the flag's and the
    environment's rule; `PickSettings` itself refuses a list whose length disagrees)."""
    if values.get("object_names"):
        return {**values, "objects": len(values["object_names"])}
    return values


def parse_object_names(text: str | None) -> tuple[str, ...] | None:
    """'a*2,b' -> ('a', 'a', 'b')."""
    if not text:
        return None
    names: list[str] = []
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, count = item.partition("*")
        try:
            copies = int(count) if count else 1
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"'{item}': N in 'name*N' must be a whole number") from error
        names += [name.strip()] * copies
    return tuple(names)
