"""The estimator protocol, the registry of named estimators, and loading a user's estimator by path."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from binpick.perception.errors import EstimatorError
from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Observation

__all__ = [
    "BUILTIN_ESTIMATORS",
    "EstimatorError",
    "EstimatorRef",
    "EstimatorSpec",
    "PoseEstimator",
    "available",
    "create",
    "parse_spec",
    "register",
]


@runtime_checkable
class PoseEstimator(Protocol):
    """Anything with a `name` and `estimate(obs, target) -> PoseEstimate | None`.

    Return None when no pose can be given (the target counts as not estimated). Set the class attribute
    `uses_ground_truth = True` only for oracles: they alone receive `target.T_cam_obj_true`.
    """

    name: str

    def estimate(self, obs: Observation, target: Target) -> PoseEstimate | None:
        """The pose of `target` in the camera frame.

        Args:
            obs: the sensor observation (RGB, depth, intrinsics, camera pose), never the ground truth.
            target: the segment's mask and the identified CAD model.

        Returns:
            The estimate, or None when the estimator can give no pose.
        """
        ...


@dataclass(frozen=True)
class EstimatorSpec:
    """A registered estimator: a factory, or the import path 'package.module:Factory' of one (imported
    when first built, as Gymnasium does with entry points), with default options."""

    entry_point: str | Callable[..., PoseEstimator]
    defaults: dict[str, Any] = field(default_factory=dict)

    def make(self, **options: Any) -> PoseEstimator:
        options = {**self.defaults, **options}
        if callable(self.entry_point):
            return self.entry_point(**options)
        return _from_import_path(self.entry_point, options)


# The built-in estimators, by entry point: nothing is imported until one is built.
BUILTIN_ESTIMATORS: dict[str, EstimatorSpec] = {
    "matchu": EstimatorSpec("binpick.perception.matchu.estimator:MatchUEstimator", {"preset": "matchu"}),
    "matchu-fast": EstimatorSpec(
        "binpick.perception.matchu.estimator:MatchUEstimator", {"preset": "matchu-fast"}
    ),
    "matchu-accurate": EstimatorSpec(
        "binpick.perception.matchu.estimator:MatchUEstimator", {"preset": "matchu-accurate"}
    ),
    "ppf": EstimatorSpec("binpick.perception.baselines.ppf:PPFEstimator"),
    # PPF's hypotheses through MatchU's pose step: the baseline every claim about MatchU's network is
    # measured against.
    "ppf-verified": EstimatorSpec("binpick.perception.matchu.estimator:PPFVerifiedEstimator"),
    "fpfh": EstimatorSpec("binpick.perception.baselines.fpfh:FPFHEstimator"),
    "oracle": EstimatorSpec("binpick.perception.baselines.oracle:OracleEstimator"),
    "oracle-noisy": EstimatorSpec("binpick.perception.baselines.oracle:NoisyOracleEstimator"),
}
_REGISTRY: dict[str, EstimatorSpec] = dict(BUILTIN_ESTIMATORS)


def register(name: str, entry_point: str | Callable[..., PoseEstimator], **defaults: Any) -> None:
    """Make `create(name, **options)` build an estimator with `factory(**defaults, **options)`.

    Args:
        name: the registry name (what `--estimators` and campaign rows call it).
        entry_point: the factory, or its import path 'package.module:Factory'.
        **defaults: options every estimator of this name gets unless `create` overrides them.
    """
    _REGISTRY[name] = EstimatorSpec(entry_point, dict(defaults))


def available() -> list[str]:
    """The registered estimator names, sorted."""
    return sorted(_REGISTRY)


def _from_import_path(path: str, options: dict[str, Any]) -> PoseEstimator:
    module_name, _, attribute = path.partition(":")
    if not module_name or not attribute:
        raise EstimatorError(f"estimator path '{path}' must look like 'package.module:ClassOrFactory'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise EstimatorError(
            f"estimator path '{path}': cannot import module '{module_name}': {error}"
        ) from error
    try:
        factory = getattr(module, attribute)
    except AttributeError as error:
        raise EstimatorError(
            f"estimator path '{path}': module '{module_name}' has no '{attribute}'"
        ) from error
    try:
        estimator = factory(**options) if callable(factory) else factory
    except TypeError as error:
        raise EstimatorError(f"estimator path '{path}': could not construct it: {error}") from error
    return estimator


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """'name?key=value&key2=value2' -> (name, options); values are read as JSON where they parse
    ('20' -> 20, 'false' -> False), else kept as strings."""
    import json

    name, _, option_text = spec.partition("?")
    if not name:
        raise EstimatorError(f"estimator spec '{spec}' has no name")
    options: dict[str, Any] = {}
    for item in filter(None, option_text.split("&")):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise EstimatorError(f"estimator spec '{spec}': option '{item}' must look like key=value")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    return name, options


@dataclass(frozen=True)
class EstimatorRef:
    """An estimator to build, parsed once where it enters (a command line, a campaign's config): its
    registry name or import path and its options. `text` is how it was written ('name?key=value&...'):
    campaign rows and summaries are keyed by it."""

    name: str
    options: dict[str, Any] = field(default_factory=dict, hash=False)
    text: str = ""

    @classmethod
    def parse(cls, text: str) -> EstimatorRef:
        """'name?key=value&key2=value2' as a reference (EstimatorError for a malformed one)."""
        name, options = parse_spec(text)
        return cls(name, options, text)

    def create(self) -> PoseEstimator:
        """Build the estimator (EstimatorError when the name is unknown or the result is no estimator)."""
        return create(self.name, **self.options)

    def __str__(self) -> str:
        return self.text or self.name


def create(name: str, **options: Any) -> PoseEstimator:
    """A registered estimator by name, or a user's one by import path.

    Args:
        name: a registry name (`available()`) or an import path 'package.module:Class'.
        **options: keyword arguments for the estimator's factory.

    Returns:
        The estimator, checked against the protocol (a str `name` and `estimate(obs, target)`).

    Raises:
        EstimatorError: an unknown name, an import path that does not import, a factory that refuses
            the options, or an object that does not fit the protocol.
    """
    if ":" in name:
        estimator = _from_import_path(name, options)
    elif name in _REGISTRY:
        estimator = _REGISTRY[name].make(**options)
    else:
        raise EstimatorError(
            f"unknown estimator '{name}'; registered: {', '.join(sorted(_REGISTRY))}; "
            "or give an import path 'package.module:Class'"
        )
    if not isinstance(estimator, PoseEstimator) or not isinstance(getattr(estimator, "name", None), str):
        raise EstimatorError(
            f"'{name}' gave a {type(estimator).__name__}, which does not fit the estimator protocol: it needs "
            "a str attribute `name` and a method `estimate(obs, target) -> PoseEstimate | None`"
        )
    return estimator
