"""`mars-deploy grid mc-check`: the first-order sigma levels of a grid against Monte Carlo at every
design point (sim_core/robustness/mc_check.py): the Table 1 relation, the over-confidence rule on
records built by hand, the outputs of a real small grid (every probability recounted from the
store), resuming and extending, Dask against local processes, bad input."""

import csv
import dataclasses
import json
import math
import shutil
from collections import Counter

import pytest
from conftest import loopback_dask_scheduler

from sim_core import load_config
from sim_core.cli import main
from sim_core.interface.names import FAILURE, HELD_BY_AIR, SUCCESS
from sim_core.robustness import mc_check
from sim_core.robustness.analysis import GridResult, mc_jobs, wilson_interval
from sim_core.robustness.sigma import PointSigma
from sim_core.robustness.store import RunRecord, Store

SMALL = ["--F", "0.3,0.7", "--t-sr", "1.0"]


def test_the_implied_probability_is_the_papers_table_1():
    # Table 1: 1 -> 68.25 %, 2 -> 95.46 %, 3 -> 99.73 %, 5 -> 99.999943 %
    for n, p in ((1, 0.6827), (2, 0.9545), (3, 0.9973), (5, 0.99999943)):
        assert mc_check.implied_probability(n) == pytest.approx(p, abs=1e-4)
    assert mc_check.implied_probability(0.0) == 0.0
    assert mc_check.implied_probability(-1.0) == 0.0
    assert mc_check.implied_probability(math.nan) == 0.0
    assert mc_check.implied_probability(math.inf) == 1.0


def _record(job, status: str) -> RunRecord:
    m = 1.0 if status == SUCCESS else -1.0
    return RunRecord(
        job.run_key, "mc", job.F, job.T_SR, job.dispersion, job.side, job.seed, job.inputs,
        status, None if status == SUCCESS else "right wing not locked",
        {"load_factor": m, "hinge_moment": m, "wing_bending": m},
        {"right": 1.0, "left": 1.0}, {}, 0.0,
        failure_cause=None if status == SUCCESS else HELD_BY_AIR,
    )  # fmt: skip


def test_a_level_above_the_interval_is_over_confident():
    """A point whose levels say 6 sigma (implied 1 - 2e-9): with 10 of 20 pitch samples failing
    the level is over-confident under pitch; with every drop-speed sample succeeding it is not;
    jointly 19 of 20 (upper bound below 1 - 2e-9) it is."""
    cfg = load_config()
    disp = [d for d, _ in cfg.dispersions.items()]
    ps = PointSigma(n_min=dict.fromkeys(disp, 6.0), n_min_total=6.0, n_combined=6.0)
    grid = GridResult([0.7], [1.0], {(0.7, 1.0): ps}, disp)
    jobs = mc_check.point_jobs(cfg, 0.7, 1.0, 20, 20, seed=3)
    records = {}
    for j in jobs:
        fail = (j.dispersion == "pitch" and j.side % 2 == 0) or (
            j.dispersion == "joint" and j.side == 0
        )
        records[j.run_key] = _record(j, FAILURE if fail else SUCCESS)
    (row,) = mc_check.analyse(cfg, grid, records, 20, 20, seed=3)
    assert row["pitch"]["p_mc"] == 0.5 and row["pitch"]["over_confident"]
    assert row["drop_speed"]["p_mc"] == 1.0 and not row["drop_speed"]["over_confident"]
    assert row["joint"]["p_mc"] == 0.95 and row["joint"]["over_confident"]
    lo, hi = wilson_interval(19, 20)
    assert (row["joint"]["ci_low"], row["joint"]["ci_high"]) == (lo, hi)
    assert row["joint"]["p_implied"] == mc_check.implied_probability(6.0)
    # the failures per cause, and what the level missed at its over-confident points
    assert row["pitch"]["failures"] == {HELD_BY_AIR: 10}
    assert row["joint"]["failures"] == {HELD_BY_AIR: 1}
    assert row["drop_speed"]["failures"] == {}
    s = mc_check.summary([row], mc_check.modes_of(disp, 20))
    assert s["causes_over_confident"]["pitch"][HELD_BY_AIR] == 10
    assert s["causes_over_confident"]["drop_speed"][HELD_BY_AIR] == 0


