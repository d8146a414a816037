"""From the analysis to the loop in one command: `grid scenario` and `montecarlo scenario` write
the scenario of a stored run, which repeats that run offline bit for bit and gives its verdict
through the node graph (`fsil` on the written file); bad choices name what the store holds."""

from __future__ import annotations

import pytest
import yaml
from conftest import require

from sim_core.cli import main
from sim_core.config import load_config
from sim_core.robustness.store import Store
from sim_core.scenario import load_scenario, load_suite
from sim_core.simulation import simulate


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """A two-point grid (T_SR 0: the tips touch; 1: the design point) and eight joint Monte
    Carlo samples at the design point (sample 5 of seed 1: the tips touch)."""
    d = tmp_path_factory.mktemp("stores")
    grid, mc = d / "grid", d / "mc"
    argv = ["--workers", "1", "--F", "0.7"]
    assert main(["grid", *argv, "--t-sr", "0:1:2", "--out", str(grid), "--no-report"]) == 0
    assert main(["montecarlo", *argv, "--samples", "8", "--joint", "--out", str(mc)]) == 0
    return grid, mc


def _write(argv: list[str], path) -> dict:
    assert main([*argv, "--write", str(path)]) == 0
    return yaml.safe_load(path.read_text())


def _same_run(store_dir, kind: str, written) -> None:
    """The written scenario, run offline, gives its stored run's verdict exactly."""
    store = Store.open_existing(store_dir)
    sc = load_scenario(written)
    (rec,) = [r for r in store.records(kind) if r.run_key in sc.description]
    ev = simulate(sc.config(load_config())).evaluation
    assert (ev.status, ev.failure_reason) == (rec.status, rec.failure_reason)
    assert ev.margins == rec.margins and ev.lock_time == rec.lock_time
    assert sc.expect.status == rec.status


def test_grid_scenario_of_a_failing_point_repeats_it(stores, tmp_path):
    grid, _ = stores
    sc = _write(["grid", "scenario", str(grid), "--F", "0.7", "--t-sr", "0"], tmp_path / "a.yaml")
    assert sc["name"] == "grid_F0.7_T_SR0_nominal" and sc["expect"] == {"status": "failure"}
    assert sc["config"]["deployment.T_SR"] == 0.0 and "wing contact" in sc["description"]
    _same_run(grid, "sens", tmp_path / "a.yaml")
    assert main(["simulate", "--scenario", str(tmp_path / "a.yaml")]) == 0  # expectation met


def test_grid_scenario_of_a_dispersion_step_carries_its_input(stores, tmp_path):
    grid, _ = stores
    argv = ["grid", "scenario", str(grid), "--F", "0.7", "--t-sr", "1", "--dispersion", "gust=+1"]
    sc = _write(argv, tmp_path / "g.yaml")
    cfg = load_config()
    step = cfg.dispersions.gust.mean + cfg.step("gust")
    assert sc["config"]["gust.speed_mps"] == step and "gust at its mean +" in sc["description"]
    _same_run(grid, "sens", tmp_path / "g.yaml")


def test_montecarlo_scenario_of_a_failing_sample_repeats_it(stores, tmp_path, capsys):
    _, mc = stores
    sc = _write(["montecarlo", "scenario", str(mc), "--sample", "5"], tmp_path / "m.yaml")
    assert sc["name"] == "mc_F0.7_T_SR1_joint_seed1_5" and sc["expect"] == {"status": "failure"}
    _same_run(mc, "mc", tmp_path / "m.yaml")
    capsys.readouterr()
    assert main(["montecarlo", "scenario", str(mc), "--sample", "5"]) == 0  # printed
    assert capsys.readouterr().out == (tmp_path / "m.yaml").read_text()


def test_a_store_s_own_configuration_goes_into_the_scenario(tmp_path):
    """A store made under --set keeps its changes in the scenario (here a sensor seed and a
    tighter limit), so the run repeats under the defaults of any installation."""
    out = tmp_path / "s"
    argv = ["grid", "--F", "0.7", "--t-sr", "1", "--workers", "1", "--out", str(out)]
    argv += ["--no-report", "--set", "sensors.seed=7", "--set", "limits.hinge_moment_max_Nm=60"]
    assert main(argv) == 0
    sc = _write(["grid", "scenario", str(out), "--F", "0.7", "--t-sr", "1"], tmp_path / "s.yaml")
    assert sc["config"]["sensors.seed"] == 7 and sc["config"]["limits.hinge_moment_max_Nm"] == 60
    _same_run(out, "sens", tmp_path / "s.yaml")


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["grid", "scenario"], "needs the store directory"),
        (["grid", "scenario", "{grid}"], "needs one design point"),
        (["grid", "scenario", "{grid}", "--F", "0.6", "--t-sr", "1"], "its F: 0.7"),
        (["grid", "scenario", "{grid}", "--F", ".7", "--t-sr", "1", "--dispersion", "wind=+1"],
         "no dispersion 'wind'"),
        (["grid", "scenario", "{grid}", "--F", ".7", "--t-sr", "1", "--dispersion", "gust=-1"],
         "has no run gust=-1 (it has: drop_speed=+1"),
        (["grid", "scenario", "{grid}", "--F", ".7", "--t-sr", "1", "--set", "gust.speed_mps=1"],
         "no --preset/--config/--set"),
        (["grid", "scenario", "{mc}", "--F", ".7", "--t-sr", "0"], "its T_SR: 1)"),
        (["montecarlo", "scenario", "{mc}"], "needs --sample K"),
        (["montecarlo", "scenario", "{mc}", "--sample", "8"], "samples 0..7"),
        (["montecarlo", "scenario", "{mc}", "--sample", "1", "--seed", "2"], "--seed 1"),
        (["montecarlo", "scenario", "{grid}", "--sample", "1"], "holds no Monte Carlo runs"),
        (["montecarlo", "--sample", "1", "--samples", "2"], "'montecarlo scenario DIR' only"),
        (["montecarlo"], "montecarlo needs --samples N"),
    ],
)  # fmt: skip
def test_a_bad_choice_is_exit_2_saying_what_the_store_holds(stores, argv, needle, capsys):
    grid, mc = stores
    argv = [a.format(grid=grid, mc=mc) for a in argv]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_a_failing_analysis_case_gives_its_verdict_through_the_graph(stores, tmp_path):
    """The written files run through the node graph with `fsil` (a scenario file is a suite of
    one) and meet their expectation: the stored run's status."""
    require("rclpy")
    require("marsdeploy_ros")
    from marsdeploy_ros.fsil import run_suite

    grid, mc = stores
    files = {
        "grid": _write(["grid", "scenario", str(grid), "--F", "0.7", "--t-sr", "0"],
                       tmp_path / "grid.yaml"),
        "mc": _write(["montecarlo", "scenario", str(mc), "--sample", "5"], tmp_path / "mc.yaml"),
    }  # fmt: skip
    for name in files:
        (sc,) = load_suite(tmp_path / f"{name}.yaml")
        rep = run_suite([sc], load_config())  # a free domain, leased
        (r,) = rep.results
        assert r["outcome"] == "met" and r["status"] == "failure", r["message"]
        assert "wing contact" in r["verdict"]["failure_reason"]
