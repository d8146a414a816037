"""The calibrations of docs/calibration_plan.md (study 1), docs/calibration_plan_2.md (study 2)
and docs/calibration_plan_3.md (study 3), exactly as written there.

Scrambled Sobol candidates over the plan's parameters; study 2 first drops every candidate that
is not physically admissible (the absorber's creep time at F = 0.5, the deployment in vacuum, the
latch's give). Each candidate is scored on the two fitted statements only (S01: the design point's
n_min_total above 5; S08: the smallest F deploying under the pitch dispersion in 0.35-0.65), from
the design point's sensitivity runs and, at every grid point, the nominal and the pitch-perturbed
run. Lexicographic score: statements held, then n_min_total capped at 10, then -|F_min - 0.5|;
ties to the earlier candidate. Study 2 then tries the cliff guard (joint Monte Carlo at the
design point, the neighbours' lock slack, the grid rerun with a later end) on the ranked
candidates in rank order until one passes. Each candidate's runs go to its own resumable store;
the scores to the study's results file, written after every candidate, so an interrupted search
resumes.

Study 3 does the same for each of its two families (paper: a compliant stop; hardware: a
rate-damped hinge and a latch), with admissibility the vacuum deployment alone and the guards
the two deadline checks (no Monte Carlo part), and names the default preset.

    python tools/calibrate.py [--study 1|2|3] [--family paper|hardware] [--workers N]
                              [--out DIR] [--budget-min M]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_io import write_results  # noqa: E402

RESULTS = "docs/results/calibration.json"
SEED = 20261213
N_CANDIDATES = 128
A_PRIORI = {  # study 1: fixed, not searched (docs/calibration_plan.md)
    "gust.model": "one_minus_cos",
    "gust.axis": "inertial",
    "aero.table_file": "flat_plate_360_gentle.csv",
    "aero.sideslip": "crossflow",
    "hinges.lock.model": "latch",
    "hinges.absorber.law": "progressive_damper",
    "hinges.latch.damping_ratio": 0.1,
    "evaluation.load_factor": "aero_normal",
    "robustness.difference": "forward",
}
PARAMETERS = [  # (key, low, high, log-uniform)
    ("hinges.absorber.c_max_Nms_per_rad", 0.5, 5.0, True),
    ("hinges.absorber.stroke_deg", 45.0, 120.0, False),
    ("hinges.absorber.exponent", 0.5, 3.0, False),
    ("hinges.latch.stiffness_Nm_per_rad", 1000.0, 5000.0, True),
    ("gust.gradient_m", 15.0, 90.0, False),
    ("robustness.step_sigma", 0.1, 1.0, False),
]
DESIGN = (0.7, 1.0)

# ---- study 2 (docs/calibration_plan_2.md) -----------------------------------------------------
RESULTS_2 = "docs/results/calibration_2.json"
SEED_2 = 20261217
A_PRIORI_2 = {  # section 1 of the plan: from the paper's text, not searched
    "gust.model": "steady",
    "gust.axis": "inertial",
    "evaluation.load_factor": "aero_normal",
    "robustness.difference": "forward",
    "robustness.step_sigma": 0.674,
    "aero.table_file": "flat_plate_360_gentle.csv",
    "aero.sideslip": "crossflow",
    "hinges.lock.model": "latch",
    "hinges.absorber.law": "progressive_damper",
    "hinges.latch.damping_ratio": 0.1,
}
PARAMETERS_2 = [  # section 2
    ("hinges.absorber.stroke_deg", 30.0, 60.0, False),
    ("hinges.absorber.c_max_Nms_per_rad", 0.2, 3.0, True),
    ("hinges.absorber.exponent", 0.0, 2.0, False),
    ("hinges.latch.stiffness_Nm_per_rad", 1031.0, 5000.0, True),
]
CREEP_F, CREEP_MAX_S = 0.5, 0.5  # admissibility 1: creep time at F = 0.5 at most 0.5 s
VACUUM_LOCK_MAX_S = 1.0  # admissibility 2: each wing locks within 1 s of its release in vacuum
LATCH_MIN_NM_PER_RAD = 18.0 / math.radians(1.0)  # admissibility 3: <= 1 deg under 18 N m
GUARD_MC_SAMPLES, GUARD_MC_SEED, GUARD_P_LOW = 400, 1, 0.95  # guard 1
GUARD_SLACK_S = 0.5  # guard 2: every wing locked this long before the end
GUARD_LATE_END_S, GUARD_STATUS_SHARE = 4.0, 0.05  # guard 3: the end at T_SR + 4 s, < 5 % changed
GUARD_TRIES, GUARD_BUDGET_MIN = 24, 90.0
NEIGHBOURS = [(f, t) for f in (0.675, 0.7, 0.75) for t in (0.9, 1.0, 1.1)]  # with the centre

# ---- study 3 (docs/calibration_plan_3.md) -----------------------------------------------------
RESULTS_3 = "docs/results/calibration_3.json"
A_PRIORI_3 = {  # section 1: study 2's a-priori choices, both families
    "gust.model": "steady",
    "gust.axis": "inertial",
    "evaluation.load_factor": "aero_normal",
    "robustness.difference": "forward",
    "robustness.step_sigma": 0.674,
    "aero.table_file": "flat_plate_360_gentle.csv",
    "aero.sideslip": "crossflow",
}
FAMILIES = {  # section 2: each family's a-priori choices, its parameters (key, low, high, log),
    # section 4: its Sobol seed, number of candidates and scoring budget (min)
    "paper": {
        "a_priori": {
            "hinges.lock.model": "linear_stop",
            "hinges.absorber.law": "none",
            "hinges.stop.damping_ramp_deg": 1.0,
        },
        "parameters": [
            ("hinges.stop.stiffness_Nm_per_rad", 5.0, 60.0, True),
            ("hinges.stop.damping_ratio", 0.02, 0.5, True),
        ],
        "seed": 20261223,
        "candidates": 64,
        "budget_min": 30.0,
    },
    "hardware": {
        "a_priori": {
            "hinges.lock.model": "latch",
            "hinges.absorber.law": "progressive_damper",
            "hinges.latch.damping_ratio": 0.1,
            "hinges.latch.damping_ramp_deg": 0.2,
        },
        "parameters": [
            ("hinges.absorber.stroke_deg", 30.0, 180.0, False),
            ("hinges.absorber.c_max_Nms_per_rad", 0.1, 5.0, True),
            ("hinges.absorber.exponent", 0.0, 3.0, False),
            ("hinges.latch.stiffness_Nm_per_rad", 1031.0, 5000.0, True),
        ],
        "seed": 20261224,
        "candidates": 128,
        "budget_min": 60.0,
    },
}
VACUUM_F_3 = 0.5  # section 3: both wings lock in vacuum at F = 0.5, T_SR = 1.0 s, before the end
GUARD_TRIES_3, GUARD_BUDGET_MIN_3 = 24, 45.0  # section 5, per family


def candidates(parameters=PARAMETERS, seed: int = SEED, n: int = N_CANDIDATES) -> list[dict]:
    from scipy.stats import qmc

    u = qmc.Sobol(d=len(parameters), scramble=True, seed=seed).random(n)
    out = []
    for row in u:
        c = {}
        for x, (key, lo, hi, log) in zip(row, parameters, strict=True):
            c[key] = float(
                math.exp(math.log(lo) + x * math.log(hi / lo)) if log else lo + x * (hi - lo)
            )
        out.append(c)
    return out


def score(cfg, store) -> dict:
    """S01 and S08 from the candidate's runs, and the lexicographic score."""
    from sim_core.robustness.analysis import outcome, point_sigma
    from sim_core.robustness.paper_check import lowest_deploying_F, s01_holds, s08_holds
    from sim_core.robustness.runner import grid_jobs, parse_range
    from sim_core.robustness.sigma import worst

    by_key = {r.run_key: r for r in store.records("sens")}
    design = point_sigma(cfg, *DESIGN, by_key)

    def pitch_status(f: float, t: float) -> str:
        jobs = [j for j in grid_jobs(cfg, [f], [t]) if j.dispersion in ("nominal", "pitch")]
        return worst(*(outcome(by_key[j.run_key], cfg).status for j in jobs))

    f_min = lowest_deploying_F(
        parse_range("0:1.5:21", "--F"), parse_range("0:2:21", "--t-sr"), pitch_status
    )
    n = design.n_min_total
    s01, s08 = s01_holds(n), s08_holds(f_min)
    return {
        "n_min_total_design": n,
        "F_min": f_min,
        "S01": s01,
        "S08": s08,
        "design_status": dict(design.status),  # per dispersion (S16: success for all four)
        "score": [
            int(s01) + int(s08),
            min(n, 10.0) if not math.isnan(n) else -math.inf,
            -abs(f_min - 0.5) if f_min is not None else -math.inf,
        ],
    }