def test_each_failure_cause_is_named_with_the_band_it_comes_from():
    """failure_bands: over the samples failed by a cause, each dispersion's interval and the one
    whose interval is the narrowest share of its spread (contact: a band of pitch, whatever the
    other inputs did)."""
    from sim_core.interface.names import TIPS_IN_CONTACT as CONTACT
    from sim_core.robustness.analysis import band_text, failure_bands, mc_summary

    cfg = load_config()
    jobs = mc_jobs(cfg, 0.7, 1.0, 200, True, seed=5)
    records = []
    for j in jobs:
        contact = 9.0 <= j.inputs["initial.pitch_deg"] <= 15.0
        rec = _record(j, FAILURE if contact else SUCCESS)
        records.append(dataclasses.replace(rec, failure_cause=CONTACT if contact else None))
    bands = failure_bands(records, cfg)
    assert set(bands) == {CONTACT}
    b = bands[CONTACT]
    assert b["band"] == "pitch" and b["samples"] == sum(r.status == FAILURE for r in records)
    pitch = b["inputs"]["pitch"]
    assert 9.0 <= pitch["low"] < 9.8 and 14.2 < pitch["high"] <= 15.0 and pitch["unit"] == "deg"
    assert all(b["inputs"][d]["share"] > pitch["share"] for d in ("drop_speed", "gust", "height"))
    assert band_text(bands, CONTACT) == f"pitch {pitch['low']:.4g} to {pitch['high']:.4g} deg"
    assert mc_summary(records, 1.0, cfg)["failure_bands"] == bands


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory):
    d = tmp_path_factory.mktemp("mcc") / "grid"
    assert main(["grid", *SMALL, "--out", str(d), "--no-report", "--workers", "2"]) == 0
    return d


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_mc_check_of_a_real_grid(small_grid, tmp_path, capsys):
    d = _copy(small_grid, tmp_path / "g")
    argv = ["grid", "mc-check", str(d), "--samples", "6", "--joint-samples", "4", "--workers", "2"]
    assert main(argv) == 0
    out = d / "mc_check"
    rows = list(csv.DictReader((out / "mc_check.csv").open()))
    assert [(float(r["F"]), float(r["T_SR"])) for r in rows] == [(0.3, 1.0), (0.7, 1.0)]
    store = Store.open_existing(d)
    cfg = store.cfg
    recs = {r.run_key: r for r in store.records("mc")}
    assert len(recs) == 2 * (4 * 6 + 4)
    for r in rows:
        F, T = float(r["F"]), float(r["T_SR"])
        for mode, joint, n in [(d, False, 6) for d, _ in cfg.dispersions.items()] + [
            ("joint", True, 4)
        ]:
            jobs = [j for j in mc_jobs(cfg, F, T, n, joint, 1) if j.dispersion == mode]
            k = sum(recs[j.run_key].status == SUCCESS for j in jobs)
            assert float(r[f"{mode}_p_mc"]) == k / n, (F, mode)
            _, hi = wilson_interval(k, n)
            assert float(r[f"{mode}_ci_high"]) == pytest.approx(hi)
            implied = float(r[f"{mode}_p_implied"])
            assert (r[f"{mode}_over_confident"] == "True") == (implied > hi)
            counts = Counter(
                recs[j.run_key].failure_cause for j in jobs if recs[j.run_key].status == FAILURE
            )
            want = "; ".join(f"{c}: {k}" for c, k in counts.items())
            assert sorted(r[f"{mode}_causes"].split("; ")) == sorted(want.split("; ")), (F, mode)
    summary = json.loads((out / "mc_check.json").read_text())
    assert summary["samples"] == 6 and summary["joint_samples"] == 4
    # the paper's design point reported on its own, its failures with where they come from
    design = summary["design_point"]
    assert (design["F"], design["T_SR"]) == (0.7, 1.0)
    assert design["joint"] == next(p["joint"] for p in summary["points"] if p["F"] == 0.7)
    assert set(design["joint"]["bands"]) == set(design["joint"]["failures"])
    assert "At the paper's design point" in (out / "mc_check.md").read_text()
    assert (out / "mc_check.png").stat().st_size > 10_000
    assert "over-confident" in (out / "mc_check.md").read_text()
    # a larger --samples extends the check: only the new samples run
    capsys.readouterr()
    assert main([*argv[:4], "8", "--joint-samples", "4", "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "computing 16 of 72 runs (56 already in" in err


def test_dask_gives_the_same_check_as_local(small_grid, tmp_path):
    local = _copy(small_grid, tmp_path / "local")
    dask = _copy(small_grid, tmp_path / "dask")
    argv = ["--samples", "3", "--joint-samples", "3"]
    assert main(["grid", "mc-check", str(local), *argv, "--workers", "2"]) == 0
    with loopback_dask_scheduler() as address:
        assert main(["grid", "mc-check", str(dask), *argv, "--scheduler", address]) == 0
    assert (local / "mc_check" / "mc_check.csv").read_text() == (
        dask / "mc_check" / "mc_check.csv"
    ).read_text()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--samples", "0"], "--samples"),
        (["--samples", "100000"], "--samples"),
        (["--joint-samples", "-1"], "--joint-samples"),
        (["--seed", "-1"], "--seed"),
        (["--set", "gust.speed_mps=1"], "own configuration"),
    ],
)
def test_bad_input(extra, needle, small_grid, capsys):
    assert main(["grid", "mc-check", str(small_grid), *extra]) == 2
    assert needle in capsys.readouterr().err


def test_needs_a_store(tmp_path, capsys):
    assert main(["grid", "mc-check"]) == 2
    assert "needs the store directory" in capsys.readouterr().err
