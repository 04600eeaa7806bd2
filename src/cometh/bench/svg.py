"""Inline SVG charts for the report (no plotting library): line charts and top-down
trajectory panels. Pure functions from data to an ``<svg>`` string; coordinates are
mapped linearly from the data bounds to the plot box (y up)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

__all__ = ["PALETTE", "Series", "line_chart", "trajectory_panel"]

PALETTE: tuple[str, ...] = (
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
"""Colours, cycled by series or identity."""


@dataclass(frozen=True)
class Series:
    """One line: ``name`` in the legend, points (x, y), colour, dashed or not."""

    name: str
    x: Sequence[float]
    y: Sequence[float]
    color: str = PALETTE[0]
    dashed: bool = False


@dataclass(frozen=True)
class _Box:
    x0: float
    x1: float
    y0: float
    y1: float
    left: float
    top: float
    w: float
    h: float

    def px(self, x: float) -> float:
        return self.left + (x - self.x0) / ((self.x1 - self.x0) or 1.0) * self.w

    def py(self, y: float) -> float:
        return self.top + self.h - (y - self.y0) / ((self.y1 - self.y0) or 1.0) * self.h


def _bounds(values: Sequence[float], pad: float = 0.0) -> tuple[float, float]:
    v = [x for x in values if math.isfinite(x)]
    if not v:
        return 0.0, 1.0
    lo, hi = min(v), max(v)
    span = (hi - lo) or 1.0
    return lo - pad * span, hi + pad * span


def _axes(b: _Box, xlabel: str, ylabel: str) -> list[str]:
    out = [f'<rect x="{b.left}" y="{b.top}" width="{b.w}" height="{b.h}" fill="none" '
           f'stroke="#999"/>']  # fmt: skip
    for i in range(5):
        fx = b.x0 + (b.x1 - b.x0) * i / 4
        fy = b.y0 + (b.y1 - b.y0) * i / 4
        out.append(f'<text x="{b.px(fx):.1f}" y="{b.top + b.h + 14}" font-size="10" '
                   f'text-anchor="middle">{fx:.3g}</text>')  # fmt: skip
        out.append(f'<text x="{b.left - 4}" y="{b.py(fy) + 3:.1f}" font-size="10" '
                   f'text-anchor="end">{fy:.3g}</text>')  # fmt: skip
    out.append(f'<text x="{b.left + b.w / 2}" y="{b.top + b.h + 30}" font-size="11" '
               f'text-anchor="middle">{escape(xlabel)}</text>')  # fmt: skip
    out.append(f'<text x="12" y="{b.top + b.h / 2}" font-size="11" text-anchor="middle" '
               f'transform="rotate(-90 12 {b.top + b.h / 2})">{escape(ylabel)}</text>')  # fmt: skip
    return out


def _polyline(b: _Box, xs: Sequence[float], ys: Sequence[float], color: str, dashed: bool,
              width: float = 1.5) -> str:  # fmt: skip
    pts = " ".join(
        f"{b.px(x):.1f},{b.py(y):.1f}"
        for x, y in zip(xs, ys, strict=True)
        if math.isfinite(x) and math.isfinite(y)
    )
    dash = ' stroke-dasharray="5,3"' if dashed else ""
    return f'<polyline points="{pts}" fill="none" stroke="{color}" stroke-width="{width}"{dash}/>'


def line_chart(
    series: Sequence[Series], title: str, xlabel: str, ylabel: str,
    width: int = 560, height: int = 320, y_zero: bool = True,
) -> str:  # fmt: skip
    """A line chart of ``series`` with axes, ticks and a legend (y from 0 if ``y_zero``)."""
    xs = [x for s in series for x in s.x]
    ys = [y for s in series for y in s.y] + ([0.0] if y_zero else [])
    (x0, x1), (y0, y1) = _bounds(xs), _bounds(ys, 0.05)
    b = _Box(x0, x1, y0, y1, 56, 28, width - 190, height - 70)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif">',
           f'<text x="{width / 2}" y="16" font-size="13" text-anchor="middle">'
           f"{escape(title)}</text>",
           *_axes(b, xlabel, ylabel)]  # fmt: skip
    for i, s in enumerate(series):
        out.append(_polyline(b, s.x, s.y, s.color, s.dashed))
        for x, y in zip(s.x, s.y, strict=True):
            if math.isfinite(x) and math.isfinite(y):
                out.append(f'<circle cx="{b.px(x):.1f}" cy="{b.py(y):.1f}" r="2.5" '
                           f'fill="{s.color}"/>')  # fmt: skip
        ly = 36 + 16 * i
        lx = b.left + b.w + 12
        dash = ' stroke-dasharray="5,3"' if s.dashed else ""
        out.append(f'<line x1="{lx}" y1="{ly}" x2="{lx + 18}" y2="{ly}" stroke="{s.color}" '
                   f'stroke-width="2"{dash}/>')  # fmt: skip
        out.append(f'<text x="{lx + 22}" y="{ly + 4}" font-size="11">{escape(s.name)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def trajectory_panel(
    paths: Sequence[tuple[int, Sequence[float], Sequence[float]]], title: str,
    bounds: tuple[float, float, float, float], size: int = 260,
) -> str:  # fmt: skip
    """Top-down paths ``(id, x, y)`` (m) in a square panel over ``bounds``
    (x0, x1, y0, y1); one colour per id, a dot where each path starts."""
    x0, x1, y0, y1 = bounds
    span = max(x1 - x0, y1 - y0) or 1.0
    b = _Box(x0, x0 + span, y0, y0 + span, 40, 26, size - 56, size - 66)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
           f'font-family="sans-serif">',
           f'<text x="{size / 2}" y="16" font-size="12" text-anchor="middle">'
           f'{escape(title)} ({len(paths)} ids)</text>',
           *_axes(b, "x (m)", "y (m)")]  # fmt: skip
    for ident, xs, ys in paths:
        color = PALETTE[ident % len(PALETTE)]
        out.append(_polyline(b, xs, ys, color, False, 1.0))
        if xs:
            out.append(f'<circle cx="{b.px(xs[0]):.1f}" cy="{b.py(ys[0]):.1f}" r="2.5" '
                       f'fill="{color}"/>')  # fmt: skip
    out.append("</svg>")
    return "\n".join(out)
