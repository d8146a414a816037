"""Robustness analysis: sigma arithmetic (by hand and against OpenTURNS), store, resume, Dask,
Monte Carlo and the report."""

import csv
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import loopback_dask_scheduler, require

from sim_core.cli import main
from sim_core.robustness.analysis import GridResult, band_text, mc_jobs, wilson_interval
from sim_core.robustness.report import recommend
from sim_core.robustness.sigma import (
    FAILURE,
    Outcome,
    PointSigma,
    analyse_point,
    normal_cdf,
    p_two_sided,
    sigma_level,
)
from sim_core.robustness.store import Store

NOM = Outcome("success", {"load_factor": 2.0, "hinge_moment": 4.0, "wing_bending": 10.0})


def ok(lf, hm, wb, status="success"):
    return Outcome(status, {"load_factor": lf, "hinge_moment": hm, "wing_bending": wb})


# ---- arithmetic by hand ------------------------------------------------------------------------
def test_sigma_level_eq2():
    assert sigma_level(3.0, 1.5) == 2.0
    assert sigma_level(3.0, 1.0, lsl=1.0, usl=4.0) == 1.0  # min(2, 1)
    assert sigma_level(-1.0, 0.5) == -2.0
    assert sigma_level(1.0, 0.0) == math.inf and sigma_level(-1.0, 0.0) == -math.inf


def test_point_sigma_by_hand():
    # dispersion a: sigma 1, step 2; load factor falls 0.5 per step -> de/dx = -0.25
    # dispersion b: sigma 3, step 1; hinge margin falls 0.4 per step -> sigma_e = 1.2
    p = analyse_point(
        NOM,
        {"a": (ok(1.5, 4.0, 10.0), None), "b": (ok(2.0, 3.6, 10.0), None)},
        {"a": 1.0, "b": 3.0},
        {"a": 2.0, "b": 1.0},
    )
    assert p.n["a"]["load_factor"] == pytest.approx(2.0 / 0.25)  # Eqs. (5), (2)
    assert p.n["a"]["hinge_moment"] == math.inf
    assert p.n["b"]["hinge_moment"] == pytest.approx(4.0 / 1.2)
    assert p.n_min == pytest.approx({"a": 8.0, "b": 4.0 / 1.2})  # Eq. (8)
    assert p.E_star == {"a": "load_factor", "b": "hinge_moment"}  # Eq. (9)
    assert p.n_min_total == pytest.approx(4.0 / 1.2)  # Eq. (10)
    assert (p.V_contributing, p.E_contributing) == ("b", "hinge_moment")  # Eqs. (11), (12)
    # combined: each evaluation's sigma is the root-sum-square of its per-dispersion sigmas
    assert p.n_combined == pytest.approx(4.0 / 1.2)
    assert p.overall_status == "success"


def test_combined_root_sum_square():
    p = analyse_point(
        NOM,
        {"a": (ok(1.0, 4.0, 10.0), None), "b": (ok(0.5, 4.0, 10.0), None)},
        {"a": 1.0, "b": 1.0},
        {"a": 1.0, "b": 1.0},
    )
    # sigma_lf = sqrt(1^2 + 1.5^2)
    assert p.n_combined == pytest.approx(2.0 / math.sqrt(1 + 1.5**2))
    assert p.n_combined < p.n_min_total


def test_central_difference():
    p = analyse_point(NOM, {"a": (ok(2.5, 4, 10), ok(1.0, 4, 10))}, {"a": 2.0}, {"a": 0.5})
    # (2.5 - 1.0) / (2 x 0.5) = 1.5 per unit; sigma_e = 3
    assert p.n["a"]["load_factor"] == pytest.approx(2.0 / 3.0)


def test_failed_runs_are_not_dropped():
    p = analyse_point(
        NOM,
        {"a": (ok(0, 0, 0, FAILURE), None), "b": (ok(1.9, 4, 10), None)},
        {"a": 2.0, "b": 1.0},
        {"a": 3.0, "b": 1.0},
    )
    assert p.n_min["a"] == pytest.approx(1.5)  # failure |step| / sigma away
    assert p.E_star["a"] == FAILURE and p.status["a"] == FAILURE
    assert p.n_min_total == pytest.approx(1.5) and p.V_contributing == "a"
    assert p.n_combined == pytest.approx(1.5)
    assert p.overall_status == FAILURE
    nom_fail = analyse_point(ok(1, 1, 1, FAILURE), {"a": (NOM, None)}, {"a": 1.0}, {"a": 1.0})
    assert nom_fail.n_min_total == -math.inf and nom_fail.n_combined == -math.inf


def test_danger_nominal_gives_negative_sigma():
    p = analyse_point(
        ok(-1.0, 4, 10, "danger"), {"a": (ok(-1.5, 4, 10), None)}, {"a": 1.0}, {"a": 1.0}
    )
    assert p.n_min["a"] == pytest.approx(-2.0)
    assert p.overall_status == "danger"
    assert p.danger_point