def jobs_for(cfg) -> list:
    from sim_core.robustness.runner import grid_jobs, parse_range, sensitivity_jobs, unique

    grid = [
        j
        for j in grid_jobs(cfg, parse_range("0:1.5:21", "--F"), parse_range("0:2:21", "--t-sr"))
        if j.dispersion in ("nominal", "pitch")
    ]
    return unique(sensitivity_jobs(cfg, *DESIGN) + grid)


def admissibility(cfg) -> dict:
    """Study 2, section 3: the three physical conditions, before any score (each with its
    number); ``admissible`` when all hold."""
    from sim_core import build_model, simulate

    a = cfg.hinges.absorber
    T = CREEP_F * build_model(cfg).T_aero  # N m, the spring at F = 0.5
    creep = a.c_max_Nms_per_rad * math.radians(a.stroke_deg) / ((a.exponent + 1.0) * T)
    vac = simulate(
        cfg.replace(**{"aero.enabled": False, "gravity.enabled": False}), F=CREEP_F, T_SR=1.0
    ).evaluation
    release = {"left": cfg.deployment.T_SL, "right": 1.0}
    after = {w: (None if t is None else t - release[w]) for w, t in vac.lock_time.items()}
    vacuum_ok = all(v is not None and v <= VACUUM_LOCK_MAX_S for v in after.values())
    latch = cfg.hinges.latch.stiffness_Nm_per_rad
    return {
        "creep_time_s": creep,
        "creep_ok": creep <= CREEP_MAX_S and a.stroke_deg <= 60.0,
        "vacuum_lock_after_release_s": after,
        "vacuum_ok": vacuum_ok,
        "latch_deg_at_18Nm": math.degrees(18.0 / latch),
        "latch_ok": latch >= LATCH_MIN_NM_PER_RAD,
        "admissible": creep <= CREEP_MAX_S
        and a.stroke_deg <= 60.0
        and vacuum_ok
        and latch >= LATCH_MIN_NM_PER_RAD,
    }


