"""Errors raised by the estimators, their registry and their checkpoints."""

from binpick.objects.errors import BinpickError


class EstimatorError(BinpickError, ValueError):
    """An estimator name or import path that does not give a usable estimator."""


class CheckpointError(BinpickError, FileNotFoundError):
    """No usable MatchU checkpoint."""


class NoDepthError(BinpickError, ValueError):
    """The target has no usable depth inside its mask."""


class SegmenterError(BinpickError, ValueError):
    """A segmenter name, checkpoint or catalogue that does not give usable detections."""
