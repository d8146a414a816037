"""Mechanism audit at the design point: what each dispersion does, under each modelling option.

For every dispersion at +-1 sigma (everything else nominal), at F = 0.7, T_SR = 1.0 s: each
wing's speed entering the absorber and at the latch (rad/s), the extreme angles of attack of A,
the three load factors' extremes, the peak hinge moment and the three margins, beside the
nominal run. Run under a set of modelling options (one changed at a time from a base), so the
audit shows which option lets which paper mechanism (Figs. 6-7) appear:

* Fig. 6, gust: "the wing deploys too rapidly owing to the surrounding gust" -> arrival speed and
  hinge moment should rise with the gust;
* Fig. 7, pitch: "the change of the extremal value of the angle-of-attack" -> the load factor;
  "the folding-direction aerodynamic force due to a bad initial pitch angle" -> the low-F limit.

    python tools/mechanism_audit.py        (writes docs/results/mechanism_audit.json)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from results_io import write_results

from sim_core import layout as L
from sim_core import load_config, simulate

BASE = {
    "gust.model": "one_minus_cos",
    "gust.gradient_m": 45.0,
    "aero.table_file": "flat_plate_360_gentle.csv",
    "hinges.absorber.c_max_Nms_per_rad": 2.0,
    "hinges.absorber.stroke_deg": 100.0,
    "hinges.absorber.exponent": 1.0,
    # the audit ran before the calibration, on the latch stiffness of the time; pinned, so that
    # the audit the calibration plan rests on stays what it was whatever the defaults become
    "hinges.latch.stiffness_Nm_per_rad": 2000.0,
    "hinges.latch.damping_ratio": 0.1,
}
VARIANTS = {  # name -> overrides on top of BASE
    "base (1-cos gust H 45 m, gentle table, latch, absorber 2 N m s, 100 deg, p 1)": {},
    "gust steady from rest": {"gust.model": "steady"},
    "gust ramp-hold H 45 m": {"gust.model": "ramp_hold"},
    "gust 1-cos H 20 m": {"gust.gradient_m": 20.0},
    "gust 1-cos H 80 m": {"gust.gradient_m": 80.0},
    "gust axis body": {"gust.axis": "body"},
    "sharp-stall table": {"aero.table_file": "flat_plate_360.csv"},
    "isotropic sideslip": {"aero.sideslip": "isotropic"},
    "kinematic lock": {"hinges.lock.model": "kinematic"},
    "linear stop (k 22)": {"hinges.lock.model": "linear_stop"},
    "light absorber (0.7 N m s)": {"hinges.absorber.c_max_Nms_per_rad": 0.7},
    "heavy absorber (4 N m s)": {"hinges.absorber.c_max_Nms_per_rad": 4.0},
    # the second study's defaults, restated on BASE
    "second study's defaults (steady gust, absorber 36 deg, 2.26 N m s, p 1.3)": {
        "gust.model": "steady",
        "hinges.absorber.stroke_deg": 35.98,
        "hinges.absorber.c_max_Nms_per_rad": 2.263,
        "hinges.absorber.exponent": 1.296,
        "hinges.latch.stiffness_Nm_per_rad": 3685.0,
    },
}


def _preset(name: str) -> dict:
    """A shipped preset's keys, as overrides on BASE (each preset sets every key BASE does that
    matters to it: its gust, table, lock, absorber and latch or stop)."""
    from sim_core.config import presets, read_yaml_file
    from sim_core.scenario import flatten_keys

    return flatten_keys(read_yaml_file(presets()[name], "--preset"))


# the study-3 presets (the hardware one the shipped defaults), whole
VARIANTS["the hardware preset (the defaults: rate damper over 132 deg, latch 1866)"] = _preset(
    "hardware"
)
VARIANTS["the paper preset (compliant stop k 8.26 N m/rad, zeta 0.037)"] = _preset("paper")


def _row(r) -> dict:
    e = r.evaluation
    c = r.config
    start = np.pi - np.radians(c.hinges.absorber.stroke_deg)
    out = {"status": e.status, "failure_reason": e.failure_reason, "margins": e.margins}
    for wing, th, thd in (
        ("right", L.Y_THETA_B, L.Y_THETADOT_B),
        ("left", L.Y_THETA_C, L.Y_THETADOT_C),
    ):
        theta = r.y[:, th]
        i_abs = int(np.argmax(theta >= start)) if np.any(theta >= start) else None
        lt = e.lock_time[wing]
        i_lock = int(np.searchsorted(r.t, lt)) if lt is not None else None
        out[f"{wing}_entry_rate"] = None if i_abs is None else float(r.y[i_abs, thd])
        out[f"{wing}_lock_rate"] = None if i_lock is None else float(r.y[max(i_lock - 1, 0), thd])
        out[f"{wing}_lock_time"] = lt
    for k in (
        "alpha_A",
        "load_factor_aero",
        "load_factor_lift",
        "load_factor_accel",
        "hinge_moment",
        "M_bending",
    ):
        out[k] = e.extrema[k]
    return out


def audit(overrides: dict) -> dict:
    cfg = load_config(overrides={**BASE, **overrides})
    res = {"nominal": _row(simulate(cfg))}
    for name, d in cfg.dispersions.items():
        for s in (-1, 1):
            c = cfg.replace(**{d.key: d.mean + s * d.sigma})
            res[f"{name}{s:+d}sigma"] = _row(simulate(c))
    return res


def main() -> int:
    out = {
        "base": BASE,
        "design_point": {"F": 0.7, "T_SR": 1.0},
        "variants": {name: {"overrides": o, **audit(o)} for name, o in VARIANTS.items()},
    }
    path = write_results("docs/results/mechanism_audit.json", "tools/mechanism_audit.py", out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