def guard_mc(cfg, out: Path, workers: int) -> dict:
    """Study 2's guard, part 1: the joint Monte Carlo at the design point (GUARD_MC_SAMPLES,
    seed GUARD_MC_SEED); ``mc_ok`` when its Wilson lower bound is at least GUARD_P_LOW."""
    from sim_core.robustness.analysis import mc_jobs, mc_summary
    from sim_core.robustness.runner import execute
    from sim_core.robustness.store import Store

    mc_store = Store(out / "guard_mc", cfg)
    mc = mc_jobs(cfg, *DESIGN, GUARD_MC_SAMPLES, True, GUARD_MC_SEED)
    execute(cfg, mc, mc_store, workers, None, label="guard: Monte Carlo")
    by_key = {r.run_key: r for r in mc_store.records()}
    s = mc_summary([by_key[j.run_key] for j in mc], math.nan, cfg)
    mc_store.db.close()
    return {
        "mc": {k: s[k] for k in ("samples", "p_success", "ci_low", "ci_high")},
        "mc_ok": s["ci_low"] >= GUARD_P_LOW,
    }


def guard_neighbours(cfg) -> dict:
    """The deadline part of the guards (study 2 part 2, study 3 part 1): at the design point and
    its eight neighbours, nominal runs: no failure, every wing locked GUARD_SLACK_S before the
    end; ``neighbours_ok`` when all nine hold."""
    from sim_core import simulate

    near = []
    for f, t in NEIGHBOURS:
        r = simulate(cfg, F=f, T_SR=t)
        e = r.evaluation
        slack = [r.t_end - lt if lt is not None else None for lt in e.lock_time.values()]
        ok = e.status != "failure" and all(x is not None and x >= GUARD_SLACK_S for x in slack)
        near.append({"F": f, "T_SR": t, "status": e.status, "slack_s": slack, "ok": ok})
    return {"neighbours": near, "neighbours_ok": all(n["ok"] for n in near)}


