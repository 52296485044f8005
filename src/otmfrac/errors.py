"""The exceptions users of otmfrac see.

Each maps to one exit status of the command line (see cli.py): SceneError -> 2,
InstabilityError -> 3. ResultFileError is raised when reading a result file back.
"""
from __future__ import annotations


class SceneError(ValueError):
    """Invalid scene input: the message names the dotted key, the value given and what was expected."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class InstabilityError(RuntimeError):
    """The explicit integration went numerically unstable.

    step and time locate it, cause says what was detected (e.g. "non-finite velocity",
    "inverted material point"), point is the position (x, y, z) where it was found, or None.
    """

    def __init__(self, message: str, step: int | None = None, time: float | None = None,
                 cause: str | None = None, point: tuple[float, float, float] | None = None):
        super().__init__(message)
        self.step = step
        self.time = time
        self.cause = cause
        self.point = point


class ResultFileError(ValueError):
    """A file that should be an otmfrac result is not readable as one; the message names the file."""

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.path = path
