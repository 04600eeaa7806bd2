"""A minimal progress bar on stderr for long CLI work (silent when not a terminal)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(
    items: Iterable[T], total: int | None, label: str, *, enabled: bool = True
) -> Iterator[T]:
    """Yield ``items``, drawing ``label [####    ] k/total`` on stderr at most 10 times a second."""
    show = enabled and sys.stderr.isatty()
    start = last = time.monotonic()
    k = 0
    for k, item in enumerate(items, start=1):
        yield item
        now = time.monotonic()
        if show and (now - last > 0.1 or k == total):
            last = now
            if total:
                filled = int(30 * k / total)
                bar = "#" * filled + " " * (30 - filled)
                sys.stderr.write(f"\r{label} [{bar}] {k}/{total} {now - start:5.1f}s")
            else:
                sys.stderr.write(f"\r{label} {k} {now - start:5.1f}s")
            sys.stderr.flush()
    if show:
        sys.stderr.write("\n")
