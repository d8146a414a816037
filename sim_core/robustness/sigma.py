"""Sigma levels by the sensitivity method (paper Eqs. 2, 4-12), plus the combined level.

Evaluation functions e_j are the three margins of Eq. (13) (LSL = 0, no USL), so Eq. (2) is
``n = mu_e / sigma_e``. First order (Eqs. 4-6): ``mu_e = e(mu_x)``,
``sigma_e,i = |de/dx_i| sigma_x,i`` with the derivative by a forward (or central) difference of
step Delta_i. Per design point and dispersion: ``n_min`` and ``E*_contributing`` (Eqs. 8-9); per
design point: ``n_min_total``, ``V_contributing``, ``E_contributing`` (Eqs. 10-12). One step past
the paper: ``n_combined`` with ``sigma_e = sqrt(sum_i sigma_e,i^2)``, all four dispersions acting
together.

Danger points (a nominal margin negative): Eq. (2) still gives each sigma level, now negative,
but its minimum over the dispersions picks the one with the *smallest* spread (the surest to stay
unsafe), which says nothing about what contributes. There the contributing evaluation is the
violated one that is least recoverable, the smallest ``mu_e / max_i sigma_e,i``;
``V_contributing`` is the dispersion that moves it most (the largest ``sigma_e,i``); and
``n_min_total`` is its sigma level under that dispersion, ``mu_e / max_i sigma_e,i`` (negative:
Phi(n) is the best chance any one dispersion gives of a safe deployment). ``danger_point`` marks
these points; reports and figures show them apart.

Failed runs are not dropped:

* a failed nominal run makes every sigma level of the point -inf (status failure);
* a failed perturbed run replaces that dispersion's finite difference: the failure lies
  ``|Delta_i| / sigma_i`` standard deviations away, so every evaluation function gets
  ``|n| = |Delta_i| / sigma_i`` with the sign of its nominal margin, and E* reads "failure".
  ``n_combined`` is then at most the smallest such bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .. import fpmath
from ..interface.names import DANGER, FAILURE, SUCCESS
from ..interface.names import MARGIN_NAMES as EVALUATIONS

_RANK = {SUCCESS: 0, DANGER: 1, FAILURE: 2}


@dataclass(frozen=True)
class Outcome:
    """What one simulation contributes: its status and margins (N m or -)."""

    status: str
    margins: dict[str, float]


def worst(*statuses: str) -> str:
    return max(statuses, key=_RANK.__getitem__)


def sigma_level(mu: float, sigma: float, lsl: float = 0.0, usl: float | None = None) -> float:
    """Eq. (2): min((mu - LSL) / sigma, (USL - mu) / sigma); +-inf when sigma = 0."""
    parts = [mu - lsl] + ([usl - mu] if usl is not None else [])
    d = min(parts)
    if sigma > 0:
        return d / sigma
    return math.inf if d > 0 else (-math.inf if d < 0 else 0.0)


def derivative(nominal: float, plus: float, minus: float | None, step: float) -> float:
    """Eq. (6): forward difference, or central when the minus-side value is given."""
    if minus is None:
        return (plus - nominal) / step
    return (plus - minus) / (2.0 * step)


@dataclass
class PointSigma:
    """All sigma-level results of one design point."""

    n: dict[str, dict[str, float]] = field(default_factory=dict)  # [dispersion][evaluation]
    sigma_e: dict[str, dict[str, float]] = field(default_factory=dict)
    n_min: dict[str, float] = field(default_factory=dict)  # Eq. (8)
    E_star: dict[str, str] = field(default_factory=dict)  # Eq. (9)
    status: dict[str, str] = field(default_factory=dict)  # per dispersion
    n_min_total: float = math.nan  # Eq. (10)
    V_contributing: str = ""  # Eq. (12)
    E_contributing: str = ""  # Eq. (11)
    n_combined: float = math.nan
    E_combined: str = ""
    overall_status: str = SUCCESS
    danger_point: bool = False  # a nominal margin is negative (the rule above)


def analyse_point(
    nominal: Outcome,
    perturbed: dict[str, tuple[Outcome, Outcome | None]],
    sigma_x: dict[str, float],
    step: dict[str, float],
) -> PointSigma:
    """Sigma levels of one design point from its nominal and perturbed runs.

    perturbed[d] = (plus run, minus run or None) for each dispersion d, in the dispersions' order.
    """
    out = PointSigma()
    mu = nominal.margins
    statuses = [nominal.status]
    var_comb = dict.fromkeys(EVALUATIONS, 0.0)
    bounds: list[tuple[float, str]] = []
    for d, (plus, minus) in perturbed.items():
        st = worst(nominal.status, plus.status, *([minus.status] if minus else []))
        out.status[d] = st
        statuses.append(st)
        if nominal.status == FAILURE:
            out.n[d] = dict.fromkeys(EVALUATIONS, -math.inf)
            out.sigma_e[d] = dict.fromkeys(EVALUATIONS, math.nan)
            out.n_min[d], out.E_star[d] = -math.inf, FAILURE
            continue
        failed = plus.status == FAILURE or (minus is not None and minus.status == FAILURE)
        if failed:
            b = abs(step[d]) / sigma_x[d]
            out.n[d] = {e: (b if mu[e] >= 0 else -b) for e in EVALUATIONS}
            out.sigma_e[d] = dict.fromkeys(EVALUATIONS, math.nan)
            out.n_min[d], out.E_star[d] = min(out.n[d].values()), FAILURE
            bounds.append((out.n_min[d], FAILURE))
            continue
        n_d, s_d = {}, {}
        for e in EVALUATIONS:
            de = derivative(mu[e], plus.margins[e], minus.margins[e] if minus else None, step[d])
            s = abs(de) * sigma_x[d]  # Eq. (5)
            s_d[e] = s
            n_d[e] = sigma_level(mu[e], s)
            var_comb[e] += s * s
        out.n[d], out.sigma_e[d] = n_d, s_d
        e_min = min(EVALUATIONS, key=lambda e: n_d[e])
        out.n_min[d], out.E_star[d] = n_d[e_min], e_min
    out.overall_status = worst(*statuses)
    d_min = min(out.n_min, key=lambda d: out.n_min[d])
    out.n_min_total, out.V_contributing, out.E_contributing = (
        out.n_min[d_min],
        d_min,
        out.E_star[d_min],
    )
    violated = [e for e in EVALUATIONS if mu[e] < 0]
    if violated and nominal.status != FAILURE:
        out.danger_point = True
        _danger_contributions(out, mu, violated)
    if nominal.status == FAILURE:
        out.n_combined, out.E_combined = -math.inf, FAILURE
        return out
    comb = {e: sigma_level(mu[e], math.sqrt(var_comb[e])) for e in EVALUATIONS}
    e_c = min(EVALUATIONS, key=comb.__getitem__)
    out.n_combined, out.E_combined = comb[e_c], e_c
    for b, why in bounds:
        if b < out.n_combined:
            out.n_combined, out.E_combined = b, why
    return out


def _danger_contributions(out: PointSigma, mu: dict[str, float], violated: list[str]) -> None:
    """The contributing evaluation and dispersion of a danger point (module docstring)."""

    def largest(e: str) -> tuple[str, float]:
        spreads = {d: s[e] for d, s in out.sigma_e.items() if math.isfinite(s.get(e, math.nan))}
        if not spreads:  # every perturbed run failed: the bounds decide, as elsewhere
            return min(out.n_min, key=out.n_min.__getitem__), 0.0
        d = max(spreads, key=spreads.__getitem__)
        return d, spreads[d]

    def level(e: str) -> float:
        return sigma_level(mu[e], largest(e)[1])

    e = min(violated, key=level)
    d, _ = largest(e)
    out.n_min_total, out.V_contributing, out.E_contributing = level(e), d, e


def normal_cdf(x: float) -> float:
    """Phi(x), the standard normal distribution function."""
    if math.isinf(x):
        return 1.0 if x > 0 else 0.0
    return 0.5 * fpmath.erfc(-x / math.sqrt(2.0))  # the same bits on every CPU


def p_one_sided(n: float) -> float:
    """Probability of staying above the lower limit implied by sigma level n (normal theory)."""
    return normal_cdf(n)


def p_two_sided(n: float) -> float:
    """The paper's Table 1 convention, P(|z| < n) = 2 Phi(n) - 1 (68.27 % at n = 1)."""
    return 2.0 * normal_cdf(n) - 1.0 if n >= 0 else 0.0
