"""``mars-deploy grid mc-check DIR --samples N``: the first-order sigma levels of a grid checked
by Monte Carlo at every design point.

At each grid point, N samples of each dispersion alone (normal, its mean and sigma; the others at
their means: the paper's one-at-a-time levels) and N joint samples of all four. Beside each
empirical P(success) and its 95 % Wilson interval stands the probability the first-order level
implies by the paper's Table 1 relation (the two-sided normal probability of n: 68.27 % at 1,
95.45 % at 2, ...): per dispersion the point's ``n_min`` of that dispersion, jointly its combined
level (the evaluation functions' first-order standard deviations of the four dispersions added in
quadrature). Where the implied probability lies above the interval, the first-order level is
over-confident there: a failure lies within the dispersion's range that the finite-difference
step does not reach (a cliff, a deadline).

The runs go into the grid's own store (kind "mc", keyed by point, dispersion, seed and sample),
so an interrupted check resumes and a larger N extends a smaller one; they run on the grid's
backends (local processes or Dask). The draws depend only on (seed, dispersion, sample index):
every point sees the same standard-normal draws (common random numbers), so differences between
points are the model's, not the sampling's.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from ..config import Config
from ..fileio import write_files_atomically
from ..interface.names import FAILURE_CAUSES
from .analysis import MAX_SAMPLES, GridResult, band_text, mc_jobs, mc_summary
from .runner import Job
from .sigma import PointSigma, p_two_sided
from .store import RunRecord

JOINT = "joint"
MC_CHECK_DIR = "mc_check"  # under the store's directory


def point_jobs(cfg: Config, F: float, T_SR: float, samples: int, joint: int, seed: int):
    """One point's samples: ``samples`` of each dispersion alone, ``joint`` of all together."""
    jobs = mc_jobs(cfg, F, T_SR, samples, False, seed)
    return jobs + (mc_jobs(cfg, F, T_SR, joint, True, seed) if joint else [])


def check_jobs(
    cfg: Config, Fs: list[float], Ts: list[float], samples: int, joint: int, seed: int
) -> list[Job]:
    """Every point's samples (:func:`point_jobs`)."""
    return [j for f in Fs for t in Ts for j in point_jobs(cfg, f, t, samples, joint, seed)]


def modes_of(dispersions: list[str], joint: int) -> list[str]:
    """The sample sets checked: each dispersion, and JOINT when joint samples are drawn."""
    return [*dispersions, JOINT] if joint else list(dispersions)


def implied_probability(n: float) -> float:
    """P(within the limits) that a sigma level n implies by the paper's Table 1 (two-sided
    normal); 0 for n <= 0 or NaN (the nominal run itself is outside), 1 for +inf."""
    if n is None or math.isnan(n) or n <= 0:
        return 0.0
    return p_two_sided(n)


def analyse(
    cfg: Config,
    grid: GridResult,
    records: dict[str, RunRecord],
    samples: int,
    joint: int,
    seed: int,
) -> list[dict]:
    """One row per design point: for each dispersion and jointly, the empirical P(success) with
    its Wilson interval, the implied probability, whether the level is over-confident, and the
    failed samples per failure cause (``failures``, the causes that occurred)."""
    return [
        point_row(cfg, f, t, grid.points[(f, t)], grid.dispersions, records, samples, joint, seed)
        for f in grid.F
        for t in grid.T_SR
    ]


