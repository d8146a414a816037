"""From stored runs to sigma levels: per design point (grid) and Monte Carlo summaries."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, load_config, unit_of
from ..evaluation import WING_CAUSES, failure_cause, margins_from_extrema, status_of
from ..fpmath import standard_normal
from ..interface.names import FAILURE_CAUSES, UNKNOWN_CAUSE
from .runner import Job, fmt, nominal_inputs, sensitivity_jobs
from .sigma import (
    DANGER,
    EVALUATIONS,
    FAILURE,
    SUCCESS,
    Outcome,
    PointSigma,
    analyse_point,
    p_one_sided,
    p_two_sided,
)
from .store import RunRecord

PAPER_CHOICE = (0.7, 1.0)  # (F, T_SR s): the design point the paper picks (Section 6)


def outcome(rec: RunRecord, cfg: Config | None = None) -> Outcome:
    """A stored run's status and margins, re-scored under ``cfg``'s evaluation-only choices
    (limits, evaluation.load_factor) from its extrema: no simulation is repeated. Failures stay
    failures; a run stored without the extrema keeps its stored margins."""
    if cfg is None or rec.status == FAILURE or not rec.extrema:
        return Outcome(rec.status, rec.margins)
    try:
        m = margins_from_extrema(rec.extrema, cfg.limits, cfg.evaluation.load_factor)
    except KeyError:
        return Outcome(rec.status, rec.margins)
    return Outcome(status_of(m, rec.lock_time, math.nan)[0], m)


def cause_of(rec: RunRecord, cfg: Config | None = None) -> str | None:
    """A stored run's failure cause (interface.names.FAILURE_CAUSES; None unless it failed). A
    run that failed by a wing not locked is classified again under ``cfg``'s
    evaluation.failure_cause from its stored end state (the rule is evaluation-only, as the
    limits are); a run ended by an event keeps its cause; a run stored without one (a store made
    before causes were recorded) reads "unknown"."""
    if rec.status != FAILURE:
        return None
    stored = rec.failure_cause or UNKNOWN_CAUSE
    if cfg is None or stored not in WING_CAUSES or not rec.wing_end:
        return stored
    return failure_cause(FAILURE, None, rec.lock_time, rec.wing_end, cfg.evaluation.failure_cause)


def lock_slack_of(rec: RunRecord) -> float:
    """A stored run's lock slack (end time minus last lock time, s); NaN when a wing never
    locked or the store did not record it."""
    return math.nan if rec.lock_slack_s is None else float(rec.lock_slack_s)


@dataclass(frozen=True)
class PointRuns:
    """What the runs of one design point say beside their sigma levels: the nominal run's status,
    failure cause (None: it did not fail) and lock slack (s, NaN: a wing never locked); each
    dispersion's perturbed runs' causes in side order (+1, then -1 with central differences);
    the least lock slack over all the point's runs (s, NaN when none locked both wings)."""

    status: str
    cause: str | None
    lock_slack_s: float
    perturbed_causes: dict[str, tuple[str | None, ...]]
    lock_slack_min_s: float

    def causes_text(self, dispersion: str) -> str:
        """The failure causes of a dispersion's perturbed runs, '; '-joined ('' if none failed)."""
        return "; ".join(c for c in self.perturbed_causes[dispersion] if c is not None)


def point_runs(cfg: Config, F: float, T_SR: float, by_key: dict[str, RunRecord]) -> PointRuns:
    """The causes and lock slacks of one design point's runs; KeyError if one is not stored."""
    jobs = sensitivity_jobs(cfg, F, T_SR)
    recs = [by_key[j.run_key] for j in jobs]
    nominal = recs[0]
    perturbed: dict[str, list[str | None]] = {}
    for j, r in sorted(zip(jobs[1:], recs[1:], strict=True), key=lambda jr: -jr[0].side):
        perturbed.setdefault(j.dispersion, []).append(cause_of(r, cfg))
    slacks = [v for v in map(lock_slack_of, recs) if math.isfinite(v)]
    return PointRuns(
        outcome(nominal, cfg).status,
        cause_of(nominal, cfg),
        lock_slack_of(nominal),
        {d: tuple(c) for d, c in perturbed.items()},
        min(slacks) if slacks else math.nan,
    )


