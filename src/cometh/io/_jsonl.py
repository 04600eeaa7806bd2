"""JSON Lines plumbing shared by the format modules: strict parsing, checked fields.

Python's :mod:`json` accepts the non-standard tokens ``NaN`` and ``Infinity``; every
reader here rejects them, because a non-finite coordinate is never valid data.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from cometh.errors import FormatError, LayoutError
from cometh.layouts import Layout, get_layout

T = TypeVar("T")
_W = TypeVar("_W", bound="JsonlWriter")
OnError = Literal["raise", "skip"]
log = logging.getLogger("cometh.io")


def _reject_constant(token: str) -> float:
    raise ValueError(f"non-finite number {token} is not allowed")


def loads_strict(text: str) -> Any:
    """Parse JSON, rejecting ``NaN``/``Infinity``."""
    return json.loads(text, parse_constant=_reject_constant)


class Ctx:
    """Where a value came from, for error messages: source file, line, field path."""

    __slots__ = ("line", "source")

    def __init__(self, source: str, line: int | None) -> None:
        self.source = source
        self.line = line

    def error(self, field: str, problem: str) -> FormatError:
        return FormatError(problem, source=self.source, line=self.line, field=field)


def get(obj: Any, key: str, ctx: Ctx, prefix: str = "", *, required: bool = True) -> Any:
    if not isinstance(obj, dict):
        raise ctx.error(prefix.rstrip("."), f"expected a JSON object, got {type(obj).__name__}")
    if key not in obj:
        if required:
            raise ctx.error(prefix + key, "missing required field")
        return None
    return obj[key]


def as_float(v: Any, ctx: Ctx, field: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ctx.error(field, f"expected a number, got {json.dumps(v)[:40]}")
    f = float(v)
    if not math.isfinite(f):
        raise ctx.error(field, "number is not finite")
    return f


def as_str(v: Any, ctx: Ctx, field: str) -> str:
    if not isinstance(v, str) or not v:
        raise ctx.error(field, f"expected a non-empty string, got {json.dumps(v)[:40]}")
    return v


def as_layout(v: Any, ctx: Ctx, field: str) -> Layout:
    """A registered layout name -> its :class:`~cometh.layouts.Layout`."""
    name = as_str(v, ctx, field)
    try:
        return get_layout(name)
    except LayoutError as exc:
        raise ctx.error(field, str(exc)) from None


def as_list(v: Any, ctx: Ctx, field: str) -> list[Any]:
    if not isinstance(v, list):
        raise ctx.error(field, f"expected a list, got {type(v).__name__}")
    return v


def as_points(v: Any, n: int, ctx: Ctx, field: str) -> NDArray[np.float64]:
    """A list of ``n`` entries, each ``[x, y, z]`` (finite) or ``null`` -> (n, 3), NaN missing."""
    lst = as_list(v, ctx, field)
    if len(lst) != n:
        raise ctx.error(field, f"expected {n} keypoints for this layout, got {len(lst)}")
    out = np.full((n, 3), np.nan)
    for i, p in enumerate(lst):
        if p is None:
            continue
        if not isinstance(p, list) or len(p) != 3:
            raise ctx.error(f"{field}[{i}]", "expected [x, y, z] or null")
        out[i] = [as_float(c, ctx, f"{field}[{i}]") for c in p]
    return out


def as_unit_floats(v: Any, n: int, ctx: Ctx, field: str) -> NDArray[np.float64]:
    """A list of ``n`` numbers in [0, 1]."""
    lst = as_list(v, ctx, field)
    if len(lst) != n:
        raise ctx.error(field, f"expected {n} values, got {len(lst)}")
    out = np.array([as_float(c, ctx, f"{field}[{i}]") for i, c in enumerate(lst)], dtype=float)
    if out.size and (out.min() < 0.0 or out.max() > 1.0):
        raise ctx.error(field, "values must lie in [0, 1]")
    return out


def points_to_json(points: NDArray[np.floating]) -> list[list[float] | None]:
    """(n, 3) array -> list of ``[x, y, z]``, ``None`` where any coordinate is NaN."""
    a = np.asarray(points, dtype=float)
    missing = np.isnan(a).any(axis=1).tolist()
    return [None if m else row for row, m in zip(a.tolist(), missing, strict=True)]


def iter_jsonl(
    path: str | Path | IO[str],
    parse: Callable[[Any, Ctx], T],
    on_error: OnError = "raise",
) -> Iterator[T]:
    """Stream a JSON Lines file, parsing each non-blank line with ``parse``.

    Args:
        path: file path or an open text stream.
        parse: turns one decoded JSON value into a record, raising :class:`FormatError`.
        on_error: ``"raise"`` stops at the first bad line; ``"skip"`` logs a warning
            naming the line and the problem, and goes on.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    if isinstance(path, (str, Path)):
        with open(path, encoding="utf-8") as fh:
            yield from _iter(fh, str(path), parse, on_error)
    else:
        yield from _iter(path, getattr(path, "name", "<stream>"), parse, on_error)


def _iter(
    fh: IO[str], source: str, parse: Callable[[Any, Ctx], T], on_error: OnError
) -> Iterator[T]:
    for lineno, text in enumerate(fh, start=1):
        if not text.strip():
            continue
        ctx = Ctx(source, lineno)
        try:
            try:
                obj = loads_strict(text)
            except ValueError as exc:
                raise ctx.error("", f"invalid JSON: {exc}") from None
            yield parse(obj, ctx)
        except FormatError as exc:
            if on_error == "raise":
                raise
            log.warning("skipping bad line: %s", exc)


class JsonlWriter:
    """Write records one JSON object per line; use as a context manager.

    ``to_obj`` turns a record into a JSON-serialisable dict. Lines are compact and
    keys keep their insertion order, so the same records give the same bytes.
    """

    def __init__(self, path: str | Path, to_obj: Callable[[Any], dict[str, Any]]) -> None:
        self._fh: IO[str] = open(path, "w", encoding="utf-8")
        self._to_obj = to_obj

    def write(self, record: Any) -> None:
        self._fh.write(json.dumps(self._to_obj(record), separators=(",", ":"), allow_nan=False))
        self._fh.write("\n")

    def close(self) -> None:
        self._fh.close()

    def __enter__(self: _W) -> _W:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
