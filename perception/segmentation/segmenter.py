"""The segmenter protocol, the registry of named segmenters, and loading a user's one by import path.

A segmenter finds the objects in an RGB-D frame and says which catalogue object each is: the catalogue
is the CAD models of the objects the user says are in the bin (as BOP lists the objects present), one
entry per copy. It sees the sensor observation only; a segmenter that declares `uses_ground_truth`
(`gt`, the upper bound) is also handed the renderer's truth, and every report marks it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

from binpick.objects.model import ObjectModel
from binpick.perception.errors import SegmenterError
from binpick.perception.segmentation.types import Detection
from binpick.sim.observation import Capture, GroundTruth, Observation, sensor_view

__all__ = [
    "BUILTIN_SEGMENTERS",
    "DEFAULT_SEGMENTER",
    "Segmenter",
    "available",
    "create",
    "register",
    "segment_frame",
    "uses_ground_truth",
]


@runtime_checkable
class Segmenter(Protocol):
    """Anything with a `name` and `segment(obs, catalogue) -> list[Detection]` (best first).

    Set the class attribute `uses_ground_truth = True` only for segmenters that read the renderer's
    masks: they are called as `segment(obs, catalogue, truth=...)`. An optional `prepare(catalogue)`
    is called once per bin before its first frame (to build per-object data such as templates).
    """

    name: str

    def segment(self, obs: Observation, catalogue: Sequence[ObjectModel]) -> list[Detection]: ...


DEFAULT_SEGMENTER = "learned"
BUILTIN_SEGMENTERS: dict[str, str] = {
    "learned": "binpick.perception.segmentation.learned:LearnedSegmenter",
    "gt": "binpick.perception.segmentation.gt:GroundTruthSegmenter",
}
_REGISTRY: dict[str, str | Callable[..., Segmenter]] = dict(BUILTIN_SEGMENTERS)


def register(name: str, entry_point: str | Callable[..., Segmenter]) -> None:
    """Make `create(name, **options)` build a segmenter from a factory or its import path."""
    _REGISTRY[name] = entry_point


def available() -> list[str]:
    return sorted(_REGISTRY)


def uses_ground_truth(segmenter: Segmenter) -> bool:
    return bool(getattr(segmenter, "uses_ground_truth", False))


def create(spec: str | Segmenter, **options: Any) -> Segmenter:
    """A registered segmenter by name ('name?key=value' options allowed), a user's one by import path
    'package.module:Class', or a segmenter object as it is."""
    if not isinstance(spec, str):
        segmenter = spec
    else:
        from binpick.perception.estimator import _from_import_path, parse_spec

        name, parsed = parse_spec(spec)
        options = {**parsed, **options}
        entry = _REGISTRY.get(name, name if ":" in name else None)
        if entry is None:
            raise SegmenterError(
                f"unknown segmenter '{name}'; registered: {', '.join(available())}; "
                "or give an import path 'package.module:Class'"
            )
        try:
            segmenter = entry(**options) if callable(entry) else _from_import_path(entry, options)
        except SegmenterError:
            raise
        except Exception as error:
            raise SegmenterError(f"segmenter '{name}' could not be built: {error}") from error
    if not isinstance(segmenter, Segmenter) or not isinstance(getattr(segmenter, "name", None), str):
        raise SegmenterError(
            f"'{spec}' gave a {type(segmenter).__name__}, which does not fit the segmenter protocol: it "
            "needs a str attribute `name` and a method `segment(obs, catalogue) -> list[Detection]`"
        )
    return segmenter


def segment_frame(
    segmenter: Segmenter, frame: Observation | Capture, catalogue: Sequence[ObjectModel]
) -> list[Detection]:
    """The one door to a segmenter: the sensor view, plus the truth only for ground-truth segmenters."""
    if not catalogue:
        raise SegmenterError("the catalogue is empty: name at least one object that may be in the bin")
    obs = sensor_view(frame)
    try:
        if uses_ground_truth(segmenter):
            truth: GroundTruth | None = frame.truth if isinstance(frame, Capture) else None
            if truth is None:
                raise SegmenterError(
                    f"segmenter '{segmenter.name}' needs the renderer's ground truth (a Capture)"
                )
            detections = segmenter.segment(obs, catalogue, truth=truth)
        else:
            detections = segmenter.segment(obs, catalogue)
    except SegmenterError:
        raise
    except Exception as error:
        raise SegmenterError(
            f"segmenter '{segmenter.name}' raised {type(error).__name__}: {error}"
        ) from error
    if not isinstance(detections, list):
        raise SegmenterError(
            f"segmenter '{segmenter.name}' returned a {type(detections).__name__}; expected a list of Detection"
        )
    for detection in detections:
        if not isinstance(detection, Detection) or detection.mask.shape != obs.depth.shape:
            raise SegmenterError(
                f"segmenter '{segmenter.name}' returned {type(detection).__name__}; expected Detection with "
                f"a mask of shape {obs.depth.shape}"
            )
    return detections