def guard_late_end(cfg, out: Path, workers: int) -> dict:
    """The run's-end part of the guards (study 2 part 3, study 3 part 2): the full grid at the
    paper's end and with the end at T_SR + GUARD_LATE_END_S, compared run by run; ``late_end_ok``
    when fewer than GUARD_STATUS_SHARE of the statuses change."""
    from sim_core.robustness.analysis import PAPER_CHOICE
    from sim_core.robustness.runner import execute, grid_jobs, parse_range, sensitivity_jobs, unique
    from sim_core.robustness.store import Store

    Fs, Ts = parse_range("0:1.5:21", "--F").tolist(), parse_range("0:2:21", "--t-sr").tolist()
    statuses = []
    for label, c in (
        ("grid", cfg),
        ("late_end", cfg.replace(**{"simulation.duration_after_last_release_s": GUARD_LATE_END_S})),
    ):
        st = Store(out / f"guard_{label}", c)
        jobs = unique(grid_jobs(c, Fs, Ts) + sensitivity_jobs(c, *PAPER_CHOICE))
        execute(c, jobs, st, workers, None, label=f"guard: {label}")
        recs = {r.run_key: r for r in st.records()}
        statuses.append(
            {
                (j.F, j.T_SR, j.dispersion, j.side): recs[j.run_key].status
                for j in grid_jobs(c, Fs, Ts)
            }
        )
        st.db.close()
    changed = sum(1 for k, v in statuses[0].items() if statuses[1][k] != v)
    share = changed / len(statuses[0])
    return {
        "late_end_changed": changed,
        "late_end_runs": len(statuses[0]),
        "late_end_share": share,
        "late_end_ok": share < GUARD_STATUS_SHARE,
    }


def guard(cfg, out: Path, workers: int) -> dict:
    """Study 2, section 5: the cliff guard's three parts with their numbers; ``passes`` when
    all three hold."""
    g = {
        **guard_mc(cfg, out, workers),
        **guard_neighbours(cfg),
        **guard_late_end(cfg, out, workers),
    }
    g["parts_passed"] = int(g["mc_ok"]) + int(g["neighbours_ok"]) + int(g["late_end_ok"])
    g["passes"] = g["mc_ok"] and g["neighbours_ok"] and g["late_end_ok"]
    return g


def admissibility_3(cfg) -> dict:
    """Study 3, section 3: with the air and gravity off, at F = 0.5 and T_SR = 1.0 s, both
    wings lock before the run's end; ``admissible`` when they do."""
    from sim_core import simulate

    vac = simulate(
        cfg.replace(**{"aero.enabled": False, "gravity.enabled": False}), F=VACUUM_F_3, T_SR=1.0
    )
    lock = vac.evaluation.lock_time
    return {
        "vacuum_lock_s": lock,
        "vacuum_end_s": vac.t_end,
        "admissible": all(t is not None and t <= vac.t_end for t in lock.values()),
    }


def guard_3(cfg, out: Path, workers: int) -> dict:
    """Study 3, section 5: the two direct guards with their numbers; ``passes`` when both hold."""
    g = {**guard_neighbours(cfg), **guard_late_end(cfg, out, workers)}
    g["parts_passed"] = int(g["neighbours_ok"]) + int(g["late_end_ok"])
    g["passes"] = g["neighbours_ok"] and g["late_end_ok"]
    return g


def family_config(family: str, parameters: dict):
    """A candidate of a study-3 family: the defaults, the study's and the family's a-priori
    choices, the candidate's values."""
    from sim_core import load_config

    return load_config(overrides={**A_PRIORI_3, **FAMILIES[family]["a_priori"], **parameters})


