"""Errors raised by picking and campaigns."""

from objects.errors import BinpickError


class CampaignError(BinpickError, RuntimeError):
    """A campaign that cannot start or resume (the message says why and what to do)."""


class SimulationUnstable(BinpickError, RuntimeError):
    """The physics diverged (NaN state or bad accelerations)."""