def point_row(
    cfg: Config,
    F: float,
    T_SR: float,
    ps: PointSigma,
    dispersions: list[str],
    records: dict[str, RunRecord],
    samples: int,
    joint: int,
    seed: int,
) -> dict:
    """One design point's row of :func:`analyse` (its sigma levels ``ps``): per mode the Monte
    Carlo against the implied probability, the failures per cause and the band of the input each
    cause comes from (``bands``, analysis.failure_bands)."""
    by_mode: dict[str, list[RunRecord]] = {}
    for j in point_jobs(cfg, F, T_SR, samples, joint, seed):
        by_mode.setdefault(j.dispersion, []).append(records[j.run_key])
    row: dict = {"F": float(F), "T_SR": float(T_SR), "n_min_total": ps.n_min_total}
    levels = {d: ps.n_min[d] for d in dispersions}
    levels[JOINT] = ps.n_combined
    for mode in modes_of(dispersions, joint):
        s = mc_summary(by_mode[mode], levels[mode], cfg)
        implied = implied_probability(levels[mode])
        failures = {c: k for c, k in s["failure_causes"].items() if k}
        row[mode] = {
            "n": levels[mode],
            "p_implied": implied,
            "p_mc": s["p_success"],
            "ci_low": s["ci_low"],
            "ci_high": s["ci_high"],
            "samples": s["samples"],
            "over_confident": implied > s["ci_high"],
            "failures": failures,
            "bands": {c: band_text(s["failure_bands"], c) for c in failures},
        }
    return row


def summary(rows: list[dict], modes: list[str]) -> dict:
    """Counts of over-confident points per mode, where the largest gaps are, and the failed
    samples per cause at the over-confident points (``causes_over_confident``): what the
    first-order level missed there."""
    out = {"points": len(rows), "over_confident": {}, "worst": {}, "causes_over_confident": {}}
    for m in modes:
        over = [r for r in rows if r[m]["over_confident"]]
        out["over_confident"][m] = len(over)
        causes = dict.fromkeys(FAILURE_CAUSES, 0)
        for r in over:
            for c, k in r[m]["failures"].items():
                causes[c] += k
        out["causes_over_confident"][m] = causes
        gap = max(rows, key=lambda r: r[m]["p_implied"] - r[m]["ci_high"])
        out["worst"][m] = {
            "F": gap["F"],
            "T_SR": gap["T_SR"],
            "n": gap[m]["n"],
            "p_implied": gap[m]["p_implied"],
            "p_mc": gap[m]["p_mc"],
            "ci_high": gap[m]["ci_high"],
        }
    return out