def default_preset(choices: dict) -> dict:
    """Study 3, section 6: which family's choice is the default, and why."""
    qualifies = {}
    for name, c in choices.items():
        status = (c or {}).get("design_status", {})
        s16 = bool(status) and all(v == "success" for v in status.values())
        qualifies[name] = {"S16": s16, "guards": bool(c and c.get("guard_passed")), "ok": False}
        qualifies[name]["ok"] = s16 and qualifies[name]["guards"]
    ok = [n for n in ("hardware", "paper") if qualifies.get(n, {}).get("ok")]
    if len(ok) == 2:
        name, rule = "hardware", "both qualify: the physically sound one"
    elif ok:
        name, rule = ok[0], "the only one whose design point succeeds and that passed the guards"
    else:
        name, rule = "hardware", "neither qualifies: hardware, failing what it fails"
    return {"preset": name, "rule": rule, "qualifies": qualifies}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", type=int, choices=(1, 2, 3), default=3)
    ap.add_argument("--family", choices=tuple(FAMILIES), help="study 3: one family (default: both)")
    ap.add_argument(
        "--measure",
        action="store_true",
        help="study 3: measure the choices (neighbours, the stroke's cost), after the search",
    )
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=None, help="stores (default runs/calibration[_2])")
    ap.add_argument("--budget-min", type=float, default=None, help="scoring budget, min")
    args = ap.parse_args()
    if args.study == 1:
        return study_1(args)
    if args.study == 2:
        return study_2(args)
    return study_3(args)


def _score_candidates(cands, a_priori, out, workers, budget_min, done, pre=None, spent_s=0.0):
    """Run and score each candidate (skipping those already in ``done``; ``pre(cfg)`` a filter
    applied before any run, its result kept), yielding the results so far after each one; stop
    at the budget, of which earlier invocations spent ``spent_s`` (s)."""
    from sim_core import load_config
    from sim_core.robustness.runner import execute
    from sim_core.robustness.store import Store

    t0 = time.monotonic()
    results = []
    for i, c in enumerate(cands):
        if i in done and ("score" in done[i] or not done[i].get("admissible", True)):
            results.append(done[i])
            continue
        cfg = load_config(overrides={**a_priori, **c})
        r = {"index": i, "parameters": c}
        if pre is not None:
            r.update(pre(cfg))
            if not r["admissible"]:
                results.append(r)
                print(f"candidate {i}: not admissible ({_why_not(r)})", flush=True)
                yield results
                continue
        if spent_s + time.monotonic() - t0 > budget_min * 60:
            print(f"budget of {budget_min:g} min reached at candidate {i}", flush=True)
            break
        store = Store(Path(out) / f"cand_{i:03d}", cfg)
        execute(cfg, jobs_for(cfg), store, workers, None, label=f"candidate {i}")
        r.update(score(cfg, store))
        store.db.close()
        results.append(r)
        print(
            f"candidate {i}: S01 {r['S01']} (n {r['n_min_total_design']:.2f}), S08 {r['S08']} "
            f"(F_min {r['F_min']}), {time.monotonic() - t0:.0f} s",
            flush=True,
        )
        yield results
    yield results


def _why_not(r: dict) -> str:
    if "creep_ok" not in r:  # study 3: the vacuum deployment alone
        return f"in vacuum at F 0.5 the locks are {r['vacuum_lock_s']} (end {r['vacuum_end_s']} s)"
    out = []
    if not r["creep_ok"]:
        out.append(f"creep time {r['creep_time_s']:.2f} s")
    if not r["vacuum_ok"]:
        out.append(f"vacuum locks {r['vacuum_lock_after_release_s']}")
    if not r["latch_ok"]:
        out.append(f"latch {r['latch_deg_at_18Nm']:.2f} deg")
    return ", ".join(out)


def study_1(args) -> int:
    path = ROOT / RESULTS
    done = (
        {c["index"]: c for c in json.loads(path.read_text()).get("candidates", [])}
        if path.exists()
        else {}
    )
    out = args.out or str(ROOT / "runs" / "calibration")
    t0 = time.monotonic()
    for results in _score_candidates(
        candidates(), A_PRIORI, out, args.workers, args.budget_min or 30.0, done
    ):
        _write(path, results, None, time.monotonic() - t0)
    wall = time.monotonic() - t0
    best = max(results, key=lambda r: (*r["score"], -r["index"]))
    _write(path, results, best, wall)
    print(f"winner: candidate {best['index']}: {json.dumps(best['parameters'])}")
    return 0


