"""How far a verdict may move when the integration is loosened, and two grids compared against it.

The step-convergence study (``tools/step_study.py``, docs/model.md "Integrator: the step study")
runs the paper grid under a tight reference integration and under each candidate setting of the
tolerances, the step limit and the latched-wing treatment, and compares every stored run and every
design point with the reference's. The bounds below were fixed before any candidate was scored:

* a run agrees when its status is the same, each margin within :data:`MARGIN_BOUND` (of its unit:
  g for the load factor, N m for the moments) and each lock time within :data:`LOCK_BOUND_S`
  (both wings locked in both, or the same wing unlocked);
* a design point agrees when its overall status is the same and its ``n_min_total`` (Eq. 10)
  within :data:`SIGMA_BOUND`, both capped at :data:`SIGMA_CAP` (beyond it every status is the
  same);
* a setting is within bounds when at most :data:`RUNS_OUT_MAX` of the runs and
  :data:`POINTS_OUT_MAX` of the design points disagree. A run at a cliff of the model (a tip that
  just touches, a wing that just locks) can flip under any change of the step sequence, the tight
  reference's own included; the fractions leave room for those and no more.

``bench_compare.py`` counts the runs of two trees' grids outside the same run bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..config import Config
from ..interface.names import MARGIN_NAMES, WING_NAMES
from .analysis import analyse_grid
from .store import RunRecord

MARGIN_BOUND = {"load_factor": 0.02, "hinge_moment": 0.05, "wing_bending": 0.05}  # g, N m, N m
LOCK_BOUND_S = 1e-3  # s: a lock time to a millisecond (the limits act on loads, not on times)
SIGMA_BOUND = 0.1  # n_min_total, sigma: a tenth of the steps the paper reads its maps in
SIGMA_CAP = 6.0  # sigma: twice the paper's 3-sigma target
RUNS_OUT_MAX = 0.01  # fraction of the grid's runs that may disagree
POINTS_OUT_MAX = 0.01  # fraction of the design points that may disagree


def run_disagreement(a: RunRecord, b: RunRecord) -> str | None:
    """What of run b is outside the bounds of run a (the first thing found), or None."""
    if a.status != b.status:
        return f"status {a.status} -> {b.status}"
    for name in MARGIN_NAMES:
        ma, mb = a.margins[name], b.margins[name]
        if math.isnan(ma) and math.isnan(mb):
            continue
        if not abs(ma - mb) <= MARGIN_BOUND[name]:
            return f"margin {name} {ma:.4g} -> {mb:.4g}"
    for wing in WING_NAMES:
        ta, tb = a.lock_time[wing], b.lock_time[wing]
        if (ta is None) != (tb is None):
            return f"lock {wing} {ta} -> {tb}"
        if ta is not None and not abs(ta - tb) <= LOCK_BOUND_S:
            return f"lock {wing} {ta:.4f} -> {tb:.4f} s"
    return None


def _capped(n: float) -> float:
    return min(n, SIGMA_CAP) if not math.isnan(n) else n


@dataclass
class Comparison:
    """Two grids of the same design points compared against the bounds."""

    runs: int
    runs_out: dict[str, str]  # run key -> what disagrees
    points: int
    points_out: dict[str, str]  # "F=..|T_SR=.." -> what disagrees
    max_margin_delta: dict[str, float] = field(default_factory=dict)  # over runs of equal status
    max_lock_delta_s: float = 0.0
    max_sigma_delta: float = 0.0  # capped n_min_total, over the points

    @property
    def within(self) -> bool:
        return (
            len(self.runs_out) <= RUNS_OUT_MAX * self.runs
            and len(self.points_out) <= POINTS_OUT_MAX * self.points
        )

    def to_dict(self) -> dict:
        return {
            "runs": self.runs,
            "runs_out": len(self.runs_out),
            "points": self.points,
            "points_out": len(self.points_out),
            "within": self.within,
            "max_margin_delta": self.max_margin_delta,
            "max_lock_delta_s": self.max_lock_delta_s,
            "max_sigma_delta": self.max_sigma_delta,
            "runs_out_detail": dict(sorted(self.runs_out.items())),
            "points_out_detail": dict(sorted(self.points_out.items())),
        }


def compare(
    cfg: Config, reference: list[RunRecord], other: list[RunRecord], Fs, T_SRs
) -> Comparison:
    """Grid ``other`` against grid ``reference`` (the same run keys; cfg: the analysis's
    configuration, its dispersions and limits)."""
    ref = {r.run_key: r for r in reference}
    oth = {r.run_key: r for r in other}
    if set(ref) != set(oth):
        missing = sorted(set(ref) ^ set(oth))[0]
        raise ValueError(f"the two grids hold different runs (first: {missing})")
    runs_out = {}
    dm = dict.fromkeys(MARGIN_NAMES, 0.0)
    dl = 0.0
    for key, a in ref.items():
        b = oth[key]
        what = run_disagreement(a, b)
        if what is not None:
            runs_out[key] = what
        if a.status != b.status:
            continue
        for name in MARGIN_NAMES:
            d = abs(a.margins[name] - b.margins[name])
            if not math.isnan(d):
                dm[name] = max(dm[name], d)
        for wing in WING_NAMES:
            ta, tb = a.lock_time[wing], b.lock_time[wing]
            if ta is not None and tb is not None:
                dl = max(dl, abs(ta - tb))
    ga = analyse_grid(cfg, reference, Fs, T_SRs)
    gb = analyse_grid(cfg, other, Fs, T_SRs)
    points_out = {}
    ds = 0.0
    for key, pa in ga.points.items():
        pb = gb.points[key]
        label = f"F={key[0]:.4g}|T_SR={key[1]:.4g}"
        na, nb = _capped(pa.n_min_total), _capped(pb.n_min_total)
        same = na == nb or (math.isnan(na) and math.isnan(nb))  # -inf and -inf alike
        d = 0.0 if same else abs(na - nb)
        if not math.isnan(d):
            ds = max(ds, d)
        if pa.overall_status != pb.overall_status:
            points_out[label] = f"status {pa.overall_status} -> {pb.overall_status}"
        elif not d <= SIGMA_BOUND:
            points_out[label] = f"n_min_total {na:.3f} -> {nb:.3f}"
    return Comparison(len(ref), runs_out, len(ga.points), points_out, dm, dl, ds)
