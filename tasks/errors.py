"""Errors raised by picking and campaigns."""

from binpick.objects.errors import BinpickError


class CampaignError(BinpickError, RuntimeError):
    """A campaign that cannot start or resume (the message says why and what to do)."""


class CampaignInterrupted(CampaignError):
    """A campaign stopped by SIGINT or SIGTERM: the finished episodes are kept, `--resume` continues."""

    def __init__(self, message: str, signal_number: int) -> None:
        super().__init__(message)
        self.signal_number = signal_number


class SimulationUnstable(BinpickError, RuntimeError):
    """The physics diverged (NaN state or bad accelerations)."""


class PlanningInputError(BinpickError, ValueError):
    """An observation the planner cannot plan from (a camera pose that is not rigid, wrong shapes)."""


class SettingsError(BinpickError, ValueError):
    """A pick setting that cannot be used (tasks.settings.PickSettings): the message names it and what
    it may be."""
