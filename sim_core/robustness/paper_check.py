"""The paper's Section 6 findings as checkable statements (docs/paper_check.md, S01-S16).

Each statement is evaluated on a grid result and the design point's sigma levels; comparisons of
sigma levels use only points whose status under the dispersion is success (every margin
positive). The definitions and thresholds are the ones written in docs/paper_check.md before any
grid was checked; this module implements them, it does not choose them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_text
from .analysis import PAPER_CHOICE, GridResult
from .sigma import FAILURE, SUCCESS, PointSigma

DESIGN = PAPER_CHOICE  # (F, T_SR) = (0.7, 1.0 s)
TOL = 1e-9
S01_LEVEL = 5.0  # n_min_total at the design point above this
S08_RANGE = (0.35, 0.65)  # the smallest F deploying under pitch within this


@dataclass(frozen=True)
class Statement:
    id: str
    paper: str  # the paper's words (Sec. 6)
    checked: str  # what is measured
    threshold: str
    measured: str
    passed: bool


def _median(values: list[float]) -> float:
    v = [x for x in values if not math.isnan(x)]
    return float(np.median(v)) if v else math.nan


def _fmt(x: float) -> str:
    if isinstance(x, str):
        return x
    if math.isnan(x):
        return "no successful point"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.2f}"


class _Grid:
    """The point sets of the definitions."""

    def __init__(self, grid: GridResult):
        self.grid = grid
        self.points = grid.points  # (F, T_SR) -> PointSigma

    def plus(self, d: str) -> dict[tuple[float, float], PointSigma]:
        """P+(d): points whose status under dispersion d is success."""
        return {k: p for k, p in self.points.items() if p.status.get(d) == SUCCESS}

    def plus_all(self) -> dict[tuple[float, float], PointSigma]:
        """P+: points successful under every dispersion."""
        return {k: p for k, p in self.points.items() if p.overall_status == SUCCESS}

    @staticmethod
    def inside(k: tuple[float, float], f_below: float, t_lo: float, t_hi: float) -> bool:
        return k[0] < f_below - TOL and t_lo - TOL <= k[1] <= t_hi + TOL


def _box_medians(pts: dict, get: Callable[[PointSigma], float], box: tuple) -> tuple[float, float]:
    ins = [get(p) for k, p in pts.items() if _Grid.inside(k, *box)]
    out = [get(p) for k, p in pts.items() if not _Grid.inside(k, *box)]
    return _median(ins), _median(out)


def _counts(values: list[str]) -> list[tuple[str, int]]:
    c: dict[str, int] = {}
    for v in values:
        c[v] = c.get(v, 0) + 1
    return sorted(c.items(), key=lambda kv: (-kv[1], kv[0]))


def lowest_deploying_F(Fs, T_SRs, pitch_status: Callable[[float, float], str]) -> float | None:
    """The smallest F of the grid from which every larger F deploys under pitch: at least half
    of the T_SR values without a failure of the pitch dispersion's runs (pitch_status(F, T_SR))."""
    f_min = None
    for f in sorted((float(x) for x in Fs), reverse=True):
        ok = sum(pitch_status(f, float(t)) != FAILURE for t in T_SRs)
        if ok < len(T_SRs) / 2:
            break
        f_min = f
    return f_min


def f_min_under_pitch(grid: GridResult) -> float | None:
    """lowest_deploying_F of a grid result."""
    return lowest_deploying_F(
        grid.F, grid.T_SR, lambda f, t: grid.points[(f, t)].status.get("pitch")
    )


def s01_holds(n_min_total: float) -> bool:
    return n_min_total > S01_LEVEL


def s08_holds(f_min: float | None) -> bool:
    return f_min is not None and S08_RANGE[0] - TOL <= f_min <= S08_RANGE[1] + TOL


