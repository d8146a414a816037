"""Command line: outputs, formats and every bad-input case (exit 2, message naming the key)."""

import csv
import json
import re

import pytest

from sim_core.cli import main

REQUIRED_COLUMNS = (
    ["t"]
    + [
        f"{b}_{q}"
        for b in "ABC"
        for q in ["px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz"]
    ]
    + [
        "theta_B",
        "theta_C",
        "M_hinge_B",
        "M_hinge_C",
        "load_factor",
        "M_bending",
        "h",
        "alpha_A",
        "beta_A",
        "phi",
        "theta",
        "psi",
    ]
)


def test_simulate_json(capsys):
    assert main(["simulate", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in (
        "status",
        "failure_reason",
        "margins",
        "extrema",
        "lock_time",
        "sim_time",
        "wall_time",
    ):
        assert key in d
    assert set(d["margins"]) == {"load_factor", "hinge_moment", "wing_bending"}
    assert set(d["lock_time"]) == {"right", "left"}
    assert d["sim_time"] == pytest.approx(3.0)
    # a success has no failure cause; its lock slack is the end minus the last lock
    assert d["failure_cause"] is None
    assert d["lock_slack_s"] == pytest.approx(d["t_end"] - max(d["lock_time"].values()))
    assert set(d["wing_end"]) == {"right", "left"}


def test_simulate_says_why_a_run_failed(capsys):
    args = ["simulate", "--set", "simulation.duration_after_last_release_s=0.3"]
    assert main([*args, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["status"] == "failure" and d["failure_cause"] == "still moving at the end"
    assert d["lock_slack_s"] is None
    right = d["wing_end"]["right"]
    assert right["cause"] == "still moving at the end" and 0 < right["time_to_lock_s"] <= 2.0
    assert main(args) == 0
    line = capsys.readouterr().out
    assert "(right wing not locked at t = 1.3 s; cause: still moving at the end: " in line
    assert f"right wing at {right['theta_deg']:.1f} deg, {right['rate_deg_s']:.1f} deg/s" in line
    assert "lock slack -;" in line
    assert main(["simulate", "--t-sr", "0"]) == 0
    assert "cause: tips in contact)" in capsys.readouterr().out
    assert main(["simulate"]) == 0
    assert re.search(r"; lock slack \d\.\d{3} s; ", capsys.readouterr().out)


def test_simulate_out_dir(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--F", "0.7", "--t-sr", "1.0", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["deployment"]["F"] == 0.7
    assert s["T_deploy_Nm"] == pytest.approx(0.7 * s["T_aero_Nm"])
    assert s["bodies"]["A"]["mass_kg"] == 4.3
    assert len(s["bodies"]["B"]["inertia_about_cg_body_frame_kgm2"]) == 3
    assert s["hinges"]["right"]["axis_in_A_frame"] == [-1.0, 0.0, 0.0]
    assert s["hinges"]["left"]["point_in_A_frame_m"][1] == pytest.approx(-0.4)
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    for col in REQUIRED_COLUMNS:
        assert col in header, col
    assert len(rows) == 1 + 601  # 3 s at 200 Hz, both ends
    t = [float(r[0]) for r in rows[1:]]
    assert t[0] == 0.0 and t[-1] == pytest.approx(3.0)
    thb = [float(r[header.index("theta_B")]) for r in rows[1:]]
    assert thb[0] == 0.0 and thb[-1] == pytest.approx(180.0, abs=10.0)
    assert not list(out.glob(".*"))  # no temporary files left


def test_trim_json(capsys):
    assert main(["trim", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["alpha_deg"] == pytest.approx(8.8, abs=0.05)
    assert d["airspeed"] == pytest.approx(65.0, abs=0.5)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "foo.bar=1"], "'foo'"),
        (["--set", "deployment.G=1"], "'deployment.G'"),
        (["--set", "gust.speed_mps=fast"], "'gust.speed_mps' must be a number"),
        (["--set", "aero.enabled=3"], "'aero.enabled' must be true or false"),
        (["--set", "gust.speed_mps=.nan"], "'gust.speed_mps' must be finite"),
        (["--set", "initial.height_m=.inf"], "'initial.height_m' must be finite"),
        (["--set", "bodies.B.mass_kg=-0.1"], "'bodies.B.mass_kg' must be positive"),
        (
            ["--set", "bodies.A.inertia_kgm2.xz=2"],
            "'bodies.A.inertia_kgm2' must be positive definite",
        ),
        (["--set", "bodies.C.inertia_kgm2.zz=0.5"], "'bodies.C.inertia_kgm2' violates"),
        (["--F", "-0.1"], "'deployment.F' must be >= 0"),
        (["--t-sr", "-1"], "'deployment.T_SR' must lie in [0, 30]"),
        (["--set", "deployment.F=-1"], "'deployment.F' must be >= 0"),
        (["--F", "nan"], "'deployment.F' must be finite"),
        (["--set", "noequals"], "section.key=value"),
        (["--set", "aero.table_file=missing.csv"], "'aero.table_file'"),
        (["--F", "abc"], "--F"),
        (["--config", "/nonexistent/cfg.yaml"], "--config"),
    ],
)
def test_bad_input_exits_2_naming_the_key(args, needle, capsys, tmp_path):
    out = tmp_path / "never"
    assert main(["simulate", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert not out.exists()  # nothing half written


def test_bad_config_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("deployment:\n  F: 0.5\n  colour: blue\n")
    assert main(["simulate", "--config", str(bad)]) == 2
    assert "'deployment.colour'" in capsys.readouterr().err
    bad.write_text("deployment: [unclosed\n")
    assert main(["simulate", "--config", str(bad)]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_partial_config_file_and_set_precedence(tmp_path, capsys):
    good = tmp_path / "good.yaml"
    good.write_text("deployment:\n  F: 0.5\ngust:\n  speed_mps: 10\n")
    assert main(["simulate", "--config", str(good), "--set", "gust.speed_mps=0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["F"] == 0.5


def test_the_command_list_does_not_depend_on_how_packages_are_listed(monkeypatch):
    """The plugin commands come in name order whatever order the environment lists the installed
    packages' entry points in (a fresh venv, an editable install and a colcon overlay differ)."""
    import argparse
    import importlib.metadata

    from sim_core import cli

    def names(order) -> list[str]:
        eps = list(importlib.metadata.entry_points(group=cli.PLUGIN_GROUP))
        monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: order(eps))
        sub = argparse.ArgumentParser().add_subparsers()
        cli._load_plugins(sub)
        return list(sub.choices)

    got = names(lambda e: e)
    assert got == names(lambda e: e[::-1])
    if "graph" in got:  # the ROS package installed: its entry point "graph" sorts before "mcap"
        assert got.index("graph") < got.index("mcap")