def test_danger_point_contributions_follow_the_largest_spread():
    """Hand-worked danger point: nominal hinge margin -2 N m (violated), load factor 1, bending 5.
    Per unit step the hinge margin changes by 0.5 (drop speed), 4 (gust), 1 (pitch), 0.1
    (height), all sigma 1: sigma_e = 0.5, 4, 1, 0.1 and Eq. (2) gives -4, -0.5, -2, -20. Eq. (10)'s
    minimum would pick height, the dispersion with the least effect. The danger rule picks the
    one that moves the violated margin most: gust, hinge moment, n_min_total = -2 / 4 = -0.5."""
    nominal = ok(1.0, -2.0, 5.0, "danger")
    plus = {
        "drop_speed": ok(1.0, -1.5, 5.0, "danger"),
        "gust": ok(1.0, 2.0, 5.0),
        "pitch": ok(1.0, -1.0, 5.0, "danger"),
        "height": ok(1.0, -1.9, 5.0, "danger"),
    }
    ones = dict.fromkeys(plus, 1.0)
    p = analyse_point(nominal, {d: (o, None) for d, o in plus.items()}, ones, ones)
    assert p.n["height"]["hinge_moment"] == pytest.approx(-20.0)  # Eq. (2), unchanged
    assert p.n_min["height"] == pytest.approx(-20.0)
    assert p.danger_point
    assert (p.V_contributing, p.E_contributing) == ("gust", "hinge_moment")
    assert p.n_min_total == pytest.approx(-0.5)
    assert normal_cdf(p.n_min_total) == pytest.approx(0.3085, abs=1e-4)  # the best chance
    # a safe point keeps Eq. (10): the smallest sigma level
    safe = analyse_point(
        ok(1.0, 2.0, 5.0),
        {d: (ok(1.0, 2.0 - 0.5 * k, 5.0), None) for k, d in enumerate(plus, start=1)},
        ones,
        ones,
    )
    assert not safe.danger_point and safe.V_contributing == "height"
    assert safe.n_min_total == pytest.approx(2.0 / 2.0)


def test_probabilities():
    assert normal_cdf(0.0) == 0.5
    assert p_two_sided(1.0) == pytest.approx(0.6827, abs=1e-4)  # Table 1
    assert p_two_sided(3.0) == pytest.approx(0.9973, abs=1e-4)
    assert p_two_sided(5.0) == pytest.approx(0.99999943, abs=1e-8)
    lo, hi = wilson_interval(90, 100)
    assert (lo, hi) == pytest.approx((0.8256, 0.9448), abs=1e-4)  # textbook Wilson values


# ---- against an independent implementation ------------------------------------------------------
def test_first_order_moments_match_openturns():
    ot = require("openturns")
    names = ["x0", "x1", "x2", "x3"]
    expr = "2 + 0.3*x0 - 0.05*x1^2 + sin(x2) + 0.001*x3*x0"
    f = ot.SymbolicFunction(names, [expr])
    mu = np.array([1.0, 2.0, 0.3, 10.0])
    sd = np.array([0.2, 0.5, 0.1, 2.0])

    def e(x):
        return f(x)[0]

    h = 1e-5
    base = e(mu)
    perturbed, minus = {}, {}
    for i, n in enumerate(names):
        xp, xm = mu.copy(), mu.copy()
        xp[i] += h
        xm[i] -= h
        perturbed[n] = ok(e(xp), 5.0, 5.0)
        minus[n] = ok(e(xm), 5.0, 5.0)
    p = analyse_point(
        ok(base, 5.0, 5.0),
        {n: (perturbed[n], minus[n]) for n in names},
        dict(zip(names, sd, strict=True)),
        dict.fromkeys(names, h),
    )
    dist = ot.Normal(ot.Point(mu), ot.Point(sd), ot.CorrelationMatrix(4))
    tay = ot.TaylorExpansionMoments(ot.CompositeRandomVector(f, ot.RandomVector(dist)))
    mean_ot = tay.getMeanFirstOrder()[0]
    sd_ot = math.sqrt(tay.getCovariance()[0, 0])
    assert base == pytest.approx(mean_ot)  # Eq. (4)
    assert p.n_combined == pytest.approx(mean_ot / sd_ot, rel=1e-6)
    for i, n in enumerate(names):  # each dispersion alone (Eq. 5)
        d1 = ot.Normal(
            ot.Point(mu), ot.Point(np.where(np.arange(4) == i, sd, 1e-12)), ot.CorrelationMatrix(4)
        )
        t1 = ot.TaylorExpansionMoments(ot.CompositeRandomVector(f, ot.RandomVector(d1)))
        assert p.n[n]["load_factor"] == pytest.approx(
            mean_ot / math.sqrt(t1.getCovariance()[0, 0]), rel=1e-5
        )


# ---- grids, store, resume -----------------------------------------------------------------------
SMALL = ["--F", "0.7,0.9", "--t-sr", "0.9,1.0"]


def _rows(d):
    db = sqlite3.connect(os.path.join(d, "results.sqlite"))
    rows = db.execute(
        "SELECT run_key, status, m_load_factor, m_hinge_moment, m_wing_bending, "
        "lock_right, lock_left FROM runs ORDER BY run_key"
    ).fetchall()
    db.close()
    return rows


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory):
    d = tmp_path_factory.mktemp("grid")
    assert main(["grid", *SMALL, "--workers", "1", "--out", str(d)]) == 0
    return d


