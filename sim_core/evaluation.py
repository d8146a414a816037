"""Evaluation functions, margins and status of one deployment (paper Sec. 5.2, Table 2).

Evaluated time series (at every accepted integrator step and event point):

* load factor (the paper does not define it; ``evaluation.load_factor`` chooses, all three are
  reported): ``aero_normal``, the standard structural load factor, the total aerodynamic force
  along -Z_A (normal to the wing plane) over the total weight, ``n = -F_aero,Z / (m_total g(h))``,
  the definition Table 2's limits are built on (its bending limits are n m_total g b / 8, Eq. 14
  is n m_total g b / 18); ``aero_lift``, the aerodynamic force normal to A's airflow over the
  total weight; ``accelerometer``, the specific force at A's CG along -Z_A over g,
  ``-(F_aero,A + F_hinge->A)_Z / (m_A g(h))``;
* hinge reaction moment: the moment about the hinge line carried through each hinge (spring,
  absorber and latch or stop, or the release mechanism while held), signed positive for the right
  hinge and negative for the left when it resists the wing being pushed past deployed (Sec. 5.2);
  the evaluated value is the larger of ``M_hinge_B`` and ``-M_hinge_C``;
* centre-wing bending ``M_b/2`` by Eq. (15).

Extremes: each series' samples, and at every interior local extreme the vertex of the parabola
through it and its two neighbours (:func:`refined`), so a peak between integrator steps is not
under-read; the refinement of a sample needs only its neighbours, so the graph's peak hold
(:func:`hold_rows`, :func:`interval_extremes`) carries exactly these extremes block by block.

Margin (Eq. 13): ``min(min(value) - low, high - max(value))`` over the one or two limits given;
margins follow from the series' extrema alone, so a stored run is re-scored under other limits or
another load-factor definition without simulating it again (:func:`margins_from_extrema`).
Status: failure if a wing is not locked at the end time, the right wing tip touched the left wing
or the integration diverged; danger if any margin is negative; success otherwise.

Failure cause (:func:`failure_cause`, names in :mod:`sim_core.interface.names`), from the run
itself: ``tips in contact`` or ``numerical`` when that event ended the run; else, for each wing not
locked at the end, from its state then (:func:`wing_end_state`): ``not released`` if its hinge was
never released, ``still moving at the end`` if its rate is at least
``evaluation.failure_cause.min_rate_deg_s`` and its remaining angle at that rate,
(180 deg - theta) / rate (:func:`time_to_lock`), takes at most
``evaluation.failure_cause.lock_horizon_s``, ``held by the air`` otherwise (stopped, swinging back
or too slow); the run's cause is the first of not released, held by the air, still moving at the
end that one of its wings has: it is "still moving" only when a longer run could have saved every
unlocked wing. Lock slack (:func:`lock_slack`), for every run: the end time minus the last lock
time, s; None when a wing never locked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import layout as L
from .config import FailureCauseConfig, LimitsConfig
from .interface.names import (
    CONTACT_FAILURE,
    DANGER,
    DIVERGED_FAILURE,
    FAILURE,
    HELD_BY_AIR,
    NOT_RELEASED,
    NUMERICAL,
    STILL_MOVING,
    SUCCESS,
    TIPS_IN_CONTACT,
    UNKNOWN_CAUSE,
    WING_NAMES,
)
from .refinement import raised_at

# evaluation.load_factor -> the series it evaluates (all three are in every run's extrema)
LOAD_FACTOR_SERIES = {
    "aero_normal": "load_factor_aero",
    "aero_lift": "load_factor_lift",
    "accelerometer": "load_factor_accel",
}
# Series whose refined extremes over the integrator's steps travel with each published sample as
# <name>_min and <name>_max (peak hold: a latch's impact rings faster than a 200 Hz stream samples
# it); the evaluated margins of a held stream are those of the steps themselves.
PEAK_HOLD = ("load_factor", "hinge_moment", "M_bending")
# margin (MARGIN_NAMES) -> the series it is the Eq. (13) margin of ("load_factor": the evaluated
# definition; a /truth/loads channel of that name each)
MARGIN_SERIES = {
    "load_factor": "load_factor",
    "hinge_moment": "hinge_moment",
    "wing_bending": "M_bending",
}
AUX_SERIES = {  # named series of a loads array (layout.A_*)
    "load_factor_accel": L.A_LOAD_FACTOR_ACCEL,
    "load_factor_aero": L.A_LOAD_FACTOR_AERO,
    "load_factor_lift": L.A_LOAD_FACTOR_LIFT,
    "M_hinge_B": L.A_M_HINGE_B,
    "M_hinge_C": L.A_M_HINGE_C,
    "M_bending": L.A_M_BENDING,
    "alpha_A": L.A_ALPHA,
    "beta_A": L.A_BETA,
}


def hinge_moment(M_hinge_B, M_hinge_C):
    """The evaluated hinge reaction moment, max(M_hinge_B, -M_hinge_C), N m (scalars or arrays)."""
    return np.maximum(M_hinge_B, -np.asarray(M_hinge_C))


def hinge_moment_series(aux: np.ndarray) -> np.ndarray:
    """The evaluated hinge reaction moment per sample of a loads array (layout.A_*), N m."""
    return hinge_moment(aux[:, L.A_M_HINGE_B], aux[:, L.A_M_HINGE_C])


def refined(t: np.ndarray, values: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """Each sample of a series, raised (sign = 1; lowered: sign = -1) at every interior local
    maximum (minimum) with increasing times around it to the vertex of the parabola through it and
    its two neighbours: the extreme between samples that the sampling under-reads.

    The vertex of a local maximum lies within half a spacing of it, so the refinement is at most
    |v''| h^2 / 8 for samples h apart. Each element depends on that sample and its neighbours
    only, so a series cut into overlapping blocks gives the same elements (the peak hold).
    """
    return sign * _raised(t, values, sign)


def _raised(t: np.ndarray, values: np.ndarray, sign: float) -> np.ndarray:
    """The series ``sign * values`` with its interior local maxima raised (:func:`refined` is
    ``sign`` times this)."""
    v = np.ascontiguousarray(sign * np.asarray(values, float))
    t = np.ascontiguousarray(t, float)
    if t.shape != v.shape:
        raise ValueError(f"times {t.shape} and values {v.shape} differ in shape")
    r = np.empty_like(v)
    _compiled().raise_local_maxima(t, v, r)
    return r


def _compiled():
    """The refinement compiled over whole series (:mod:`sim_core.refinement_kernels`, numba),
    imported on first use: a process that only follows a stream sample by sample (the monitor
    node, with :class:`RunningExtrema`) never loads numba."""
    from . import refinement_kernels

    return refinement_kernels


def peak(t: np.ndarray, values: np.ndarray, sign: float = 1.0) -> float:
    """Maximum (sign = 1) or minimum (sign = -1) of a sampled series, peak-refined
    (:func:`refined`)."""
    return sign * float(_raised(t, values, sign).max())


def peaks(t: np.ndarray, values: np.ndarray) -> dict[str, float]:
    """{"min": peak(t, values, -1), "max": peak(t, values, 1)}, in one pass over the series."""
    v = np.ascontiguousarray(values, float)
    t = np.ascontiguousarray(t, float)
    if t.shape != v.shape:
        raise ValueError(f"times {t.shape} and values {v.shape} differ in shape")
    up, down = np.empty_like(v), np.empty_like(v)
    _compiled().raise_local_extrema(t, v, up, down)
    return {"min": -1.0 * float(down.max()), "max": 1.0 * float(up.max())}


def eq13(lowest: float, highest: float, low: float | None, high: float | None) -> float:
    """Eq. (13) from a series' extremes: min(min(value) - low, high - max(value)) over the one or
    two limits given; the margin must be positive for a safe deployment."""
    parts = []
    if low is not None:
        parts.append(lowest - low)
    if high is not None:
        parts.append(high - highest)
    return min(parts)


def margin(t: np.ndarray, values: np.ndarray, low: float | None, high: float | None) -> float:
    """Eq. (13) for one sampled time series (peak-refined extremes)."""
    return eq13(peak(t, values, -1.0), peak(t, values, 1.0), low, high)


def bending_moment(F_ZAw: float, M_B: float, M_C: float, b_A: float) -> float:
    """Eq. (15): bending moment at the centre of the main wing, N m (scalar form, for checks)."""
    m = F_ZAw * b_A / 8.0
    if M_B * M_C < 0:
        m += float(np.sign(M_B)) * min(abs(M_B), abs(M_C))
    return m


def hinge_requirement(n_limit: float, m_total: float, g: float, b_out: float, b: float) -> float:
    """Eq. (14): M_ReacReq = n_limit m_total g b_out^2 / (2 b), N m."""
    return n_limit * m_total * g * b_out * b_out / (2.0 * b)


@dataclass
class Evaluation:
    """Margins, extrema and status of one run; for a failure its cause (FAILURE_CAUSES); the lock
    slack (s, None when a wing never locked); each wing's end state (:func:`wing_end_state`, with
    ``time_to_lock_s`` and its own ``cause`` when not locked; empty when the run gave none)."""

    status: str
    failure_reason: str | None
    margins: dict[str, float]
    extrema: dict[str, dict[str, float]]
    lock_time: dict[str, float | None]
    danger_reasons: list[str] = field(default_factory=list)
    failure_cause: str | None = None
    lock_slack_s: float | None = None
    wing_end: dict[str, dict] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "failure_reason": self.failure_reason,
            "failure_cause": self.failure_cause,
            "margins": self.margins,
            "extrema": self.extrema,
            "lock_time": self.lock_time,
            "lock_slack_s": self.lock_slack_s,
            "wing_end": self.wing_end,
            "danger_reasons": self.danger_reasons,
        }


def evaluate(
    t: np.ndarray,
    aux: np.ndarray,
    limits: LimitsConfig,
    lock_time: dict[str, float | None],
    t_end: float,
    failure: str | None = None,
    load_factor: str = "aero_normal",
    *,
    wing_end: dict[str, dict] | None = None,
    cause_rule: FailureCauseConfig | None = None,
) -> Evaluation:
    """Evaluate a run from its sample times ``t`` (s) and loads ``aux`` (n, layout.N_AUX);
    ``load_factor`` is the evaluated definition (evaluation.load_factor); ``wing_end`` the wings'
    end state (:func:`wing_end_state`) classified by ``cause_rule``
    (evaluation.failure_cause)."""
    return evaluate_series(
        t,
        aux_series(aux),
        limits,
        lock_time,
        t_end,
        failure,
        load_factor,
        wing_end=wing_end,
        cause_rule=cause_rule,
    )


def aux_series(aux: np.ndarray) -> dict[str, np.ndarray]:
    """The named series (AUX_SERIES) of a loads array (n, layout.N_AUX)."""
    return {name: aux[:, i] for name, i in AUX_SERIES.items()}


def limit_bounds(limits: LimitsConfig) -> dict[str, tuple[float | None, float | None]]:
    """(lower, upper) limit of each evaluated item (MARGIN_NAMES; None: no bound): load factor
    (-), hinge reaction moment (N m, upper only), centre-wing bending M_b/2 (N m)."""
    return {
        "load_factor": (limits.load_factor_min, limits.load_factor_max),
        "hinge_moment": (None, limits.hinge_moment_max_Nm),
        "wing_bending": (limits.bending_min_Nm, limits.bending_max_Nm),
    }


def margins_from_extrema(
    extrema: dict[str, dict[str, float]], limits: LimitsConfig, load_factor: str = "aero_normal"
) -> dict[str, float]:
    """Eq. (13) margins from the series' extrema; ``load_factor`` picks the definition (a key of
    LOAD_FACTOR_SERIES; extrema without it fall back to their "load_factor" entry)."""
    ext = {name: extrema[series] for name, series in MARGIN_SERIES.items()}
    ext["load_factor"] = extrema.get(LOAD_FACTOR_SERIES[load_factor]) or ext["load_factor"]
    return {
        name: eq13(ext[name]["min"], ext[name]["max"], lo, hi)
        for name, (lo, hi) in limit_bounds(limits).items()
    }


def _with_evaluated(series: dict, load_factor: str) -> dict[str, np.ndarray]:
    s = {k: np.asarray(v, float) for k, v in series.items()}
    chosen = LOAD_FACTOR_SERIES[load_factor]
    if chosen in s:
        s["load_factor"] = s[chosen]
    s["hinge_moment"] = hinge_moment(s["M_hinge_B"], s["M_hinge_C"])
    return s


def extrema_of(
    t: np.ndarray, series: dict[str, np.ndarray], load_factor: str | None = None
) -> dict[str, dict[str, float]]:
    """Peak-refined min and max of every series. A PEAK_HOLD series with its ``<name>_min`` and
    ``<name>_max`` companions (a published stream: each sample holds the refined extremes of the
    integrator's steps since the one before, :func:`interval_extremes`) takes its extremes from
    them and from its last sample (the run's end point, which the stream publishes before the run
    is finished, so no hold has it), not from its samples in between (interpolated points, not
    steps); the evaluated load factor's own series (``load_factor``'s, e.g. load_factor_aero)
    gets the held extremes of "load_factor"."""
    ex = {k: peaks(t, v) for k, v in series.items()}
    held = {}
    for k in PEAK_HOLD:
        lo, hi = series.get(f"{k}_min"), series.get(f"{k}_max")
        if k in ex and lo is not None and hi is not None and np.isfinite(hi).any():
            held[k] = (float(np.nanmin(lo)), float(np.nanmax(hi)), float(np.asarray(series[k])[-1]))
    return _with_held(ex, held, load_factor)


def _with_held(
    ex: dict[str, dict[str, float]],
    held: dict[str, tuple[float, float, float]],
    load_factor: str | None,
) -> dict[str, dict[str, float]]:
    """``ex`` with each held series' extremes from its hold, ``held[k]`` = (lowest held, highest
    held, last sample) (:func:`extrema_of`)."""
    for k, (lowest, highest, last) in held.items():
        ex[k] = {"min": min(lowest, last), "max": max(highest, last)}
        if k == "load_factor" and load_factor is not None:
            ex[LOAD_FACTOR_SERIES[load_factor]] = dict(ex[k])
    return ex


def _nan_max(m: float, x: float) -> float:
    """max(m, x) as numpy's max reduces: NaN when either is NaN."""
    return x if m == m and (x != x or x > m) else m