def paper_check(grid: GridResult, design: PointSigma) -> list[Statement]:
    """S01-S16 of docs/paper_check.md on a grid and the design point's sigma levels."""
    g = _Grid(grid)
    out: list[Statement] = []

    def add(id_: str, paper: str, checked: str, threshold: str, measured: str, ok: bool) -> None:
        out.append(Statement(id_, paper, checked, threshold, measured, bool(ok)))

    add(
        "S01",
        "n_min_total of the design point is more than 5",
        "n_min_total at (0.7, 1.0)",
        f"> {S01_LEVEL:g}",
        _fmt(design.n_min_total),
        s01_holds(design.n_min_total),
    )

    # the grid points next to the design point: F 0.675 and 0.75, T_SR 0.9, 1.0, 1.1
    dF = float(np.min(np.diff(grid.F))) if len(grid.F) > 1 else 0.0
    neigh = [
        p.n_min_total
        for k, p in g.points.items()
        if abs(k[0] - DESIGN[0]) < dF + TOL and abs(k[1] - DESIGN[1]) <= 0.1 + TOL
    ]
    low = min(neigh) if neigh else math.nan
    add(
        "S02",
        "the sigma level around the design point is also relatively high",
        f"smallest n_min_total of the {len(neigh)} neighbours",
        ">= 3",
        _fmt(low),
        bool(neigh) and low >= 3,
    )

    pd = g.plus("drop_speed")
    share = np.mean([p.n_min["drop_speed"] > 5 for p in pd.values()]) if pd else math.nan
    add(
        "S03",
        "drop speed: n_min above 5 over a large region",
        "share of P+(drop_speed) with n_min[drop_speed] > 5",
        ">= 0.5",
        _fmt(share),
        bool(pd) and share >= 0.5,
    )

    pg = g.plus("gust")
    m_g = _median([p.n["gust"]["hinge_moment"] for p in pg.values()])
    m_d = _median([p.n["drop_speed"]["hinge_moment"] for p in pd.values()])
    add(
        "S04",
        "gust: the hinge-moment sigma level is lower than under drop speed",
        "median n[gust][hinge] vs median n[drop_speed][hinge]",
        "gust < drop speed",
        f"{_fmt(m_g)} vs {_fmt(m_d)}",
        m_g < m_d,
    )

    share = np.mean([p.E_star["gust"] == "hinge_moment" for p in pg.values()]) if pg else math.nan
    add(
        "S05",
        "gust: the contributing evaluation of n_min is the hinge moment",
        "share of P+(gust) with E*[gust] = hinge moment",
        "> 0.5",
        _fmt(share),
        bool(pg) and share > 0.5,
    )

    ins, outs = _box_medians(pg, lambda p: p.n_min["gust"], (0.8, 0.2, 1.2))
    add(
        "S06",
        "gust: high sigma level for F < 0.8, T_SR 0.2-1.2 s",
        "median n_min[gust] inside vs outside the box",
        "inside > outside",
        f"{_fmt(ins)} vs {_fmt(outs)}",
        ins > outs,
    )

    pp = g.plus("pitch")
    m_p = _median([p.n["pitch"]["load_factor"] for p in pp.values()])
    m_pd = _median([p.n["drop_speed"]["load_factor"] for p in pd.values()])
    m_pg = _median([p.n["gust"]["load_factor"] for p in pg.values()])
    add(
        "S07",
        "pitch: the load-factor sigma level is lower than under drop speed and gust",
        "median n[pitch][load factor] vs drop speed, gust",
        "pitch below both",
        f"{_fmt(m_p)} vs {_fmt(m_pd)}, {_fmt(m_pg)}",
        m_p < m_pd and m_p < m_pg,
    )

    f_min = f_min_under_pitch(grid)
    add(
        "S08",
        "pitch: the lower limit of the successful F increased to 0.5",
        "smallest F deploying under pitch",
        f"{S08_RANGE[0]:g} <= F_min <= {S08_RANGE[1]:g}",
        "none" if f_min is None else f"{f_min:g}",
        s08_holds(f_min),
    )

    low_f = [p for k, p in g.points.items() if k[0] <= 0.3 + TOL]
    share = np.mean([p.status.get("pitch") == FAILURE for p in low_f]) if low_f else math.nan
    add(
        "S09",
        "the wings could not be deployed in the low-torque design",
        "share of points with F <= 0.3 failing under pitch",
        ">= 0.9",
        _fmt(share),
        bool(low_f) and share >= 0.9,
    )

    med = {d: _median([p.n_min[d] for p in g.plus(d).values()]) for d in grid.dispersions}
    best = max((d for d in med if not math.isnan(med[d])), key=med.__getitem__, default="none")
    add(
        "S10",
        "height: the effect is lower than the others, sigma levels relatively high",
        "the dispersion with the highest median n_min",
        "height",
        f"{best} ({', '.join(f'{d} {_fmt(v)}' for d, v in med.items())})",
        best == "height",
    )

    pa = g.plus_all()
    box = (0.8, 0.4, 1.3)
    ins, outs = _box_medians(pa, lambda p: p.n_min_total, box)
    top = max(pa, key=lambda k: pa[k].n_min_total) if pa else None
    top_in = top is not None and _Grid.inside(top, *box)
    add(
        "S11",
        "n_min_total: high region at F < 0.8, T_SR 0.4-1.3 s",
        "median n_min_total inside vs outside the box; where the maximum lies",
        "inside > outside, maximum inside",
        f"{_fmt(ins)} vs {_fmt(outs)}; maximum at "
        + ("none" if top is None else f"F {top[0]:g}, T_SR {top[1]:g}"),
        ins > outs and top_in,
    )

    if len(pa) >= 3:
        from scipy.stats import rankdata

        keys = list(pa)
        fs = rankdata([k[0] for k in keys])
        ns = rankdata([pa[k].n_min_total for k in keys])
        rho = float(np.corrcoef(fs, ns)[0, 1]) if np.std(fs) > 0 and np.std(ns) > 0 else math.nan
    else:
        rho = math.nan
    add(
        "S12",
        "a low F yields a high sigma level",
        "Spearman rank correlation of F and n_min_total over P+",
        "< 0",
        _fmt(rho),
        rho < 0,
    )

    v = _counts([p.V_contributing for p in pa.values()])
    add(
        "S13",
        "the gust has a high impact in general (V_contributing)",
        "the most frequent V_contributing over P+",
        "gust",
        ", ".join(f"{k} {n}" for k, n in v) or "no successful point",
        bool(v) and v[0][0] == "gust",
    )

    e = _counts([p.E_contributing for p in pa.values()])
    top2 = {k for k, _ in e[:2]}
    add(
        "S14",
        "the load factor and the hinge moment have a high impact (E_contributing)",
        "the two most frequent E_contributing over P+",
        "load factor and hinge moment",
        ", ".join(f"{k} {n}" for k, n in e) or "no successful point",
        top2 == {"load_factor", "hinge_moment"},
    )

    hi = [p for k, p in pa.items() if _Grid.inside(k, *box)]
    pairs = [(p.V_contributing, p.E_contributing) for p in hi]
    a = pairs.count(("pitch", "load_factor"))
    b = pairs.count(("gust", "hinge_moment"))
    share = (a + b) / len(pairs) if pairs else math.nan
    add(
        "S15",
        "in the high-sigma region: load factor by pitch and hinge moment by gust",
        "(pitch, load factor) and (gust, hinge moment) among P+ in the S11 box",
        "both occur, together >= 0.6",
        f"{a} + {b} of {len(pairs)} points ({_fmt(share)})",
        a > 0 and b > 0 and share >= 0.6,
    )

    st = {d: design.status.get(d) for d in grid.dispersions}
    add(
        "S16",
        "the design point can safely deploy",
        "status at (0.7, 1.0) per dispersion",
        "success for all four",
        ", ".join(f"{d} {s}" for d, s in st.items()),
        all(s == SUCCESS for s in st.values()),
    )
    return out