def test_grid_report_files(small_grid, capsys):
    d = small_grid
    rows = list(csv.DictReader(open(d / "design_points.csv")))
    assert len(rows) == 4  # (0.7, 1.0) is a node here: no added row
    assert all(r["on_grid"] == "True" for r in rows)
    for col in (
        "F",
        "T_SR",
        "status",
        "n_min_total",
        "V_contributing",
        "E_contributing",
        "n_combined",
        "n_min_drop_speed",
        "n_min_gust",
        "n_min_pitch",
        "n_min_height",
    ):
        assert col in rows[0]
    for png in (
        "sigma_drop_speed",
        "sigma_gust",
        "sigma_pitch",
        "sigma_height",
        "n_min_total",
        "V_contributing",
        "E_contributing",
        "n_combined",
    ):
        assert (d / f"{png}.png").stat().st_size > 10_000
    text = (d / "report.md").read_text()
    assert "## Recommended design point" in text and "F = 0.7, T_SR = 1.0 s" in text
    assert len(_rows(d)) == 4 * 5  # nominal + 4 forward differences per point (paper point inside)
    # report again from the store alone
    assert main(["grid", "report", str(d)]) == 0
    assert "recommended" in capsys.readouterr().out
    # a target met nowhere: nothing is recommended, and the report says so (it once named the
    # best neighbourhood's point as the recommendation, though its nominal run failed)
    capsys.readouterr()
    assert main(["grid", "rescore", str(d), "--set", "robustness.sigma_target=1000"]) == 0
    out = capsys.readouterr().out
    assert "none recommended" in out and "recommended (sigma target" not in out
    (md,) = (d / "rescored").glob("*/report.md")
    assert "No design point meets the target: none is recommended." in md.read_text()


def test_design_point_row_off_the_grid(tmp_path):
    """A grid whose nodes miss (0.7, 1.0) still has the paper's design point as a row, marked
    off the grid, in (F, T_SR) order; a grid node at it is not repeated."""
    assert (
        main(["grid", "--F", "0.6,0.8", "--t-sr", "1.0", "--workers", "1", "--out", str(tmp_path)])
        == 0
    )
    rows = list(csv.DictReader(open(tmp_path / "design_points.csv")))
    assert [(float(r["F"]), float(r["T_SR"]), r["on_grid"]) for r in rows] == [
        (0.6, 1.0, "True"),
        (0.7, 1.0, "False"),
        (0.8, 1.0, "True"),
    ]
    assert rows[1]["n_min_total"] not in ("", "nan")


def test_rescore_changes_the_evaluation_not_the_runs(small_grid, capsys):
    """Another load-factor definition and another limit re-score the stored runs from their
    extrema: the margins equal those of a simulation evaluated that way; nothing is simulated."""
    from sim_core import load_config, simulate

    before = _rows(small_grid)
    sets = ["--set", "evaluation.load_factor=accelerometer", "--set", "limits.load_factor_max=4"]
    assert main(["grid", "rescore", str(small_grid), *sets]) == 0
    out = capsys.readouterr().out
    assert "rescored" in out
    assert _rows(small_grid) == before  # the store is untouched
    d = small_grid / "rescored" / "evaluation.load_factor=accelerometer,limits.load_factor_max=4"
    rows = {
        (float(r["F"]), float(r["T_SR"])): r for r in csv.DictReader(open(d / "design_points.csv"))
    }
    assert len(rows) == 4 and (d / "report.md").exists() and (d / "paper_check.json").exists()
    # the nominal run at (0.7, 1.0), simulated with the new evaluation, has the rescored margins
    cfg = load_config(
        overrides={"evaluation.load_factor": "accelerometer", "limits.load_factor_max": 4.0}
    )
    ev = simulate(cfg, 0.7, 1.0).evaluation
    from sim_core.robustness.analysis import outcome
    from sim_core.robustness.store import Store

    store = Store.open_existing(
        small_grid, {"evaluation.load_factor": "accelerometer", "limits.load_factor_max": 4.0}
    )
    rec = next(r for r in store.records("sens") if r.run_key == "sens|F=0.7|T_SR=1|nominal|0")
    o = outcome(rec, store.cfg)
    for k, v in ev.margins.items():
        assert o.margins[k] == pytest.approx(v, abs=1e-12), k
    assert o.status == ev.status
    # a simulation input cannot be re-scored
    assert main(["grid", "rescore", str(small_grid), "--set", "gust.speed_mps=20"]) == 2
    assert "changes the simulations" in capsys.readouterr().err


