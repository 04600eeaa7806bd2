"""The exception hierarchy of cometh.

Every error the library raises on bad input derives from :class:`CometError`, so a
long-running process can catch one type. Messages name the problem and, where there is
a closed set of valid choices, list them.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "CometError",
    "ConfigError",
    "EvaluationError",
    "FormatError",
    "LayoutError",
    "ModelError",
    "ReidError",
    "SolverError",
    "UnknownIdError",
]


class CometError(Exception):
    """Root of every error raised by cometh on bad input or bad use."""


class LayoutError(CometError, KeyError):
    """An unknown keypoint layout or keypoint name."""

    def __str__(self) -> str:  # KeyError quotes its message; we do not want that.
        return str(self.args[0]) if self.args else ""


class ModelError(CometError):
    """Misuse of the body model: unknown segment, DOF or landmark, wrong shapes."""


class ConfigError(CometError):
    """An invalid configuration value."""


class SolverError(CometError, ArithmeticError):
    """A QP that no solver could solve (numerically infeasible or singular).

    Attributes:
        problem: the problem, as the solver was given it (for a QP, an object with
            ``H``, ``g``, ``lower`` and ``upper``), so that it can be stored and studied.
        reason: what the solver reported.
    """

    def __init__(self, reason: str, problem: object = None) -> None:
        self.reason = reason
        self.problem = problem
        super().__init__(f"no solution: {reason}")


class EvaluationError(CometError, ValueError):
    """Inputs to the evaluation that cannot be scored: inconsistent shapes or ids,
    duplicate timestamps, an unknown metric, a non-positive zero distance."""


class FormatError(CometError, ValueError):
    """Malformed data in one of the public file formats.

    Attributes:
        source: file name (or ``"<message>"`` for in-memory data).
        line: 1-based line number, or ``None`` for whole-document formats.
        field: dotted path of the offending field, e.g. ``"detections[0].keypoints[3]"``.
        problem: what is wrong.
    """

    def __init__(
        self, problem: str, *, source: str = "<data>", line: int | None = None, field: str = ""
    ) -> None:
        self.source = source
        self.line = line
        self.field = field
        self.problem = problem
        where = source if line is None else f"{source}:{line}"
        what = f" field '{field}':" if field else ""
        super().__init__(f"{where}:{what} {problem}")


class ReidError(CometError, ValueError):
    """Bad input to the re-identification gallery: a signature, position, velocity or
    time of the wrong shape or not finite, or an id the gallery already holds."""


class UnknownIdError(CometError, KeyError):
    """An id that is not (or no longer) held, e.g. by the re-identification gallery."""

    def __str__(self) -> str:  # KeyError quotes its message; we do not want that.
        return str(self.args[0]) if self.args else ""


def choices(options: Iterable[str]) -> str:
    """Format a list of valid options for an error message."""
    return ", ".join(sorted(options))