class RunningExtrema:
    """The extremes of a run's named series (a loads stream's samples) as they arrive one sample
    at a time: after each :meth:`add`, :meth:`extrema` gives :func:`extrema_of` over the
    evaluated series so far (:func:`_with_evaluated`: the chosen load factor and the hinge moment
    included), the same floats (:func:`raised_at` run as the compiled loops run it), in constant
    time and memory per sample and without numba (a live monitor: evaluating the whole run at
    each sample grew with its square, and a process that only follows a stream does not pay for
    the compiler). Every sample names the same series."""

    def __init__(self, load_factor: str = "aero_normal") -> None:
        self.load_factor = load_factor
        self.n = 0  # samples so far
        self._t = (math.nan, math.nan)  # the last two sample times, s
        self._v: dict[str, tuple[float, float]] = {}  # name -> its last two samples
        # name -> (max of up, max of down) over the samples whose refinement is final (every
        # one but the last: its right neighbour is still to come)
        self._final: dict[str, tuple[float, float]] = {}
        # PEAK_HOLD name -> [lowest of its _min, highest of its _max (NaNs aside), any finite _max]
        self._held: dict[str, list] = {}

    def add(self, t: float, values: dict[str, float]) -> None:
        """One sample at ``t`` (s) of every series, by name (a time that does not move forward
        makes no interior extreme, as in :func:`raised_at`)."""
        s = {k: float(v) for k, v in _with_evaluated(values, self.load_factor).items()}
        if self.n and s.keys() != self._v.keys():
            raise ValueError(
                f"sample {self.n} names {sorted(s)}, the ones before {sorted(self._v)}"
            )
        t0, t1 = self._t
        for k, x in s.items():
            if self.n == 0:
                self._v[k] = (math.nan, x)
                continue
            # the sample before is now interior: refined by its neighbours (the first sample,
            # its left neighbour's time NaN, is no interior one and enters as it is)
            v0, v1 = self._v[k]
            up = raised_at(t0, t1, t, v0, v1, x)
            down = raised_at(t0, t1, t, -1.0 * v0, -1.0 * v1, -1.0 * x)
            if k in self._final:
                mu, md = self._final[k]
                up, down = _nan_max(mu, up), _nan_max(md, down)
            self._final[k] = (up, down)
            self._v[k] = (v1, x)
        for k in PEAK_HOLD:
            lo, hi = s.get(f"{k}_min"), s.get(f"{k}_max")
            if lo is None or hi is None:
                continue
            h = self._held.setdefault(k, [math.nan, math.nan, False])
            if lo == lo and not h[0] <= lo:
                h[0] = lo
            if hi == hi and not h[1] >= hi:
                h[1] = hi
            h[2] = h[2] or math.isfinite(hi)
        self._t = (t1, t)
        self.n += 1

    def last(self, name: str) -> float:
        """The latest sample of a series (an evaluated one, hinge_moment, included)."""
        return self._v[name][1]

    def extrema(self) -> dict[str, dict[str, float]]:
        """{name: {"min", "max"}} over the samples so far, as :func:`extrema_of` gives them."""
        if self.n == 0:
            raise ValueError("no samples yet")
        ex = {}
        for k, (_, x) in self._v.items():
            up, down = self._final.get(k, (x, -1.0 * x))
            ex[k] = {"min": -1.0 * _nan_max(down, -1.0 * x), "max": 1.0 * _nan_max(up, x)}
        held = {k: (h[0], h[1], self._v[k][1]) for k, h in self._held.items() if h[2] and k in ex}
        return _with_held(ex, held, self.load_factor)