def test_paper_check_on_the_store(small_grid, capsys):
    assert main(["grid", "paper-check", str(small_grid), "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert [s["id"] for s in st] == [f"S{k:02d}" for k in range(1, 17)]
    assert all(set(s) == {"id", "paper", "checked", "threshold", "measured", "passed"} for s in st)
    assert (small_grid / "paper_check.png").stat().st_size > 10_000


def test_rerun_computes_nothing(small_grid, capsys):
    assert main(["grid", *SMALL, "--workers", "1", "--out", str(small_grid), "--no-report"]) == 0
    assert "all 20 runs already in" in capsys.readouterr().err


def test_changed_config_is_not_mixed(small_grid, capsys):
    before = _rows(small_grid)
    rc = main(["grid", *SMALL, "--set", "gust.speed_mps=25", "--out", str(small_grid)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "different configuration" in err and "gust.speed_mps" in err
    assert _rows(small_grid) == before


def _grid_cmd(out, workers=1):
    return [
        sys.executable,
        "-m",
        "sim_core.cli",
        "grid",
        "--F",
        "0.6,0.7,0.8",
        "--t-sr",
        "0.5:1.4:10",
        "--workers",
        str(workers),
        "--out",
        str(out),
        "--no-report",
        "--set",
        "integrator.rtol=1e-8",
        "--set",
        "integrator.atol=1e-8",
    ]


def _wait_for_rows(db_path, n_min, proc, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if db_path.exists():
            try:
                db = sqlite3.connect(db_path)
                n = db.execute("SELECT count(*) FROM runs").fetchone()[0]
                db.close()
                if n >= n_min:
                    return
            except sqlite3.OperationalError:
                pass
        time.sleep(0.02)


def test_resume_after_kill_loses_and_recomputes_nothing(tmp_path):
    d = tmp_path / "killed"
    proc = subprocess.Popen(_grid_cmd(d), stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    _wait_for_rows(d / "results.sqlite", 10, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    stored = len(_rows(d))
    total = 3 * 10 * 5
    assert 10 <= stored < total, "the run finished before it could be killed"
    out = subprocess.run(_grid_cmd(d), capture_output=True, text=True, check=True, timeout=300)
    assert f"computing {total - stored} of {total} runs ({stored} already in" in out.stderr
    # the resumed store equals an uninterrupted one, run for run
    fresh = tmp_path / "fresh"
    subprocess.run(_grid_cmd(fresh), check=True, capture_output=True, timeout=300)
    assert _rows(d) == _rows(fresh)


def test_ctrl_c_keeps_finished_runs(tmp_path):
    d = tmp_path / "int"
    proc = subprocess.Popen(
        _grid_cmd(d, workers=2), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    _wait_for_rows(d / "results.sqlite", 5, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err
    assert len(_rows(d)) >= 5


def _tree(pid: int) -> list[int]:
    """The pids of every descendant of ``pid`` (from /proc: each process's parent pid)."""
    parents = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    parents[int(d)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        kids = [p for p, pp in parents.items() if pp == parent]
        out += kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    """The process exists and has not exited (a zombie, dead but not yet reaped, is not alive)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGKILL"])
def test_a_signal_stops_the_workers_and_keeps_the_finished_runs(sig, tmp_path):
    d = tmp_path / "sig"
    signum = getattr(signal, sig)
    proc = subprocess.Popen(
        _grid_cmd(d, workers=2), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    _wait_for_rows(d / "results.sqlite", 5, proc)
    workers = _tree(proc.pid)
    assert len(workers) >= 2, "the pool's two workers run"
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    if sig == "SIGKILL":
        assert proc.returncode == -signum
    else:  # handled like Ctrl-C
        assert proc.returncode == 128 + signum, err
        assert f"mars-deploy: interrupted ({sig})" in err
        assert "run the same command again to resume" in err
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.05)
    assert [p for p in workers if _alive(p)] == []
    stored = len(_rows(d))
    total = 3 * 10 * 5
    assert 5 <= stored < total, "the run finished before the signal"
    again = subprocess.Popen(
        _grid_cmd(d, workers=2), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    line = again.stderr.readline()
    again.send_signal(signal.SIGTERM)  # resumed as it should: no need to finish it
    again.communicate(timeout=60)
    assert f"computing {total - stored} of {total} runs ({stored} already in" in line


def test_dask_gives_the_same_store_as_local(tmp_path, small_grid):
    d = tmp_path / "dask"
    with loopback_dask_scheduler() as address:
        argv = ["grid", *SMALL, "--scheduler", address, "--out", str(d), "--no-report"]
        assert main(argv) == 0
    assert _rows(d) == _rows(small_grid)


def test_unreachable_scheduler_is_bad_input(tmp_path, capsys):
    rc = main(["grid", *SMALL, "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "--scheduler" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["grid", "--F", "1:2", "--out", "{d}"], "--F must be"),
        (["grid", "--t-sr=-1,1", "--out", "{d}"], "--t-sr values"),
        (["grid", "--workers", "0", "--out", "{d}"], "--workers"),
        (["grid", "report", "{d}"], "no results store"),
        (["montecarlo", "--samples", "0", "--out", "{d}"], "--samples"),
        (["grid", "--set", "dispersions.gust.sigma=0", "--out", "{d}"], "dispersions.gust.sigma"),
        (
            ["grid", "--set", "dispersions.gust.key=gust.nothing", "--out", "{d}"],
            "dispersions.gust.key",
        ),
    ],
)
def test_bad_robustness_input(args, needle, tmp_path, capsys):
    d = tmp_path / "none"
    assert main([a.replace("{d}", str(d)) for a in args]) == 2
    assert needle in capsys.readouterr().err
    assert not (d / "results.sqlite").exists()


def test_store_schema(small_grid, cfg):
    s = Store(small_grid, cfg)
    meta = s.meta()
    assert {"schema_version", "config_hash", "config", "config_full", "grid"} <= set(meta)
    recs = s.records("sens")
    assert {r.dispersion for r in recs} == {"nominal", "drop_speed", "gust", "pitch", "height"}
    assert all(r.inputs["initial.height_m"] in (8000.0, 8000.0 + cfg.step("height")) for r in recs)
    s.close()


# ---- Monte Carlo ------------------------------------------------------------------------------
def test_montecarlo_reproducible_with_seed(tmp_path, capsys, cfg):
    outs = []
    for k in range(2):
        assert (
            main(
                [
                    "montecarlo",
                    "--samples",
                    "12",
                    "--joint",
                    "--seed",
                    "5",
                    "--json",
                    "--workers",
                    "1",
                    "--out",
                    str(tmp_path / f"mc{k}"),
                ]
            )
            == 0
        )
        outs.append(json.loads(capsys.readouterr().out))
    for key in ("samples", "p_success", "ci_low", "ci_high", "p_sigma"):
        assert key in outs[0]
    assert outs[0]["samples"] == 12
    assert {k: v for k, v in outs[0].items() if k != "store"} == {
        k: v for k, v in outs[1].items() if k != "store"
    }
    assert _rows(tmp_path / "mc0") == _rows(tmp_path / "mc1")
    # the draws: same seed same inputs, other seed other inputs, larger N extends smaller N
    a = mc_jobs(cfg, 0.7, 1.0, 12, True, 5)
    b = mc_jobs(cfg, 0.7, 1.0, 20, True, 5)
    c = mc_jobs(cfg, 0.7, 1.0, 12, True, 6)
    assert [j.inputs for j in a] == [j.inputs for j in b[:12]]
    assert [j.inputs for j in a] != [j.inputs for j in c]
    speeds = np.array(
        [j.inputs["initial.speed_mps"] for j in mc_jobs(cfg, 0.7, 1.0, 4000, True, 1)]
    )
    assert speeds.mean() == pytest.approx(65.0, abs=0.4) and speeds.std() == pytest.approx(
        6.5, rel=0.05
    )


def test_montecarlo_one_at_a_time(tmp_path, capsys):
    assert (
        main(["montecarlo", "--samples", "6", "--json", "--workers", "1", "--out", str(tmp_path)])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "one-at-a-time"
    assert set(out["per_dispersion"]) == {"drop_speed", "gust", "pitch", "height"}
    assert out["p_success"] == min(v["p_success"] for v in out["per_dispersion"].values())
    assert 0 <= out["ci_low"] <= out["p_success"] <= out["ci_high"] <= 1


# ---- recommendation rule -------------------------------------------------------------------------
def test_recommend_lowest_F_with_safe_neighbourhood():
    F = np.array([0.1, 0.2, 0.3, 0.4])
    T = np.array([0.0, 0.5, 1.0])
    n = {  # n_min_total; the point (0.2, 0.5) is high but has a weak neighbour
        0.1: [1, 1, 1],
        0.2: [9, 9, 2],
        0.3: [9, 9, 9],
        0.4: [9, 9, 9],
    }
    pts = {}
    for f in F:
        for j, t in enumerate(T):
            p = PointSigma()
            p.n_min_total = float(n[float(f)][j])
            pts[(float(f), float(t))] = p
    grid = GridResult(F, T, pts, [])
    rec = recommend(grid, 5.0)
    assert rec["meets_target"] and (rec["F"], rec["T_SR"]) == (0.3, 0.0)
    none = recommend(grid, 50.0)
    assert not none["meets_target"]


def _hand_grid():
    """A grid built by hand so that every statement of docs/paper_check.md holds."""
    from sim_core.robustness.sigma import SUCCESS

    Fs = np.round(np.arange(21) * 0.075, 3)
    Ts = np.round(np.arange(21) * 0.1, 3)
    pts = {}
    for f in Fs:
        for t in Ts:
            in11 = f < 0.8 and 0.4 <= t <= 1.3 + 1e-9
            in6 = f < 0.8 and 0.2 <= t <= 1.2 + 1e-9
            p = PointSigma()
            p.status = dict.fromkeys(("drop_speed", "gust", "pitch", "height"), SUCCESS)
            if f <= 0.375:  # the low-torque designs fail under pitch: F_min = 0.45
                p.status["pitch"] = FAILURE
            p.overall_status = FAILURE if f <= 0.375 else SUCCESS
            p.n = {
                "drop_speed": {"load_factor": 8.0, "hinge_moment": 9.0, "wing_bending": 12.0},
                "gust": {
                    "load_factor": 7.0,
                    "hinge_moment": 4.0 if in6 else 3.0,
                    "wing_bending": 12.0,
                },
                "pitch": {"load_factor": 2.0, "hinge_moment": 9.0, "wing_bending": 12.0},
                "height": {"load_factor": 20.0, "hinge_moment": 20.0, "wing_bending": 20.0},
            }
            p.n_min = {d: min(v.values()) for d, v in p.n.items()}
            p.E_star = {d: min(v, key=v.__getitem__) for d, v in p.n.items()}
            p.n_min_total = 10.0 - 5.0 * f + (3.0 if in11 else 0.0)
            k = int(round(t * 10))
            if in11:
                p.V_contributing, p.E_contributing = (
                    ("pitch", "load_factor") if k % 2 else ("gust", "hinge_moment")
                )
            elif k % 7 == 0:
                p.V_contributing, p.E_contributing = "drop_speed", "wing_bending"
            else:
                p.V_contributing, p.E_contributing = (
                    ("gust", "hinge_moment") if k % 3 else ("pitch", "load_factor")
                )
            pts[(float(f), float(t))] = p
    design = PointSigma()
    design.status = dict.fromkeys(("drop_speed", "gust", "pitch", "height"), SUCCESS)
    design.n_min_total = 6.0
    return GridResult(Fs, Ts, pts, ["drop_speed", "gust", "pitch", "height"]), design


def test_paper_check_statements_on_a_hand_made_grid():
    from sim_core.robustness.paper_check import f_min_under_pitch, paper_check

    grid, design = _hand_grid()
    st = {s.id: s for s in paper_check(grid, design)}
    assert [k for k, s in st.items() if not s.passed] == []
    assert f_min_under_pitch(grid) == pytest.approx(0.45)
    # each statement fails when its finding is broken
    design.n_min_total = 4.9
    assert not paper_check(grid, design)[0].passed  # S01
    for t in grid.T_SR:  # pitch failures up to F = 0.75: F_min 0.825, outside 0.35-0.65
        for f in grid.F[grid.F <= 0.75]:
            grid.points[(float(f), float(t))].status["pitch"] = FAILURE
    st = {s.id: s for s in paper_check(grid, design)}
    assert not st["S08"].passed and st["S08"].measured == "0.825"
    grid, design = _hand_grid()
    for p in grid.points.values():  # the gust no longer limits the hinge moment
        p.n["gust"]["hinge_moment"] = 30.0
        p.E_star["gust"] = "load_factor"
    st = {s.id: s for s in paper_check(grid, design)}
    assert not st["S04"].passed and not st["S05"].passed and st["S03"].passed


# ---- failure causes and lock slack ----------------------------------------------------------------
CAUSE_GRID = ["--F", "0.05,0.1,0.15", "--t-sr", "0,1,2"]
SCHEMA_1_COLUMNS = (  # the runs table before the causes were recorded
    "run_key, kind, F, T_SR, dispersion, side, seed, inputs, status, failure_reason, "
    "m_load_factor, m_hinge_moment, m_wing_bending, lock_right, lock_left, extrema, wall_time, "
    "finished_at"
)


@pytest.fixture(scope="module")
def cause_grid(tmp_path_factory):
    """A grid whose nominal runs succeed (F 0.1, T_SR 1 s), fail still moving (F 0.15, T_SR 2 s:
    the right wing 1.6 s from its lock at the end), held by the air (F 0.05) and by contact
    (T_SR 0)."""
    d = tmp_path_factory.mktemp("causes")
    assert main(["grid", *CAUSE_GRID, "--workers", "2", "--out", str(d)]) == 0
    return d


def _stored(d, where="1"):
    db = sqlite3.connect(os.path.join(d, "results.sqlite"))
    db.row_factory = sqlite3.Row
    rows = {r["run_key"]: dict(r) for r in db.execute(f"SELECT * FROM runs WHERE {where}")}
    db.close()
    return rows


def _nominal_key(F, T_SR):
    from sim_core.robustness.runner import fmt

    return f"sens|F={fmt(F)}|T_SR={fmt(T_SR)}|nominal|0"


def test_store_round_trip_of_cause_and_slack(tmp_path, cfg):
    from sim_core.robustness.runner import sensitivity_jobs
    from sim_core.robustness.store import RunRecord

    j = sensitivity_jobs(cfg, 0.3, 1.0)[0]
    ends = {"right": {"theta_deg": 170.6, "rate_deg_s": 54.6, "released": True}}
    recs = [
        RunRecord(
            *(j.run_key, j.kind, j.F, j.T_SR, j.dispersion, j.side, j.seed, j.inputs),
            *("failure", "right wing not locked at t = 3 s"),
            {"load_factor": 1.6, "hinge_moment": 12.1, "wing_bending": 14.3},
            {"right": None, "left": 2.87},
            {},
            0.02,
            failure_cause="still moving at the end",
            lock_slack_s=None,
            wing_end=ends,
        ),
        RunRecord(
            *("k2", "sens", 0.7, 1.0, "nominal", 0, None, {}, "success", None),
            {"load_factor": 1.6, "hinge_moment": 11.5, "wing_bending": 12.9},
            {"right": 2.793, "left": 2.405},
            {},
            0.02,
            lock_slack_s=0.207,
        ),
    ]
    s = Store(tmp_path, cfg)
    s.add(recs)
    back = {r.run_key: r for r in s.records()}
    s.close()
    assert back[j.run_key] == recs[0] and back["k2"] == recs[1]
    assert back["k2"].failure_cause is None and back["k2"].wing_end == {}


def test_grid_records_causes_and_slack(cause_grid, cfg):
    from sim_core import simulate

    nominal = _stored(cause_grid, "dispersion = 'nominal'")
    causes = {(r["F"], r["T_SR"]): r["failure_cause"] for r in nominal.values()}
    assert causes[(0.15, 2.0)] == "still moving at the end"
    assert causes[(0.05, 2.0)] == "held by the air"
    assert causes[(0.1, 0.0)] == "tips in contact"
    assert causes[(0.1, 1.0)] is None
    # the stored record is the simulation's
    ev = simulate(cfg, 0.1, 1.0).evaluation
    r = nominal[_nominal_key(0.1, 1.0)]
    assert r["lock_slack_s"] == pytest.approx(ev.lock_slack_s) and r["status"] == "success"
    assert json.loads(r["wing_end"]) == json.loads(json.dumps(ev.wing_end))
    assert nominal[_nominal_key(0.15, 2.0)]["lock_slack_s"] is None


def test_design_points_csv_has_the_causes_and_slack(cause_grid):
    rows = list(csv.DictReader(open(cause_grid / "design_points.csv")))
    stored = _stored(cause_grid)
    assert len(rows) == 10  # the grid's 9 points and the design point (0.7, 1.0 s) off it
    for row in rows:
        F, T = float(row["F"]), float(row["T_SR"])
        nom = stored[_nominal_key(F, T)]
        assert row["failure_cause"] == (nom["failure_cause"] or "")
        slack = nom["lock_slack_s"]
        assert (
            math.isnan(float(row["lock_slack_s"]))
            if slack is None
            else float(row["lock_slack_s"]) == pytest.approx(slack)
        )
        point = [r for r in stored.values() if (r["F"], r["T_SR"]) == (F, T)]
        slacks = [r["lock_slack_s"] for r in point if r["lock_slack_s"] is not None]
        if slacks:
            assert float(row["lock_slack_min_s"]) == pytest.approx(min(slacks))
        for d in ("drop_speed", "gust", "pitch", "height"):
            (pert,) = [r for r in point if r["dispersion"] == d]
            assert row[f"cause_{d}"] == (pert["failure_cause"] or "")
    still = next(r for r in rows if (r["F"], r["T_SR"]) == ("0.15", "2.0"))
    assert still["failure_cause"] == "still moving at the end"


def test_report_counts_failures_per_cause(cause_grid):
    text = (cause_grid / "report.md").read_text()
    assert "## Failure causes" in text
    table = dict(
        (cells[0], (int(cells[1]), int(cells[2])))
        for line in text.split("## Failure causes")[1].splitlines()
        if line.startswith("| ") and not line.startswith("| cause")
        for cells in [[c.strip() for c in line.strip("|").split("|")]]
    )
    stored = _stored(cause_grid, "status = 'failure' AND F IN (0.05, 0.1, 0.15)")
    expected = {}
    for r in stored.values():
        col = 0 if r["dispersion"] == "nominal" else 1
        counts = expected.setdefault(r["failure_cause"], [0, 0])
        counts[col] += 1
    assert {k: v for k, v in table.items() if k != "all failures"} == {
        k: tuple(v) for k, v in expected.items()
    }
    assert table["all failures"] == tuple(np.sum(list(expected.values()), axis=0))
    assert {"still moving at the end", "held by the air", "tips in contact"} <= set(table)


def test_cause_and_slack_maps_show_the_store(cause_grid):
    from sim_core.robustness.analysis import analyse_grid
    from sim_core.robustness.figures import (
        CAUSE_CATEGORIES,
        SLACK_RANGE_S,
        failure_cause_figure,
        lock_slack_figure,
    )

    for png in ("failure_cause", "lock_slack"):
        assert (cause_grid / f"{png}.png").stat().st_size > 10_000
    store = Store.open_existing(cause_grid)
    grid = analyse_grid(store.cfg, store.records("sens"), [0.05, 0.1, 0.15], [0.0, 1.0, 2.0])
    store.close()
    stored = _stored(cause_grid, "dispersion = 'nominal'")
    Fs, Ts = [0.05, 0.1, 0.15], [0.0, 1.0, 2.0]
    # the pcolormesh arrays are (T_SR, F) in row-major order
    want_cause = [
        CAUSE_CATEGORIES.index(stored[_nominal_key(f, t)]["failure_cause"] or "no failure")
        for t in Ts
        for f in Fs
    ]
    fig = failure_cause_figure(grid)
    assert fig.axes[1].collections[0].get_array().ravel().tolist() == want_cause
    want_status = [
        ("success", "danger", "failure").index(stored[_nominal_key(f, t)]["status"])
        for t in Ts
        for f in Fs
    ]
    assert fig.axes[0].collections[0].get_array().ravel().tolist() == want_status
    fig = lock_slack_figure(grid)
    shown = fig.axes[0].collections[0].get_array()
    for k, (t, f) in enumerate((t, f) for t in Ts for f in Fs):
        slack = stored[_nominal_key(f, t)]["lock_slack_s"]
        if slack is None:
            assert shown.mask.ravel()[k]
        else:
            assert shown.ravel()[k] == pytest.approx(np.clip(slack, *SLACK_RANGE_S))
    assert int((~shown.mask).sum()) == sum(
        stored[_nominal_key(f, t)]["lock_slack_s"] is not None for f in Fs for t in Ts
    )


def test_rescore_classifies_the_causes_again(cause_grid, capsys):
    """The cause rule is evaluation-only: another horizon re-classifies the stored end states."""
    before = _rows(cause_grid)
    over = "evaluation.failure_cause.lock_horizon_s=0.05"
    assert main(["grid", "rescore", str(cause_grid), "--set", over]) == 0
    capsys.readouterr()
    assert _rows(cause_grid) == before
    rows = {
        (r["F"], r["T_SR"]): r
        for r in csv.DictReader(open(cause_grid / "rescored" / over / "design_points.csv"))
    }
    assert rows[("0.15", "2.0")]["failure_cause"] == "held by the air"  # 1.6 s > 0.05 s
    assert rows[("0.1", "0.0")]["failure_cause"] == "tips in contact"  # an event stays


def _make_schema_1(d):
    """Turn a store into one made before the causes were recorded: schema 1's runs table,
    config_full without evaluation.failure_cause, another model's hash."""
    db = sqlite3.connect(os.path.join(d, "results.sqlite"))
    with db:
        db.execute(f"CREATE TABLE old AS SELECT {SCHEMA_1_COLUMNS} FROM runs")
        db.execute("DROP TABLE runs")
        db.execute("ALTER TABLE old RENAME TO runs")
        full = json.loads(
            db.execute("SELECT value FROM meta WHERE key='config_full'").fetchone()[0]
        )
        del full["evaluation"]["failure_cause"]
        for key, value in (
            ("config_full", json.dumps(full)),
            ("schema_version", "1"),
            ("config_hash", "0123456789abcdef0123"),
        ):
            db.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
    db.close()


def test_an_old_store_opens_and_reports_causes_as_unknown(cause_grid, tmp_path, capsys):
    import shutil

    d = tmp_path / "old"
    shutil.copytree(cause_grid, d, ignore=shutil.ignore_patterns("*.png", "rescored"))
    _make_schema_1(d)
    before = _rows(d)
    assert main(["grid", "report", str(d)]) == 0
    assert "made by another version of the model's code" in capsys.readouterr().err
    rows = list(csv.DictReader(open(d / "design_points.csv")))
    failed = {
        (r["F"], r["T_SR"])
        for r in _stored(d, "dispersion = 'nominal' AND status = 'failure'").values()
    }
    assert len(failed) >= 3
    for r in rows:
        known = "unknown" if (float(r["F"]), float(r["T_SR"])) in failed else ""
        assert r["failure_cause"] == known
    assert all(math.isnan(float(r["lock_slack_s"])) for r in rows)
    assert "| unknown |" in (d / "report.md").read_text()
    assert (d / "failure_cause.png").exists() and (d / "lock_slack.png").exists()
    # the columns were added, empty, and nothing else changed
    assert _rows(d) == before
    db = sqlite3.connect(d / "results.sqlite")
    cols = {r[1] for r in db.execute("PRAGMA table_info(runs)")}
    assert {"failure_cause", "lock_slack_s", "wing_end"} <= cols
    assert (
        db.execute("SELECT count(*) FROM runs WHERE failure_cause IS NOT NULL").fetchone()[0] == 0
    )
    assert db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == "2"
    db.close()
    # adding runs to it is still refused: it holds another model's results
    assert main(["grid", *CAUSE_GRID, "--workers", "1", "--out", str(d), "--no-report"]) == 2
    assert "different configuration" in capsys.readouterr().err


def test_montecarlo_counts_failures_per_cause(tmp_path, capsys):
    args = ["montecarlo", "--F", "0.3", "--samples", "4", "--workers", "1", "--out", str(tmp_path)]
    assert main([*args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    stored = _stored(tmp_path, "kind = 'mc'")
    for name, summary in out["per_dispersion"].items():
        mine = [r for r in stored.values() if r["dispersion"] == name]
        causes = summary["failure_causes"]
        assert sum(causes.values()) == summary["status_counts"]["failure"]
        for cause, n in causes.items():
            assert n == sum(r["failure_cause"] == cause for r in mine), (name, cause)
    assert sum(sum(s["failure_causes"].values()) for s in out["per_dispersion"].values()) > 0
    assert main(args) == 0
    line = capsys.readouterr().out
    worst = out["per_dispersion"][out["dispersion"]]
    # each cause with the band of the input it comes from (analysis.failure_bands)
    bands = {c: band_text(worst["failure_bands"], c) for c in worst["failure_causes"]}
    assert any(bands.values())  # a cause's samples have a band
    said = ", ".join(
        f"{n} {c}" + (f" ({bands[c]})" if bands[c] else "")
        for c, n in worst["failure_causes"].items()
        if n
    )
    assert "; failures: " + said in line
