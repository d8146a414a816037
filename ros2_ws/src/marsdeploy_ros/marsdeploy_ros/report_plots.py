"""Signal plots of a suite report as inline SVG (``marsdeploy_ros.report``): one sampled signal
over a window of sim time, its bounds as dashed lines, one sample marked. Plain SVG text, no
script and no fetch, so ``report.html`` stays one self-contained file.

A plot keeps the envelope of a long signal: beyond two points per pixel column the samples of
each column are reduced to their first, lowest, highest and last (a latch's ring stays visible);
a sample without data (NaN) breaks the line.
"""

from __future__ import annotations

import html
import itertools
import math

import numpy as np

PLOT_W, PLOT_H = 720, 200  # px of a plot
LEFT, RIGHT, TOP, BOTTOM = 64, 16, 24, 32  # px of margin around the plotting area
LINE, BOUND, MARK, WINDOW = "#1565c0", "#c62828", "#c62828", "#fff3e0"  # colours
_CLIP_IDS = itertools.count()


def _ticks(lo: float, hi: float, n: int = 5) -> list[tuple[float, str]]:
    """About ``n`` round tick values spanning [lo, hi], each with its label (as many decimals
    as the step needs: 180.05 and 180.1 stay apart)."""
    if not hi > lo:
        return [(lo, f"{lo:g}")]
    raw = (hi - lo) / n
    step = 10 ** math.floor(math.log10(raw))
    step *= next(m for m in (1, 2, 5, 10) if m * step >= raw)
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    first = math.ceil(lo / step) * step
    values = [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]
    return [(x, f"{x:.{decimals}f}") for x in values]