def study_2(args) -> int:
    """The second study; resumable, its two budgets (scoring, guard) counted over every
    invocation: the time spent is kept in the results file, an interrupted invocation's too."""
    path = ROOT / RESULTS_2
    prev = json.loads(path.read_text()) if path.exists() else {}
    done = {c["index"]: c for c in prev.get("candidates", [])}
    out = Path(args.out or ROOT / "runs" / "calibration_2")
    cands = candidates(PARAMETERS_2, SEED_2, N_CANDIDATES)
    state = {
        "candidates": prev.get("candidates", []),
        "guard": prev.get("guard", {}),
        "winner": None,
        "scoring_spent_s": prev.get("scoring_spent_s", 0.0),
        "guard_spent_s": prev.get("guard_spent_s", 0.0),
    }
    wall0 = prev.get("wall_s", 0.0)
    t0 = time.monotonic()
    spent0 = state["scoring_spent_s"]
    try:
        for results in _score_candidates(
            cands,
            A_PRIORI_2,
            out,
            args.workers,
            args.budget_min or 45.0,
            done,
            pre=admissibility,
            spent_s=spent0,
        ):
            state["candidates"] = results
            state["scoring_spent_s"] = spent0 + time.monotonic() - t0
            _write_2(path, state, wall0 + time.monotonic() - t0)
    finally:
        state["scoring_spent_s"] = spent0 + time.monotonic() - t0
        _write_2(path, state, wall0 + time.monotonic() - t0)
    ranked = sorted(
        (r for r in state["candidates"] if "score" in r),
        key=lambda r: (tuple(-x for x in r["score"]), r["index"]),
    )
    from sim_core import load_config

    tg = time.monotonic()
    g0 = state["guard_spent_s"]
    winner, fallback = None, None
    try:
        for rank, r in enumerate(ranked[:GUARD_TRIES]):
            key = str(r["index"])
            if key not in state["guard"]:
                if g0 + time.monotonic() - tg > GUARD_BUDGET_MIN * 60:
                    print(f"guard budget of {GUARD_BUDGET_MIN:g} min reached at rank {rank}")
                    break
                cfg = load_config(overrides={**A_PRIORI_2, **r["parameters"]})
                state["guard"][key] = guard(cfg, out / f"cand_{r['index']:03d}", args.workers)
                state["guard_spent_s"] = g0 + time.monotonic() - tg
                _write_2(path, state, wall0 + time.monotonic() - t0)
            g = state["guard"][key]
            print(
                f"guard, rank {rank} (candidate {key}): MC lower bound {g['mc']['ci_low']:.3f}, "
                f"neighbours {g['neighbours_ok']}, late end {g['late_end_share']:.3f}: "
                f"{'passes' if g['passes'] else 'fails'}",
                flush=True,
            )
            cand = (g["parts_passed"], g["mc"]["ci_low"], -rank)
            if fallback is None or cand > fallback[0]:
                fallback = (cand, r)
            if g["passes"]:
                winner = r
                break
    finally:
        state["guard_spent_s"] = g0 + time.monotonic() - tg
        _write_2(path, state, wall0 + time.monotonic() - t0)
    chosen = winner or (fallback[1] if fallback else None)
    state["winner"] = (
        None
        if chosen is None
        else {
            **chosen,
            "guard_passed": winner is not None,
            "rule": "first to pass the guard"
            if winner is not None
            else "no candidate passed: most guard parts, then MC bound",
        }
    )
    _write_2(path, state, wall0 + time.monotonic() - t0)
    print(f"winner: {json.dumps(state['winner'], default=str)[:400]}")
    return 0


def study_3(args) -> int:
    """The third study (docs/calibration_plan_3.md): each family scored, guarded and chosen in
    turn, then the default preset by section 6. Resumable; each family's two budgets counted over
    every invocation (the time spent is kept in the results file)."""
    path = ROOT / RESULTS_3
    prev = json.loads(path.read_text()) if path.exists() else {}
    state = {"families": prev.get("families", {}), "default": prev.get("default")}
    wall0 = prev.get("wall_s", 0.0)
    t0 = time.monotonic()

    def save() -> None:
        write_results(
            RESULTS_3,
            "tools/calibrate.py",
            {
                "plan": "docs/calibration_plan_3.md",
                "a_priori": A_PRIORI_3,
                "families_plan": {
                    n: {
                        "a_priori": f["a_priori"],
                        "parameters": [
                            {"key": k, "low": lo, "high": hi, "log": lg}
                            for k, lo, hi, lg in f["parameters"]
                        ],
                        "seed": f["seed"],
                        "candidates": f["candidates"],
                        "budget_min": f["budget_min"],
                    }
                    for n, f in FAMILIES.items()
                },
                "wall_s": wall0 + time.monotonic() - t0,
                **state,
            },
        )

    if args.measure:
        measure_3(state, args, save)
        save()
        return 0
    for name in [args.family] if args.family else list(FAMILIES):
        _study_3_family(name, state, args, save)
    fams = state["families"]
    if all(n in fams and fams[n].get("winner") for n in FAMILIES):
        state["default"] = default_preset({n: fams[n]["winner"] for n in FAMILIES})
    save()
    print(f"default: {json.dumps(state['default'], default=str)}")
    return 0