def as_dicts(statements: list[Statement]) -> list[dict]:
    return [asdict(s) for s in statements]


def write_check(
    grid: GridResult, design: PointSigma, out: Path, figure: bool = True
) -> list[Statement]:
    """Check S01-S16 and write ``paper_check.json`` (and ``paper_check.png``) into ``out``."""
    statements = paper_check(grid, design)
    atomic_write_text(out / "paper_check.json", json.dumps(as_dicts(statements), indent=2) + "\n")
    if figure:
        write_figure(grid, statements, out / "paper_check.png")
    return statements


def text_table(statements: list[Statement]) -> str:
    """The check as aligned text: id, pass/fail, measured, threshold, the paper's words."""
    lines = []
    for s in statements:
        lines.append(f"{s.id} {'PASS' if s.passed else 'FAIL'}  {s.paper}")
        lines.append(f"     {s.checked}: {s.measured}  (threshold {s.threshold})")
    n = sum(s.passed for s in statements)
    lines.append(f"{n} of {len(statements)} statements hold")
    return "\n".join(lines)


def write_figure(grid: GridResult, statements: list[Statement], path) -> None:
    """n_min_total with the statements' regions (S06, S11 boxes; S08's F_min) and the verdicts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from .figures import save_figure, sigma_map

    fig, (ax, ax2) = plt.subplots(
        1, 2, figsize=(13, 5.2), constrained_layout=True, gridspec_kw={"width_ratios": [1.1, 1]}
    )
    status = grid.array(lambda p: p.overall_status)
    im = sigma_map(
        ax,
        grid,
        grid.array(lambda p: p.n_min_total),
        status,
        "n_min_total with the paper's regions",
    )
    fig.colorbar(im, ax=ax, label="sigma level n")
    dF = float(np.min(np.diff(grid.F))) if len(grid.F) > 1 else 0.1
    dT = float(np.min(np.diff(grid.T_SR))) if len(grid.T_SR) > 1 else 0.1
    for (f_hi, t_lo, t_hi), colour, label in (
        ((0.8, 0.4, 1.3), "red", "S11 box"),
        ((0.8, 0.2, 1.2), "orange", "S06 box"),
    ):
        x0 = float(grid.F[0]) - dF / 2
        ax.add_patch(
            Rectangle(
                (x0, t_lo - dT / 2),
                f_hi - x0,
                t_hi - t_lo + dT,
                fill=False,
                ec=colour,
                lw=1.5,
                label=label,
            )
        )
    f_min = f_min_under_pitch(grid)
    if f_min is not None:
        ax.axvline(f_min - dF / 2, color="white", ls="--", lw=1.2, label=f"F_min {f_min:g}")
    ax.plot(*DESIGN, marker="*", ms=14, color="red", mec="white", ls="", label="design point")
    ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    ax2.axis("off")
    rows = [[s.id, "pass" if s.passed else "FAIL", s.measured[:48]] for s in statements]
    tab = ax2.table(
        cellText=rows,
        colLabels=["", "", "measured"],
        loc="center",
        cellLoc="left",
        colWidths=[0.1, 0.1, 0.8],
    )
    tab.auto_set_font_size(False)
    tab.set_fontsize(7)
    for i, s in enumerate(statements, start=1):
        tab[i, 1].set_facecolor("#c8e6c9" if s.passed else "#ffcdd2")
    n = sum(s.passed for s in statements)
    ax2.set_title(f"{n} of {len(statements)} of the paper's statements hold", fontsize=9)
    save_figure(fig, path)