class LoadsBlock(NamedTuple):
    """Consecutive samples of a run, sample times ``t`` (s) and loads ``aux`` (layout.A_*): the
    rows a published sample's peak hold is computed from (:func:`hold_rows`)."""

    t: np.ndarray
    aux: np.ndarray


def hold_rows(t: np.ndarray, t0: float, t1: float) -> slice:
    """The rows of a run's samples (times ``t``, s, non-decreasing, every row final up to t1)
    whose refined extremes a sample published at t1 holds when the one before was published at
    t0: those up to t1, from two before the first at or after t0.

    Every row whose successor lies in [t0, t1] is interior to the block, so refined with its
    final neighbours (:func:`refined`); the block's first and last rows enter unrefined (their
    own refinement is an earlier or a later block's). Over consecutive samples every row is
    covered with its run's refinement, rows added at t0 after the sample there (a release at
    that time) included; rows repeated in two blocks change no extreme."""
    i0 = int(np.searchsorted(t, t0, side="left"))
    i1 = int(np.searchsorted(t, t1, side="right"))
    return slice(max(i0 - 2, 0), i1)


def interval_extremes(
    t: np.ndarray, aux: np.ndarray, load_factor: str = "aero_normal"
) -> dict[str, float]:
    """``<name>_min`` and ``<name>_max`` of the PEAK_HOLD series over a block of rows of a run's
    samples (:func:`hold_rows`; times ``t``, s, loads ``aux``), each row peak-refined by its
    neighbours in the block (:func:`refined`); NaN for an empty block."""
    if len(aux) == 0:
        return {f"{k}_{m}": math.nan for k in PEAK_HOLD for m in ("min", "max")}
    s = _with_evaluated(aux_series(aux), load_factor)
    out = {}
    for k in PEAK_HOLD:
        out[f"{k}_min"] = float(np.min(refined(t, s[k], -1.0)))
        out[f"{k}_max"] = float(np.max(refined(t, s[k], 1.0)))
    return out