def _csv(rows: list[dict], modes: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    fields = ("n", "p_implied", "p_mc", "ci_low", "ci_high", "over_confident")
    head = [f"{m}_{k}" for m in modes for k in fields] + [f"{m}_causes" for m in modes]
    w.writerow(["F", "T_SR", "n_min_total", *head])
    for r in rows:
        causes = ["; ".join(f"{c}: {k}" for c, k in r[m]["failures"].items()) for m in modes]
        w.writerow(
            [
                r["F"],
                r["T_SR"],
                r["n_min_total"],
                *[r[m][k] for m in modes for k in fields],
                *causes,
            ]
        )
    return buf.getvalue()


def _design_lines(design: dict, modes: list[str]) -> list[str]:
    """The paper's design point: per mode its Monte Carlo and what failed, with where from."""
    lines = [
        "",
        f"At the paper's design point (F {design['F']:g}, T_SR {design['T_SR']:g} s):",
        "",
        "| samples | P(success) [95 %] | implied | failed: cause (where from) |",
        "|---|---|---|---|",
    ]
    for m in modes:
        d = design[m]
        failed = "; ".join(
            f"{k} {c}" + (f" ({d['bands'][c]})" if d["bands"].get(c) else "")
            for c, k in d["failures"].items()
        )
        lines.append(
            f"| {m} | {d['p_mc']:.3f} [{d['ci_low']:.3f}, {d['ci_high']:.3f}] | "
            f"{d['p_implied']:.4f} | {failed or 'none'} |"
        )
    return lines


def _markdown(
    rows: list[dict],
    modes: list[str],
    s: dict,
    samples: int,
    joint: int,
    seed: int,
    design: dict | None = None,
) -> str:
    lines = [
        "# Monte Carlo check of the first-order sigma levels",
        "",
        f"{s['points']} design points, {samples} samples per dispersion and {joint} joint "
        f"samples at each, seed {seed}. A level is over-confident at a point when the "
        "probability it implies (Table 1: the two-sided normal probability of n) lies above the "
        "95 % Wilson interval of the Monte Carlo P(success).",
        "",
        "| samples | over-confident points | largest gap: point, n, implied, Monte Carlo [upper] |",
        "|---|---|---|",
    ]
    for m in modes:
        w = s["worst"][m]
        lines.append(
            f"| {m} | {s['over_confident'][m]} of {s['points']} | F {w['F']:g}, T_SR "
            f"{w['T_SR']:g} s: n {w['n']:.2f}, {w['p_implied']:.4f}, {w['p_mc']:.3f} "
            f"[{w['ci_high']:.3f}] |"
        )
    lines += [
        "",
        "Failed samples per cause at the over-confident points (what the level missed there):",
        "",
        "| samples | " + " | ".join(FAILURE_CAUSES) + " |",
        "|---|" + "---|" * len(FAILURE_CAUSES),
    ]
    for m in modes:
        c = s["causes_over_confident"][m]
        lines.append(f"| {m} | " + " | ".join(str(c[k]) for k in FAILURE_CAUSES) + " |")
    if design is not None:
        lines += _design_lines(design, modes)
    return "\n".join(lines) + "\n"


def maps(rows: list[dict], modes: list[str], Fs: list[float], Ts: list[float]) -> dict:
    """(len(F), len(T_SR)) arrays per mode: Monte Carlo P(success), implied probability and the
    over-confidence flag."""
    idx = {(r["F"], r["T_SR"]): r for r in rows}
    out = {}
    for m in modes:
        for k in ("p_mc", "p_implied", "over_confident"):
            out[f"{m}_{k}"] = np.array(
                [[float(idx[(float(f), float(t))][m][k]) for t in Ts] for f in Fs]
            )
    return out


def figure(rows: list[dict], modes: list[str], Fs: list[float], Ts: list[float], path: Path):
    """Two rows of maps over (T_SR, F): the Monte Carlo P(success) of each mode, and where the
    first-order level is over-confident; written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import _mesh_edges, save_figure

    a = maps(rows, modes, Fs, Ts)
    fe, te = _mesh_edges(np.asarray(Fs, float)), _mesh_edges(np.asarray(Ts, float))
    fig, axes = plt.subplots(
        2, len(modes), figsize=(3.2 * len(modes), 6.0), squeeze=False, constrained_layout=True
    )
    for i, m in enumerate(modes):
        for row, (key, cmap, title) in enumerate(
            (
                ("p_mc", "viridis", "Monte Carlo P(success)"),
                ("over_confident", "Reds", "level over-confident (red)"),
            )
        ):
            ax = axes[row][i]
            im = ax.pcolormesh(te, fe, a[f"{m}_{key}"], vmin=0, vmax=1, cmap=cmap)
            ax.set_title(f"{m}: {title}", fontsize=8)
            ax.set_xlabel("T_SR, s", fontsize=8)
            ax.set_ylabel("F", fontsize=8)
            if row == 0:
                fig.colorbar(im, ax=ax, fraction=0.046)
    return save_figure(fig, path)


def write(
    out: Path,
    rows: list[dict],
    modes: list[str],
    Fs,
    Ts,
    samples: int,
    joint: int,
    seed: int,
    design: dict | None = None,
) -> dict:
    """mc_check.csv, mc_check.json, mc_check.md and mc_check.png into ``out`` (atomically);
    ``design``: the paper's design point's row (point_row), reported beside the grid's."""
    s = summary(rows, modes)
    meta = {"samples": samples, "joint_samples": joint, "seed": seed}
    doc = {**meta, "summary": s, "points": rows, "design_point": design}
    files = {
        "mc_check.csv": _csv(rows, modes),
        "mc_check.json": json.dumps(doc, indent=1),
        "mc_check.md": _markdown(rows, modes, s, samples, joint, seed, design),
    }
    write_files_atomically(out, files)
    figure(rows, modes, Fs, Ts, out / "mc_check.png")
    return s


__all__ = [
    "JOINT",
    "MAX_SAMPLES",
    "analyse",
    "check_jobs",
    "implied_probability",
    "modes_of",
    "point_jobs",
    "point_row",
    "write",
]
