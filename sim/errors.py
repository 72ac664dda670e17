"""Errors raised while building, simulating or rendering scenes."""

from binpick.objects.errors import BinpickError


class SceneError(BinpickError, RuntimeError):
    """A scene could not be built or settled; the message says which object or setting."""


class RenderError(BinpickError, RuntimeError):
    """Off-screen rendering could not start; the message names what to install."""