def live_margins(
    t: np.ndarray,
    series: dict[str, np.ndarray],
    limits: LimitsConfig,
    load_factor: str = "aero_normal",
) -> dict[str, float]:
    """Eq. (13) margins of the series so far (for a live monitor)."""
    t = np.asarray(t, float)
    s = _with_evaluated(series, load_factor)
    keys = [*PEAK_HOLD, *(f"{k}_{m}" for k in PEAK_HOLD for m in ("min", "max"))]
    return margins_from_extrema(
        extrema_of(t, {k: s[k] for k in keys if k in s}, load_factor), limits, load_factor
    )


def evaluate_series(
    t: np.ndarray,
    series: dict[str, np.ndarray],
    limits: LimitsConfig,
    lock_time: dict[str, float | None],
    t_end: float,
    failure: str | None = None,
    load_factor: str = "aero_normal",
    *,
    wing_end: dict[str, dict] | None = None,
    cause_rule: FailureCauseConfig | None = None,
) -> Evaluation:
    """Evaluate named time series: ``M_hinge_B``, ``M_hinge_C``, ``M_bending`` and the evaluated
    load factor (its own name, e.g. ``load_factor_aero``, or ``load_factor``) are required; any
    others present get their extrema reported. Without ``wing_end`` (the wings' end state,
    classified by ``cause_rule``) a failure by a wing not locked has the cause "unknown"."""
    t = np.asarray(t, float)
    s = _with_evaluated(series, load_factor)
    return evaluation_of(
        extrema_of(t, s, load_factor),
        limits,
        lock_time,
        t_end,
        failure,
        load_factor,
        wing_end=wing_end,
        cause_rule=cause_rule,
    )