def point_sigma(cfg: Config, F: float, T_SR: float, by_key: dict[str, RunRecord]) -> PointSigma:
    """Sigma levels at one design point; KeyError if a run is missing from the store."""
    jobs = sensitivity_jobs(cfg, F, T_SR)
    nominal = outcome(by_key[jobs[0].run_key], cfg)
    perturbed: dict[str, list] = {}
    for j in jobs[1:]:
        pair = perturbed.setdefault(j.dispersion, [None, None])
        pair[0 if j.side > 0 else 1] = outcome(by_key[j.run_key], cfg)
    disp = dict(cfg.dispersions.items())
    return analyse_point(
        nominal,
        {d: (p[0], p[1]) for d, p in perturbed.items()},
        {d: disp[d].sigma for d in perturbed},
        {d: cfg.step(d) for d in perturbed},
    )


@dataclass
class GridResult:
    F: np.ndarray
    T_SR: np.ndarray
    points: dict[tuple[float, float], PointSigma]  # keyed by (F, T_SR)
    dispersions: list[str]
    # causes and lock slacks of each point's runs, keyed as points (and the paper's design point
    # PAPER_CHOICE when its runs are stored)
    runs: dict[tuple[float, float], PointRuns] = field(default_factory=dict)

    def array(self, get) -> np.ndarray:
        """(len(F), len(T_SR)) array of get(PointSigma)."""
        return np.array(
            [[get(self.points[(f, t)]) for t in self.T_SR] for f in self.F], dtype=object
        )

    def runs_array(self, get) -> np.ndarray:
        """(len(F), len(T_SR)) array of get(PointRuns)."""
        return np.array(
            [[get(self.runs[(float(f), float(t))]) for t in self.T_SR] for f in self.F],
            dtype=object,
        )

    def cause_counts(self) -> dict[str, dict[str, int]]:
        """Failed runs per cause (every FAILURE_CAUSES entry) over the grid's points: the
        ``nominal`` runs and the ``perturbed`` ones."""
        nominal = dict.fromkeys(FAILURE_CAUSES, 0)
        perturbed = dict.fromkeys(FAILURE_CAUSES, 0)
        for f in self.F:
            for t in self.T_SR:
                r = self.runs[(float(f), float(t))]
                if r.cause is not None:
                    nominal[r.cause] += 1
                for causes in r.perturbed_causes.values():
                    for c in causes:
                        if c is not None:
                            perturbed[c] += 1
        return {"nominal": nominal, "perturbed": perturbed}


def analyse_grid(cfg: Config, records: list[RunRecord], Fs, T_SRs) -> GridResult:
    by_key = {r.run_key: r for r in records}
    keys = [(float(f), float(t)) for f in Fs for t in T_SRs]
    pts = {k: point_sigma(cfg, *k, by_key) for k in keys}
    runs = {k: point_runs(cfg, *k, by_key) for k in keys}
    if PAPER_CHOICE not in runs:
        try:
            runs[PAPER_CHOICE] = point_runs(cfg, *PAPER_CHOICE, by_key)
        except KeyError:  # the paper's point was not run
            pass
    return GridResult(
        np.asarray(Fs, float),
        np.asarray(T_SRs, float),
        pts,
        [n for n, _ in cfg.dispersions.items()],
        runs,
    )


# ---- Monte Carlo -------------------------------------------------------------------------------
# Samples per dispersion (or jointly): at 50 000 the 95 % interval of P(success) is +-0.0044 at
# its widest (p = 0.5), finer than any comparison with a sigma level needs, and every sample's job
# (about 0.5 kB) and record are held in memory.
MAX_SAMPLES = 50_000


def mc_jobs(cfg: Config, F: float, T_SR: float, samples: int, joint: bool, seed: int) -> list[Job]:
    """Samples of the dispersions, normal with their mean and sigma; jointly or one at a time.

    The draws depend only on (seed, mode, sample index), so a larger --samples extends a smaller
    run and a resumed run draws the same inputs.
    """
    base = nominal_inputs(cfg)
    disp = cfg.dispersions.items()
    pre = f"mc|F={fmt(F)}|T_SR={fmt(T_SR)}"
    jobs = []
    if joint:
        z = standard_normal(np.random.default_rng(seed), (samples, len(disp)))
        for k in range(samples):
            inputs = dict(base)
            for i, (_, d) in enumerate(disp):
                inputs[d.key] = float(d.mean + d.sigma * z[k, i])
            jobs.append(
                Job(f"{pre}|joint|seed={seed}|{k}", "mc", F, T_SR, "joint", k, seed, inputs)
            )
        return jobs
    for i, (name, d) in enumerate(disp):
        z = standard_normal(np.random.default_rng([seed, i]), samples)
        for k in range(samples):
            inputs = dict(base)
            inputs[d.key] = float(d.mean + d.sigma * z[k])
            jobs.append(Job(f"{pre}|{name}|seed={seed}|{k}", "mc", F, T_SR, name, k, seed, inputs))
    return jobs


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval (95 % by default) for a binomial proportion."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # the interval contains p by construction; clamp the rounding (p = 0 or 1 exactly)
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def failed_by_cause(records: list[RunRecord], cfg: Config | None = None) -> dict[str, list]:
    """The failed runs of a series under each failure cause (in the order first met)."""
    failed: dict[str, list[RunRecord]] = {}
    for r in records:
        c = cause_of(r, cfg)
        if c is not None:
            failed.setdefault(c, []).append(r)
    return failed


