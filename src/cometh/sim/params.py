"""The documented-parameter helper of the simulator's configuration dataclasses."""

from __future__ import annotations

from dataclasses import field
from typing import Any

__all__ = ["param"]


def param(
    default: Any,
    doc: str,
    source: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    options: tuple[str, ...] | None = None,
) -> Any:
    """A documented configuration field.

    Args:
        default: the default (the ``panoptic`` value); tuples for sequences.
        doc: what the parameter does.
        source: where the default comes from (see the module docstring).
        unit: physical unit, e.g. ``"m"``, ``"s"``, ``"px"``.
        lo, hi: inclusive valid range of numbers (each element for tuples).
        options: valid values of a string (each element for tuples).
    """
    meta = {"doc": doc, "source": source, "unit": unit, "lo": lo, "hi": hi, "options": options}
    return field(default=default, metadata=meta)