def evaluation_of(
    extrema: dict[str, dict[str, float]],
    limits: LimitsConfig,
    lock_time: dict[str, float | None],
    t_end: float,
    failure: str | None = None,
    load_factor: str = "aero_normal",
    *,
    wing_end: dict[str, dict] | None = None,
    cause_rule: FailureCauseConfig | None = None,
) -> Evaluation:
    """The evaluation of a run from its evaluated series' extrema (:func:`extrema_of`, or
    :class:`RunningExtrema` as a stream arrives); the rest as :func:`evaluate_series`."""
    if wing_end is not None and cause_rule is None:
        raise ValueError("the wings' end state is classified by a cause_rule; none given")
    margins = margins_from_extrema(extrema, limits, load_factor)
    status, reason, danger = status_of(margins, lock_time, t_end, failure)
    ends = {} if wing_end is None else classified_wing_end(wing_end, lock_time, cause_rule, failure)
    return Evaluation(
        status,
        reason,
        margins,
        extrema,
        dict(lock_time),
        danger,
        failure_cause=failure_cause(status, failure, lock_time, ends, cause_rule),
        lock_slack_s=lock_slack(lock_time, t_end),
        wing_end=ends,
    )


def status_of(
    margins: dict[str, float],
    lock_time: dict[str, float | None],
    t_end: float,
    failure: str | None = None,
) -> tuple[str, str | None, list[str]]:
    """(status, failure reason, negative margins): failure if a wing is not locked at the end,
    on contact or divergence; danger if a margin is negative; success otherwise."""
    reason = failure
    if reason is None:
        unlocked = [w for w in WING_NAMES if lock_time.get(w) is None]
        if unlocked:
            reason = f"{' and '.join(unlocked)} wing not locked at t = {t_end:g} s"
    danger = [k for k, v in margins.items() if v < 0]
    if reason is not None:
        return FAILURE, reason, danger
    return (DANGER if danger else SUCCESS), None, danger


