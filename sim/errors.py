"""Errors raised while building, simulating or rendering scenes."""


class SceneError(RuntimeError):
    """A scene could not be built or settled; the message says which object or setting."""


class RenderError(RuntimeError):
    """Off-screen rendering could not start; the message names what to install."""
