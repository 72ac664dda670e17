"""The root of every binpick error, and the errors raised by the object library.

`BinpickError` lives here because `objects` is the package every other one builds on; each package has
its own `errors.py` (`sim.errors`, `perception.errors`, `tasks.errors`) whose classes derive from it and
keep a builtin base (ValueError, KeyError, RuntimeError, ...) so that existing `except` clauses work.
"""


class BinpickError(Exception):
    """Anything this project raises on purpose; the message says what was found and what was expected."""


class ObjectLoadError(BinpickError, ValueError):
    """A mesh or object description could not be turned into an ObjectModel.

    The message always says what was found and what was expected.
    """


class UnknownObjectError(BinpickError, KeyError):
    """An object name that the library does not know."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else "unknown object"


class CatalogueError(BinpickError, ValueError):
    """A catalogue file, folder or entry that cannot be used; the message names the entry and why."""