def _envelope(t: np.ndarray, v: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """At most four samples per pixel column (first, lowest, highest, last, in time order) when
    there are more than two per column; NaN samples kept (they break the line)."""
    if t.size <= 2 * columns:
        return t, v
    col = np.minimum(((t - t[0]) / max(t[-1] - t[0], 1e-300) * columns).astype(int), columns - 1)
    keep = np.zeros(t.size, bool)
    keep[np.flatnonzero(~np.isfinite(v))] = True
    starts = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    ends = np.r_[starts[1:], t.size]
    for a, b in zip(starts, ends, strict=True):
        seg = v[a:b]
        keep[a] = keep[b - 1] = True
        if np.isfinite(seg).any():
            keep[a + int(np.nanargmin(seg))] = keep[a + int(np.nanargmax(seg))] = True
    return t[keep], v[keep]


def signal_svg(
    t: np.ndarray,
    v: np.ndarray,
    *,
    title: str,
    unit: str = "",
    t0: float | None = None,
    t1: float | None = None,
    lo: float | None = None,
    hi: float | None = None,
    mark: tuple[float, float | None] | None = None,
    window: tuple[float, float] | None = None,
    css_class: str = "signal",
) -> str:
    """One signal (sim time ``t`` s, values ``v`` in ``unit``) from ``t0`` to ``t1`` (default: all
    of it) as an inline ``<svg>``: the bounds ``lo`` and ``hi`` dashed (None: none), the checked
    ``window`` shaded, the sample ``mark`` ((t, value); value None: no data, marked on the axis)
    circled, ``title`` above it. A signal with no sample in the range says so in the plot."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    a = float(t[0]) if t0 is None and t.size else (t0 or 0.0)
    b = float(t[-1]) if t1 is None and t.size else (t1 if t1 is not None else a + 1.0)
    if not b > a:
        b = a + 1e-3
    pad = 0.02 * (b - a)
    inside = (t >= a - pad) & (t <= b + pad)
    tw, vw = t[inside], v[inside]
    finite = vw[np.isfinite(vw)]
    # the value axis spans the checked window's samples (the whole range's without one), the
    # bounds and the mark: what lies beyond is cut at the frame, not squeezing the window flat
    scaled = vw if window is None else vw[(tw >= window[0]) & (tw <= window[1])]
    ys = [*scaled[np.isfinite(scaled)].tolist(), *(x for x in (lo, hi) if x is not None)]
    if mark is not None and mark[1] is not None and math.isfinite(mark[1]):
        ys.append(mark[1])
    y_lo, y_hi = (min(ys), max(ys)) if ys else (0.0, 1.0)
    if not y_hi > y_lo:
        y_lo, y_hi = y_lo - 1.0, y_hi + 1.0
    span = y_hi - y_lo
    y_lo, y_hi = y_lo - 0.05 * span, y_hi + 0.05 * span
    w, h = PLOT_W - LEFT - RIGHT, PLOT_H - TOP - BOTTOM

    def X(x: float) -> float:
        return LEFT + (x - a) / (b - a) * w

    def Y(y: float) -> float:
        return TOP + (y_hi - y) / (y_hi - y_lo) * h

    e = html.escape
    clip = f"clip{next(_CLIP_IDS)}"  # unique in the page: one clip path per plot
    parts = [
        f'<svg class="{e(css_class)}" width="{PLOT_W}" height="{PLOT_H}" '
        f'viewBox="0 0 {PLOT_W} {PLOT_H}" role="img" aria-label="{e(title)}">',
        f'<defs><clipPath id="{clip}"><rect x="{LEFT}" y="{TOP}" width="{w}" height="{h}"/>'
        "</clipPath></defs>",
        f'<text x="{LEFT}" y="14" font-size="12" font-weight="bold">{e(title)}</text>',
        f'<rect x="{LEFT}" y="{TOP}" width="{w}" height="{h}" fill="none" stroke="#888"/>',
    ]
    if window is not None:
        wa, wb = max(window[0], a), min(window[1], b)
        if wb > wa:
            parts.append(
                f'<rect class="window" x="{X(wa):.1f}" y="{TOP}" width="{X(wb) - X(wa):.1f}" '
                f'height="{h}" fill="{WINDOW}"/>'
            )
    for x, label in _ticks(a, b):
        parts.append(
            f'<text x="{X(x):.1f}" y="{PLOT_H - BOTTOM + 14}" font-size="10" '
            f'text-anchor="middle">{label}</text>'
        )
    parts.append(
        f'<text x="{LEFT + w}" y="{PLOT_H - 4}" font-size="10" text-anchor="end">t (s)</text>'
    )
    for y, label in _ticks(y_lo, y_hi, 4):
        parts.append(
            f'<text x="{LEFT - 4}" y="{Y(y) + 3:.1f}" font-size="10" '
            f'text-anchor="end">{label}</text>'
        )
    if unit:
        parts.append(f'<text x="4" y="{TOP + 10}" font-size="10">{e(unit)}</text>')
    for name, bound in (("lo", lo), ("hi", hi)):
        if bound is not None:
            parts.append(
                f'<line class="bound {name}" x1="{LEFT}" y1="{Y(bound):.1f}" x2="{LEFT + w}" '
                f'y2="{Y(bound):.1f}" stroke="{BOUND}" stroke-dasharray="6 3">'
                f"<title>{name} bound {bound:g} {e(unit)}</title></line>"
            )
    if tw.size:
        et, ev = _envelope(tw, vw, w)
        runs: list[list[str]] = [[]]
        for x, y in zip(et, ev, strict=True):
            if math.isfinite(y):
                runs[-1].append(f"{X(x):.1f},{Y(y):.1f}")
            elif runs[-1]:
                runs.append([])
        for pts in runs:
            if len(pts) == 1:
                x, y = pts[0].split(",")
                parts.append(
                    f'<circle cx="{x}" cy="{y}" r="1.5" fill="{LINE}" clip-path="url(#{clip})"/>'
                )
            elif pts:
                parts.append(
                    f'<polyline class="trace" points="{" ".join(pts)}" fill="none" '
                    f'stroke="{LINE}" stroke-width="1.2" clip-path="url(#{clip})"/>'
                )
    if not finite.size:
        parts.append(
            f'<text x="{LEFT + w / 2}" y="{TOP + h / 2}" font-size="12" text-anchor="middle">'
            "no sample in this window</text>"
        )
    if mark is not None:
        mt, mv = mark
        has = mv is not None and math.isfinite(mv)
        cy = Y(mv) if has else TOP + h
        label = f"{mv:.6g} {unit}".strip() if has else "no data"
        parts.append(
            f'<circle class="mark" cx="{X(mt):.1f}" cy="{cy:.1f}" r="5" fill="none" '
            f'stroke="{MARK}" stroke-width="2"><title>{e(label)} at {mt:.4f} s</title></circle>'
        )
    parts.append("</svg>")
    return "".join(parts)
