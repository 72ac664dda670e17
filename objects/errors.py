"""Errors raised by the object library."""


class ObjectLoadError(ValueError):
    """A mesh or object description could not be turned into an ObjectModel.

    The message always says what was found and what was expected.
    """


class UnknownObjectError(KeyError):
    """An object name that the library does not know."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else "unknown object"