def _cli(args: list[str]) -> str:
    import subprocess

    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", *args], check=True, text=True, capture_output=True
    ).stdout


def _paper_check(overrides: dict, out: Path, workers: int) -> list[dict]:
    """The full grid of a configuration (the defaults and ``overrides``) into ``out`` and its
    paper check's statements."""
    from sim_core.config import dump_yaml

    sets = [a for k, v in overrides.items() for a in ("--set", f"{k}={_yaml_value(v, dump_yaml)}")]
    _cli(["grid", "--workers", str(workers), "--out", str(out), "--no-report", *sets])
    return json.loads(_cli(["grid", "paper-check", str(out), "--json"]))


def _yaml_value(v, dump_yaml) -> str:
    return dump_yaml(v).strip().removesuffix("...").strip() if isinstance(v, str) else repr(v)


def stroke_cost(cfg) -> dict:
    """What a family's choice costs physically at the design point (section 7): the overtravel
    after the arrival (the largest deployment angle beyond 180 deg), the static give of each
    wing in flight (its mean offset from 180 deg over the run's last second, deg) and the
    deflection the 18 N m limit moment would cause on the stop or latch (deg)."""
    import numpy as np

    from sim_core import layout as L
    from sim_core import simulate

    r = simulate(cfg)
    last = r.t >= r.t[-1] - 1.0
    out = {}
    for wing, col in (("right", L.Y_THETA_B), ("left", L.Y_THETA_C)):
        theta = np.degrees(r.y[:, col])
        out[wing] = {
            "overtravel_deg": float(theta.max() - 180.0),
            "static_give_deg": float(np.mean(theta[last]) - 180.0),
        }
    lock = cfg.hinges.lock.model
    k = (
        cfg.hinges.stop.stiffness_Nm_per_rad
        if lock == "linear_stop"
        else cfg.hinges.latch.stiffness_Nm_per_rad
    )
    out["deflection_at_18Nm_deg"] = math.degrees(18.0 / k)
    out["status"] = r.evaluation.status
    out["lock_slack_s"] = r.evaluation.lock_slack_s
    return out


def measure_3(state: dict, args, save) -> None:
    """Section 7 for each family's choice: the neighbours (each calibrated value at 0.9 and
    1.1 times itself, one at a time: the full grid, the paper check, the statements that change
    against the choice's own) and the stroke's physical cost. Resumable per variant."""
    root = Path(args.out or ROOT / "runs" / "calibration_3")
    for name, fam in FAMILIES.items():
        st = state["families"].get(name) or {}
        w = st.get("winner")
        if not w:
            continue
        meas = st.setdefault("measured", {})
        base = {**A_PRIORI_3, **fam["a_priori"], **w["parameters"]}
        if "stroke_cost" not in meas:
            meas["stroke_cost"] = stroke_cost(family_config(name, w["parameters"]))
            save()
        if "choice" not in meas:
            st_list = _paper_check(base, root / name / "measure_choice", args.workers)
            meas["choice"] = {"passed": [x["id"] for x in st_list if x["passed"]]}
            save()
        held = set(meas["choice"]["passed"])
        nb = meas.setdefault("neighbours", {})
        for key, *_ in fam["parameters"]:
            for factor in (0.9, 1.1):
                tag = f"{key}*{factor:g}"
                if tag in nb:
                    continue
                over = {**base, key: w["parameters"][key] * factor}
                d = root / name / f"measure_{key.split('.')[-2]}_{key.split('.')[-1]}_{factor:g}"
                st_list = _paper_check(over, d, args.workers)
                passed = {x["id"] for x in st_list if x["passed"]}
                nb[tag] = {
                    "value": over[key],
                    "passed": sorted(passed),
                    "changed": sorted(passed ^ held),
                }
                save()
                print(f"{name}: {tag}: {len(passed ^ held)} statements change", flush=True)


