"""Grid report: design_points.csv, figures like the paper's Figs. 5-11, and report.md."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_text
from ..interface.names import FAILURE_CAUSES
from .analysis import PAPER_CHOICE, GridResult, PointRuns
from .figures import write_figures
from .sigma import EVALUATIONS, FAILURE, PointSigma


def _row(
    F: float,
    T_SR: float,
    p: PointSigma,
    dispersions: list[str],
    on_grid: bool,
    runs: PointRuns | None = None,
) -> dict:
    """One row of design_points.csv; ``runs`` (the point's causes and lock slacks) fills
    failure_cause (the nominal run's; empty when it did not fail), lock_slack_s (the nominal
    run's, s; nan: a wing never locked), lock_slack_min_s (the least over the point's runs) and
    cause_<d> (the failure causes of each dispersion's perturbed runs); all empty without it."""
    row = {
        "F": F,
        "T_SR": T_SR,
        "on_grid": on_grid,
        "status": p.overall_status,
        "danger_point": p.danger_point,
        "failure_cause": "" if runs is None else (runs.cause or ""),
        "lock_slack_s": "" if runs is None else runs.lock_slack_s,
        "lock_slack_min_s": "" if runs is None else runs.lock_slack_min_s,
        "n_min_total": p.n_min_total,
        "V_contributing": p.V_contributing,
        "E_contributing": p.E_contributing,
        "n_combined": p.n_combined,
        "E_combined": p.E_combined,
    }
    for d in dispersions:
        row[f"n_min_{d}"] = p.n_min[d]
        row[f"E_star_{d}"] = p.E_star[d]
        row[f"status_{d}"] = p.status[d]
        row[f"cause_{d}"] = "" if runs is None else runs.causes_text(d)
    for d in dispersions:
        for e in EVALUATIONS:
            row[f"n_{d}_{e}"] = p.n[d][e]
    return row


def design_point_rows(grid: GridResult, paper_point: PointSigma | None = None) -> list[dict]:
    """One row per grid point, in (F, T_SR) order; the paper's design point PAPER_CHOICE, when
    given and not itself a grid node, is added in its place with ``on_grid`` False (the default
    grid's F step of 0.075 does not hit F = 0.7)."""
    rows = [
        _row(
            float(f),
            float(t),
            grid.points[(float(f), float(t))],
            grid.dispersions,
            True,
            grid.runs.get((float(f), float(t))),
        )
        for f in grid.F
        for t in grid.T_SR
    ]
    if paper_point is not None and PAPER_CHOICE not in grid.points:
        rows.append(
            _row(*PAPER_CHOICE, paper_point, grid.dispersions, False, grid.runs.get(PAPER_CHOICE))
        )
        rows.sort(key=lambda r: (r["F"], r["T_SR"]))
    return rows


def recommend(grid: GridResult, target: float) -> dict:
    """Lowest F whose n_min_total, and that of all its grid neighbours, stays >= target.

    Ties at that F go to the point with the highest neighbourhood minimum, then the lowest T_SR.
    """
    n = grid.array(lambda p: p.n_min_total).astype(float)
    nf, nt = n.shape
    best = None
    fallback = None
    for i in range(nf):
        for j in range(nt):
            hood = n[max(0, i - 1) : i + 2, max(0, j - 1) : j + 2]
            m = float(np.min(hood))
            cand = (float(grid.F[i]), -m, float(grid.T_SR[j]))
            if fallback is None or (-m, cand[0]) < (fallback[1], fallback[0]):
                fallback = cand
            if m >= target and (best is None or cand < best):
                best = cand
    chosen = best or fallback
    F, neg_m, T = chosen
    p = grid.points[(F, T)]
    return {
        "F": F,
        "T_SR": T,
        "meets_target": best is not None,
        "neighbourhood_min": -neg_m,
        "n_min_total": p.n_min_total,
        "V_contributing": p.V_contributing,
        "E_contributing": p.E_contributing,
        "status": p.overall_status,
    }


def paper_checks(grid: GridResult, target: float, paper_point: PointSigma | None = None) -> dict:
    """The quantities the paper's Sec. 6 states, as this model gives them.

    paper_point: the sigma levels at exactly the paper's (F, T_SR), which the default 21-point
    F grid (steps of 0.075) does not contain; else the nearest grid point is used.
    """
    out: dict = {}
    key = min(grid.points, key=lambda k: abs(k[0] - PAPER_CHOICE[0]) + abs(k[1] - PAPER_CHOICE[1]))
    p = grid.points[key]
    if paper_point is not None:
        key, p = PAPER_CHOICE, paper_point
    out["design_point"] = {
        "F": key[0],
        "T_SR": key[1],
        "n_min_total": p.n_min_total,
        "V_contributing": p.V_contributing,
        "E_contributing": p.E_contributing,
        "n_combined": p.n_combined,
        "status": p.overall_status,
    }
    pitch = [
        f
        for f in grid.F
        if any(grid.points[(float(f), float(t))].status.get("pitch") != FAILURE for t in grid.T_SR)
    ]
    out["min_F_deploying_under_pitch"] = float(min(pitch)) if pitch else None
    high = [(k, v) for k, v in grid.points.items() if v.n_min_total >= target]
    if high:
        fs = [k[0] for k, _ in high]
        ts = [k[1] for k, _ in high]
        out["high_sigma_region"] = {
            "count": len(high),
            "F_range": [min(fs), max(fs)],
            "T_SR_range": [min(ts), max(ts)],
        }
    else:
        out["high_sigma_region"] = {"count": 0}
    finite = [v for v in grid.points.values() if v.overall_status != FAILURE]
    out["V_contributing_counts"] = _counts([v.V_contributing for v in finite])
    out["E_contributing_counts"] = _counts([v.E_contributing for v in finite])
    out["status_counts"] = _counts([v.overall_status for v in grid.points.values()])
    med = {}
    for d in grid.dispersions:
        vals = [v.n_min[d] for v in finite if math.isfinite(v.n_min[d])]
        med[d] = float(np.median(vals)) if vals else None
    out["median_n_min_by_dispersion"] = med
    return out


def _counts(values: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def write_csv(rows: list[dict], path: Path) -> None:
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


# ---- figures -------------------------------------------------------------------------------------
# ---- markdown ----------------------------------------------------------------------------------
def _n(x: float) -> str:
    return "inf" if x == math.inf else ("-inf" if x == -math.inf else f"{x:.2f}")


def report_markdown(
    grid: GridResult, rec: dict, checks: dict, target: float, statements: list | None = None
) -> str:
    dp = checks["design_point"]
    hs = checks["high_sigma_region"]
    lines = [
        "# Robustness of the wing deployment: sigma-level grid",
        "",
        f"Grid: F {grid.F[0]:g} .. {grid.F[-1]:g} ({len(grid.F)} values), T_SR {grid.T_SR[0]:g} .. "
        f"{grid.T_SR[-1]:g} s ({len(grid.T_SR)} values); dispersions: {', '.join(grid.dispersions)}.",
        "",
        "## Recommended design point",
        "",
        f"Sigma target {target:g}: the lowest F whose n_min_total and that of all its grid "
        "neighbours stay at or above the target.",
        "",
    ]
    if rec["meets_target"]:
        lines.append(
            f"**F = {rec['F']:g}, T_SR = {rec['T_SR']:g} s**: n_min_total "
            f"{_n(rec['n_min_total'])}, neighbourhood minimum {_n(rec['neighbourhood_min'])}, "
            f"limited by {rec['V_contributing']} / {rec['E_contributing']}."
        )
    else:
        lines.append(
            f"No design point meets the target: none is recommended. The highest neighbourhood "
            f"minimum is at F = {rec['F']:g}, T_SR = {rec['T_SR']:g} s "
            f"({_n(rec['neighbourhood_min'])}; n_min_total {_n(rec['n_min_total'])}, status "
            f"{rec['status']})."
        )
    lines += [
        "",
        f"The paper's choice: F = {PAPER_CHOICE[0]}, T_SR = {PAPER_CHOICE[1]} s (n_min_total above 5). "
        f"Here at F = {dp['F']:g}, T_SR = {dp['T_SR']:g} s: n_min_total {_n(dp['n_min_total'])} "
        f"({dp['V_contributing']} / {dp['E_contributing']}), combined {_n(dp['n_combined'])}, "
        f"status {dp['status']}.",
        "",
        "## Against the paper's statements",
        "",
    ]
    if statements:
        n = sum(s.passed for s in statements)
        lines += [
            f"`mars-deploy grid paper-check` (docs/paper_check.md): {n} of "
            f"{len(statements)} statements hold (`paper_check.json`, `paper_check.png`).",
            "",
            "| id | paper | measured | threshold | holds |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {s.id} | {s.paper} | {s.measured} | {s.threshold} | {'yes' if s.passed else 'no'} |"
            for s in statements
        ]
        lines += ["", "Quantities of the grid:", ""]
    lines += [
        "| statement (paper Sec. 6) | this model |",
        "|---|---|",
        f"| n_min_total at (0.7, 1.0) above 5 | {_n(dp['n_min_total'])} |",
        f"| smallest F that deploys under the pitch dispersion about 0.5 | "
        f"{checks['min_F_deploying_under_pitch']} |",
    ]
    if hs["count"]:
        lines.append(
            f"| high-sigma region F < 0.8, T_SR 0.4 .. 1.3 s | {hs['count']} points with "
            f"n_min_total >= {target:g}: F {hs['F_range'][0]:g} .. {hs['F_range'][1]:g}, "
            f"T_SR {hs['T_SR_range'][0]:g} .. {hs['T_SR_range'][1]:g} s |"
        )
    else:
        lines.append(
            f"| high-sigma region F < 0.8, T_SR 0.4 .. 1.3 s | no point reaches {target:g} |"
        )
    lines += [
        f"| gust contributes most, height least | V_contributing counts {checks['V_contributing_counts']}; "
        f"median n_min per dispersion { ({k: (round(v, 2) if v is not None else None) for k, v in checks['median_n_min_by_dispersion'].items()}) } |",
        f"| load factor and hinge moment contribute | E_contributing counts {checks['E_contributing_counts']} |",
        "",
        f"Status of the design points (worst of their runs): {checks['status_counts']}. Danger "
        f"points (a nominal margin negative) are hatched in the V/E maps: their contributing "
        f"dispersion is the one that moves the violated margin most (robustness/sigma.py).",
        "",
    ]
    if grid.runs:
        lines += ["", *failure_cause_table(grid)]
    figures = [f"sigma_{d}.png" for d in grid.dispersions] + [
        "n_min_total.png",
        "V_contributing.png",
        "E_contributing.png",
        "n_combined.png",
    ]
    if grid.runs:
        figures += ["failure_cause.png", "lock_slack.png"]
    lines += [
        "",
        "Figures: " + ", ".join(f"`{f}`" for f in figures) + "; table: `design_points.csv`.",
    ]
    return "\n".join(lines) + "\n"


def failure_cause_table(grid: GridResult) -> list[str]:
    """report.md's failures per cause (docs/robustness.md, "Failure causes"): the grid points'
    nominal runs and their perturbed runs; the rows with no failure left out."""
    counts = grid.cause_counts()
    nom, per = counts["nominal"], counts["perturbed"]
    n_points = len(grid.F) * len(grid.T_SR)
    n_perturbed = sum(len(c) for r in _grid_runs(grid) for c in r.perturbed_causes.values())
    lines = [
        "## Failure causes",
        "",
        f"Failed runs per cause over the {n_points} design points: their nominal runs, and their "
        f"{n_perturbed} perturbed runs. `still moving at the end`: a wing was still deploying "
        "when the run ended (the end, not the physics, decided); `held by the air`: a wing "
        "stopped short or held folded; `not released`: a hinge never released; `tips in "
        "contact`; `numerical`: the integration diverged or the model raised; `unknown`: the "
        "store did not record it (docs/robustness.md). Maps: `failure_cause.png` (beside the "
        "nominal runs' status), `lock_slack.png` (end time minus the last lock time).",
        "",
        "| cause | nominal runs | perturbed runs |",
        "|---|---|---|",
    ]
    lines += [f"| {c} | {nom[c]} | {per[c]} |" for c in FAILURE_CAUSES if nom[c] or per[c]]
    lines.append(f"| all failures | {sum(nom.values())} | {sum(per.values())} |")
    return lines


def _grid_runs(grid: GridResult) -> list[PointRuns]:
    return [grid.runs[(float(f), float(t))] for f in grid.F for t in grid.T_SR]


def write_report(
    grid: GridResult,
    out: Path,
    target: float,
    figures: bool = True,
    paper_point: PointSigma | None = None,
) -> dict:
    """Write design_points.csv, the figures and report.md into ``out``; returns the checks."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(design_point_rows(grid, paper_point), out / "design_points.csv")
    if figures:
        write_figures(grid, out)
    rec = recommend(grid, target)
    checks = paper_checks(grid, target, paper_point)
    result: dict = {"recommended": rec, "checks": checks}
    statements = None
    if paper_point is not None:
        from .paper_check import as_dicts, write_check

        statements = write_check(grid, paper_point, out, figures)
        result["paper_check"] = as_dicts(statements)
    atomic_write_text(out / "report.md", report_markdown(grid, rec, checks, target, statements))
    return result