# ---- failure causes and lock slack ---------------------------------------------------------------
# A wing's own cause when it is not locked, in the order that decides the run's cause: a wing that
# no longer run could save (never released, or held by the air) outweighs one still moving.
WING_CAUSES = (NOT_RELEASED, HELD_BY_AIR, STILL_MOVING)


def wing_end_state(y_end: np.ndarray, release_time: dict[str, float | None]) -> dict[str, dict]:
    """Each wing's state at the run's end from its last state vector (layout.Y_*): deployment
    angle ``theta_deg`` (deg, 0 folded, 180 aligned), its rate ``rate_deg_s`` (deg/s) and whether
    its hinge was ``released`` (a release time in ``release_time``)."""
    return {
        w: {
            "theta_deg": math.degrees(float(y_end[L.Y_THETA_B + j])),
            "rate_deg_s": math.degrees(float(y_end[L.Y_THETADOT_B + j])),
            "released": release_time.get(w) is not None,
        }
        for j, w in enumerate(WING_NAMES)
    }


def time_to_lock(theta_deg: float, rate_deg_s: float) -> float:
    """The time a wing at ``theta_deg`` (deg) moving at ``rate_deg_s`` (deg/s) takes to reach
    180 deg at that rate, s: (180 - theta) / rate; inf when it is not moving towards it."""
    if rate_deg_s <= 0.0:
        return math.inf
    return max(180.0 - theta_deg, 0.0) / rate_deg_s


