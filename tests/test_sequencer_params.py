"""Parameters for a user's sequencer: `flight_software.params`, free keys typed by the class's
`Params` (examples/threshold_sequencer.py), passed to `reset`, part of the configuration hash,
the same offline and through the graph; a bad key or value is exit 2 naming it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import require

from sim_core.cli import main
from sim_core.config import ConfigError, config_hash, load_config
from sim_core.scenario import load_suite
from sim_core.sequencers import Sequencer, check_sequencer, sequencer_params
from sim_core.simulation import simulate

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "threshold_sequencer.py"
SPEC = "threshold_sequencer:Threshold"


@pytest.fixture(autouse=True)
def _with_the_example(tmp_path, monkeypatch):
    """A user's module is imported from the working directory."""
    shutil.copy(EXAMPLE, tmp_path)
    monkeypatch.chdir(tmp_path)


def _cfg(**params):
    over = {"flight_software.sequencer": SPEC}
    over.update({f"flight_software.params.{k}": v for k, v in params.items()})
    return load_config(None, over)


def test_one_class_two_parameter_values_two_configurations():
    early, late = _cfg(trigger_deg=120.0), _cfg(trigger_deg=170.0, margin_s=0.1)
    assert early.flight_software.params == {"trigger_deg": 120.0}
    assert config_hash(early) != config_hash(late) != config_hash(_cfg())
    seq = check_sequencer(late)
    seq.reset(late)
    assert seq.params.trigger_deg == 170.0 and seq.params.margin_s == 0.1
    t = {}
    for name, cfg in (("early", early), ("late", late)):
        r = simulate(cfg)
        t[name] = r.flight.commands[-1]
    # the left encoder reads 120 deg before 170 deg, and the late one waits 0.1 s more
    assert t["early"]["wing"] == t["late"]["wing"] == "right"
    assert t["early"]["t"] < t["late"]["t"] and t["early"]["t_cmd"] < t["late"]["t_cmd"]
    assert t["late"]["t_cmd"] == pytest.approx(t["late"]["t"] + 0.1)


def test_a_class_without_params_gets_the_free_mapping():
    class Free(Sequencer):
        def step(self, frame):
            return []

    raw = {"gains": {"kp": 2.0}, "mode": "fast"}
    assert sequencer_params(Free, raw) == raw


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--set", f"flight_software.sequencer={SPEC}", "--set", "flight_software.params.trig=1"],
         "'flight_software.params.trig': Threshold takes no parameter 'trig' (its parameters: "
         "trigger_deg, margin_s)"),
        (["--set", f"flight_software.sequencer={SPEC}",
          "--set", "flight_software.params.trigger_deg=abc"],
         "'flight_software.params.trigger_deg' must be a number, got 'abc'"),
        (["--set", "flight_software.params.x=.nan"], "must be finite"),
        (["--set", "flight_software.paramz.x=1"], "unknown config key 'flight_software.paramz'"),
    ],
)  # fmt: skip
def test_a_bad_parameter_is_exit_2_naming_it(argv, needle, capsys):
    assert main(["simulate", *argv]) == 2
    assert needle in capsys.readouterr().err


def test_params_from_a_config_file_merge_key_by_key(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text(f"flight_software: {{sequencer: '{SPEC}', params: {{trigger_deg: 130.0}}}}\n")
    cfg = load_config(f, {"flight_software.params.margin_s": 0.2})
    assert cfg.flight_software.params == {"trigger_deg": 130.0, "margin_s": 0.2}
    with pytest.raises(ConfigError, match="must be a mapping"):
        load_config(None, {"flight_software.params": 3})


SUITE = f"""\
defaults: {{sequencer: '{SPEC}'}}
scenarios:
  - name: trigger_120
    config: {{flight_software.params: {{trigger_deg: 120.0}}}}
  - name: trigger_170
    config: {{flight_software.params: {{trigger_deg: 170.0, margin_s: 0.1}}}}
"""


def test_the_graph_runs_each_parameter_value_as_offline(tmp_path):
    require("rclpy")
    require("marsdeploy_ros")
    from marsdeploy_ros.fsil import run_suite

    f = tmp_path / "s.yaml"
    f.write_text(SUITE)
    scenarios = load_suite(f)
    rep = run_suite(scenarios, load_config())
    for sc, r in zip(scenarios, rep.results, strict=True):
        assert r["verdict"] is not None, r["message"]
        offline = simulate(sc.config(load_config()))
        rel = {e.wing: e.t for e in offline.events if e.kind == "release"}
        assert r["verdict"]["release_time"]["right"] == pytest.approx(rel["right"], abs=1e-9)
    a, b = (r["verdict"]["release_time"]["right"] for r in rep.results)
    assert a < b


def test_fsil_refuses_a_bad_parameter_before_any_graph(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text(SUITE.replace("margin_s: 0.1", "margin: 0.1"))
    assert main(["fsil", str(f)]) == 2
    err = capsys.readouterr().err
    assert "scenario 'trigger_170'" in err and "takes no parameter 'margin'" in err


def test_the_built_in_sequencers_ignore_params_so_a_base_value_sweeps_a_matrix(tmp_path):
    """A base --set of a user's parameter does not stop the fixed or closed-loop cases of a
    suite: the built-ins read no params (theirs are flight_software.closed_loop)."""
    cfg = load_config(None, {"flight_software.params.trigger_deg": 120.0})
    check_sequencer(cfg)  # fixed
    assert simulate(cfg).evaluation.status == simulate(load_config()).evaluation.status


def test_a_params_field_of_a_type_no_key_has_is_exit_2():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Odd:
        window: tuple = (0.0, 1.0)

    class OddSeq(Sequencer):
        Params = Odd

        def step(self, frame):
            return []

    with pytest.raises(ConfigError, match=r"'flight_software.params.window': OddSeq.Params"):
        sequencer_params(OddSeq, {"window": [0.0, 2.0]})