def failure_bands(
    records: list[RunRecord],
    cfg: Config | None = None,
    failed: dict[str, list[RunRecord]] | None = None,
) -> dict[str, dict]:
    """Where each failure cause of a Monte Carlo series comes from: over the samples that failed
    by it (``failed``, failed_by_cause's, computed when not given), the interval of every
    dispersion's input (``inputs``: low, high, in the key's unit, and ``share``, the interval's
    width over the whole series' spread of that input), and ``band``, the dispersion whose
    interval is the narrowest share (the tips' contact: a band of initial pitch). Inputs that do
    not vary over the series are left out."""
    disp = {d.key: name for name, d in (cfg or load_config()).dispersions.items()}
    spread = {}
    for key in disp:
        vals = [r.inputs[key] for r in records if key in r.inputs]
        if vals and max(vals) > min(vals):
            spread[key] = (min(vals), max(vals))
    if failed is None:
        failed = failed_by_cause(records, cfg)
    out = {}
    for cause, recs in failed.items():
        per = {}
        for key, (lo_all, hi_all) in spread.items():
            vals = [r.inputs[key] for r in recs if key in r.inputs]
            if vals:
                lo, hi = min(vals), max(vals)
                per[disp[key]] = {
                    "key": key,
                    "low": lo,
                    "high": hi,
                    "unit": unit_of(key),
                    "share": (hi - lo) / (hi_all - lo_all),
                }
        band = min(per, key=lambda n: per[n]["share"]) if per else None
        out[cause] = {"samples": len(recs), "band": band, "inputs": per}
    return out


def band_text(bands: dict[str, dict], cause: str) -> str:
    """'pitch 8.7 to 15.6 deg' for a cause of :func:`failure_bands` ('' without one)."""
    b = bands.get(cause)
    if not b or b["band"] is None:
        return ""
    i = b["inputs"][b["band"]]
    unit = "" if i["unit"] in ("", "-") else f" {i['unit']}"
    return f"{b['band']} {i['low']:.4g} to {i['high']:.4g}{unit}"


def mc_summary(records: list[RunRecord], n_sigma: float, cfg: Config | None = None) -> dict:
    """Empirical success probability with its 95 % interval, beside the sigma level's; the
    failed runs per cause (``failure_causes``, every FAILURE_CAUSES entry); runs re-scored under
    ``cfg``'s evaluation-only choices."""
    outs = [outcome(r, cfg) for r in records]
    failed = failed_by_cause(records, cfg)
    causes = {c: len(failed.get(c, ())) for c in FAILURE_CAUSES}
    n = len(records)
    k = sum(1 for o in outs if o.status == SUCCESS)
    lo, hi = wilson_interval(k, n)
    margins = {e: np.array([o.margins[e] for o in outs], float) for e in EVALUATIONS}
    return {
        "samples": n,
        "successes": k,
        "p_success": k / n if n else math.nan,
        "ci_low": lo,
        "ci_high": hi,
        "n_sigma": n_sigma,
        "p_sigma": p_one_sided(n_sigma),
        "p_sigma_two_sided": p_two_sided(n_sigma),
        "status_counts": {
            s: sum(1 for o in outs if o.status == s) for s in (SUCCESS, DANGER, FAILURE)
        },
        "failure_causes": causes,
        "failure_bands": failure_bands(records, cfg, failed),
        "margin_mean": {e: float(np.nanmean(v)) if n else math.nan for e, v in margins.items()},
        "margin_std": {
            e: float(np.nanstd(v, ddof=1)) if n > 1 else math.nan for e, v in margins.items()
        },
    }