def wing_cause(end: dict, rule: FailureCauseConfig) -> str:
    """Why one wing is not locked at the end (WING_CAUSES), from its end state
    (:func:`wing_end_state`) under ``rule`` (evaluation.failure_cause)."""
    if not end["released"]:
        return NOT_RELEASED
    rate = end["rate_deg_s"]
    moving = rate >= rule.min_rate_deg_s
    if moving and time_to_lock(end["theta_deg"], rate) <= rule.lock_horizon_s:
        return STILL_MOVING
    return HELD_BY_AIR


def classified_wing_end(
    wing_end: dict[str, dict],
    lock_time: dict[str, float | None],
    rule: FailureCauseConfig,
    failure: str | None = None,
) -> dict[str, dict]:
    """The wings' end states with, for a wing not locked, ``time_to_lock_s`` (s,
    :func:`time_to_lock`; None when not moving towards the lock) and its ``cause``
    (:func:`wing_cause`); both None for a locked wing, the cause None too when an event
    (``failure``: contact, divergence) ended the run."""
    out = {}
    for w, end in wing_end.items():
        unlocked = lock_time.get(w) is None
        ttl = time_to_lock(end["theta_deg"], end["rate_deg_s"]) if unlocked else math.inf
        out[w] = {
            "theta_deg": end["theta_deg"],
            "rate_deg_s": end["rate_deg_s"],
            "released": end["released"],
            "time_to_lock_s": ttl if math.isfinite(ttl) else None,
            "cause": wing_cause(end, rule) if unlocked and failure is None else None,
        }
    return out


def run_ending_cause(failure: str) -> str:
    """The cause of a run ended by an event (its failure text, interface.names): tips in contact,
    numerical (divergence); unknown for any other text."""
    if failure == CONTACT_FAILURE:
        return TIPS_IN_CONTACT
    if failure.startswith(DIVERGED_FAILURE):
        return NUMERICAL
    return UNKNOWN_CAUSE


def failure_cause(
    status: str,
    failure: str | None,
    lock_time: dict[str, float | None],
    wing_end: dict[str, dict],
    rule: FailureCauseConfig | None,
) -> str | None:
    """The cause of a failed run (None for any other status): the run-ending event's
    (:func:`run_ending_cause`), else the first of WING_CAUSES among its unlocked wings (each by
    :func:`wing_cause` under ``rule``); unknown when an unlocked wing has no end state."""
    if status != FAILURE:
        return None
    if failure is not None:
        return run_ending_cause(failure)
    unlocked = [w for w in WING_NAMES if lock_time.get(w) is None]
    if not unlocked or rule is None or any(w not in wing_end for w in unlocked):
        return UNKNOWN_CAUSE
    causes = {wing_cause(wing_end[w], rule) for w in unlocked}
    return next(c for c in WING_CAUSES if c in causes)


def lock_slack(lock_time: dict[str, float | None], t_end: float) -> float | None:
    """The end time ``t_end`` minus the last lock time (s): how close to the end the run locked;
    None when a wing never locked."""
    times = [lock_time.get(w) for w in WING_NAMES]
    if any(v is None for v in times):
        return None
    return float(t_end - max(times))