def _study_3_family(name: str, state: dict, args, save) -> None:
    fam = FAMILIES[name]
    st = state["families"].setdefault(
        name,
        {
            "candidates": [],
            "guard": {},
            "winner": None,
            "scoring_spent_s": 0.0,
            "guard_spent_s": 0.0,
        },
    )
    done = {c["index"]: c for c in st["candidates"]}
    out = Path(args.out or ROOT / "runs" / "calibration_3") / name
    cands = candidates(fam["parameters"], fam["seed"], fam["candidates"])
    a_priori = {**A_PRIORI_3, **fam["a_priori"]}
    t0 = time.monotonic()
    spent0 = st["scoring_spent_s"]
    try:
        for results in _score_candidates(
            cands,
            a_priori,
            out,
            args.workers,
            args.budget_min or fam["budget_min"],
            done,
            pre=admissibility_3,
            spent_s=spent0,
        ):
            st["candidates"] = results
            st["scoring_spent_s"] = spent0 + time.monotonic() - t0
            save()
    finally:
        st["scoring_spent_s"] = spent0 + time.monotonic() - t0
        save()
    ranked = sorted(
        (r for r in st["candidates"] if "score" in r),
        key=lambda r: (tuple(-x for x in r["score"]), r["index"]),
    )
    tg = time.monotonic()
    g0 = st["guard_spent_s"]
    winner, fallback = None, None
    try:
        for rank, r in enumerate(ranked[:GUARD_TRIES_3]):
            key = str(r["index"])
            if key not in st["guard"]:
                if g0 + time.monotonic() - tg > GUARD_BUDGET_MIN_3 * 60:
                    print(
                        f"{name}: guard budget of {GUARD_BUDGET_MIN_3:g} min reached at rank {rank}"
                    )
                    break
                cfg = family_config(name, r["parameters"])
                st["guard"][key] = guard_3(cfg, out / f"cand_{r['index']:03d}", args.workers)
                st["guard_spent_s"] = g0 + time.monotonic() - tg
                save()
            g = st["guard"][key]
            print(
                f"{name}: guard, rank {rank} (candidate {key}): neighbours {g['neighbours_ok']}, "
                f"late end {g['late_end_share']:.3f}: {'passes' if g['passes'] else 'fails'}",
                flush=True,
            )
            cand = (g["parts_passed"], -rank)
            if fallback is None or cand > fallback[0]:
                fallback = (cand, r)
            if g["passes"]:
                winner = r
                break
    finally:
        st["guard_spent_s"] = g0 + time.monotonic() - tg
        save()
    chosen = winner or (fallback[1] if fallback else None)
    st["winner"] = (
        None
        if chosen is None
        else {
            **chosen,
            "guard_passed": winner is not None,
            "rule": "first to pass the guards"
            if winner is not None
            else "no candidate passed: most guard parts, then rank",
        }
    )
    save()
    print(f"{name}: choice {json.dumps(st['winner'], default=str)[:400]}", flush=True)


def _write_2(path: Path, state: dict, wall: float) -> None:
    write_results(
        RESULTS_2,
        "tools/calibrate.py",
        {
            "plan": "docs/calibration_plan_2.md",
            "seed": SEED_2,
            "a_priori": A_PRIORI_2,
            "parameters": [
                {"key": k, "low": lo, "high": hi, "log": lg} for k, lo, hi, lg in PARAMETERS_2
            ],
            "wall_s": wall,
            **state,
        },
    )


def _write(path: Path, results: list, best: dict | None, wall: float) -> None:
    write_results(
        RESULTS,
        "tools/calibrate.py",
        {
            "plan": "docs/calibration_plan.md",
            "seed": SEED,
            "a_priori": A_PRIORI,
            "parameters": [
                {"key": k, "low": lo, "high": hi, "log": lg} for k, lo, hi, lg in PARAMETERS
            ],
            "wall_s": wall,
            "candidates": results,
            "winner": best,
        },
    )


if __name__ == "__main__":
    raise SystemExit(main())
