"""Conditional and intermittent sensor faults: a fault that starts on an event of the run (the
flight software's release command, a release, a lock) or on a condition (an angular rate of A
above a threshold), intermittent dropouts drawn from their own seeded stream, a saturating
gyro; the same samples offline and through the graph; bad input names the key."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import require

from sim_core.cli import main
from sim_core.config import load_config
from sim_core.simulation import simulate

RATE_HZ = 200.0


def frames(**fault):
    over = {"flight_software.sequencer": "closed_loop"}
    over.update({f"faults.sensor.{k}": v for k, v in fault.items()})
    r = simulate(load_config(None, over), record_sensors=True)
    return r, r.flight.frames


def test_a_dropout_5_ms_after_the_left_release_command():
    r, fr = frames(kind="dropout", channel="encoder_left", trigger="release_command.left",
                   delay_s=0.005, duration_s=0.05)  # fmt: skip
    t_cmd = next(c["t_cmd"] for c in r.flight.commands if c["wing"] == "left")
    lost = [f.t for f in fr if not f.encoder_valid[1]]
    assert lost[0] == pytest.approx(t_cmd + 0.005) and lost[-1] < t_cmd + 0.055 + 1e-9
    assert len(lost) == pytest.approx(0.05 * RATE_HZ, abs=1)
    assert all(f.encoder_valid[0] for f in fr)  # the other channels untouched
    assert all(math.isnan(f.encoder_angle[1]) for f in fr if not f.encoder_valid[1])


def test_a_fault_from_a_lock_starts_at_the_lock_s_own_time():
    r, fr = frames(kind="bias_step", channel="encoder_right", trigger="lock.right", bias=0.1)
    t_lock = r.evaluation.lock_time["right"]
    clean = frames()[1]
    for f, g in zip(fr, clean, strict=True):
        d = f.encoder_angle[0] - g.encoder_angle[0]
        assert d == pytest.approx(0.1 if f.t >= t_lock else 0.0, abs=1e-12), f.t


def test_a_latch_switch_stuck_open_from_its_release():
    """The left switch frozen at its reading before the release (open): it never closes, so the
    closed loop waits for the encoder alone; with the encoder lost too, for its timeout."""
    _, fr = frames(kind="stuck", channel="latch_left", trigger="release.left")
    assert not any(f.latch_closed[1] for f in fr) and all(f.latch_valid[1] for f in fr)
    assert any(f.latch_closed[1] for f in frames()[1])  # it closes without the fault


def test_the_gyro_saturates_while_the_roll_rate_is_high():
    _, fr = frames(kind="saturate", channel="imu", trigger="condition", condition_signal="p",
                   condition_above_dps=100.0, limit_dps=50.0)  # fmt: skip
    clean = frames()[1]
    clipped = 0
    for f, g in zip(fr, clean, strict=True):
        p_true = abs(math.degrees(g.imu_angular_rate[0]))
        if abs(math.degrees(f.imu_angular_rate[0])) != pytest.approx(p_true):
            clipped += 1
            assert abs(math.degrees(f.imu_angular_rate[0])) == pytest.approx(50.0)
        assert f.imu_specific_force == g.imu_specific_force  # the accelerometer untouched
    assert clipped > 5  # the deployment rolls A past 100 deg/s


def test_intermittent_dropouts_follow_their_seed_and_leave_the_noise_alone():
    fault = {"kind": "intermittent", "channel": "encoder_left", "trigger": "time",
             "t_start_s": 0.0, "t_end_s": 10.0, "probability": 0.3}  # fmt: skip
    _, a = frames(**fault)
    _, b = frames(**fault)
    lost = np.array([not f.encoder_valid[1] for f in a])
    assert (lost == np.array([not f.encoder_valid[1] for f in b])).all()  # same seed: same
    assert 0.2 < lost.mean() < 0.4
    clean = frames()[1]
    for f, g in zip(a, clean, strict=True):  # its own stream: the other draws unchanged
        assert f.encoder_angle[0] == g.encoder_angle[0]
        if f.encoder_valid[1]:
            assert f.encoder_angle[1] == g.encoder_angle[1]
    over = {f"faults.sensor.{k}": v for k, v in fault.items()}
    other = simulate(load_config(None, {**over, "flight_software.sequencer": "closed_loop",
                                        "sensors.seed": 9}), record_sensors=True)  # fmt: skip
    assert [not f.encoder_valid[1] for f in other.flight.frames] != lost.tolist()


@pytest.mark.parametrize(
    "sets, needle",
    [
        (["faults.sensor.kind=saturate", "faults.sensor.channel=encoder_left"],
         "applies to channel imu only"),
        (["faults.sensor.trigger=lock.middle"], "'faults.sensor.trigger' must be one of"),
        (["faults.sensor.probability=1.5"], "'faults.sensor.probability' must lie in [0, 1]"),
        (["faults.sensor.condition_signal=x"], "'faults.sensor.condition_signal'"),
    ],
)  # fmt: skip
def test_a_bad_fault_is_exit_2_naming_the_key(sets, needle, capsys):
    argv = ["simulate"] + [a for s in sets for a in ("--set", s)]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


SUITE = """\
defaults: {sequencer: closed_loop}
scenarios:
  - name: encoder_lost_after_command
    config: {faults.sensor: {kind: dropout, channel: encoder_left,
                             trigger: release_command.left, delay_s: 0.005, duration_s: 0.2}}
  - name: encoder_intermittent
    seed: 4
    config: {faults.sensor: {kind: intermittent, channel: encoder_left, trigger: time,
                             t_start_s: 0.0, t_end_s: 10.0, probability: 0.3}}
  - name: gyro_saturates
    config: {faults.sensor: {kind: saturate, channel: imu, trigger: condition,
                             condition_above_dps: 100.0, limit_dps: 50.0}}
"""


def test_the_graph_gives_the_offline_samples_of_each_fault(tmp_path):
    """Each fault through the graph: the recorded sensor messages are the offline run's,
    sample for sample (a dropout in the same samples, the same clipped rates, to 1e-9)."""
    require("rclpy")
    require("marsdeploy_ros")
    from marsdeploy_ros.fsil import run_suite

    from sim_core.recording import simulation_messages
    from sim_core.scenario import load_suite
    from sim_core.trace import recording_trace, trace_from_messages

    f = tmp_path / "s.yaml"
    f.write_text(SUITE)
    scenarios = load_suite(f)
    rep = run_suite(scenarios, load_config(), record_dir=str(tmp_path / "rec"))
    for sc, r in zip(scenarios, rep.results, strict=True):
        assert r["verdict"] is not None, r["message"]
        graph, why = recording_trace(r["recording"])
        assert why is None, why
        result = simulate(sc.config(load_config()), record_sensors=True)
        offline = trace_from_messages(simulation_messages(result))
        for name in ("encoder.left", "encoder.right", "imu.p", "imu.q"):
            tg, vg = graph.signal(name)
            to, vo = offline.signal(name)
            np.testing.assert_array_equal(tg, to, err_msg=f"{sc.name} {name}")
            # the faults act on the same samples (the same lost ones); the graph's state may
            # differ from the offline one in the last bits (its steps end at its look-ups)
            np.testing.assert_array_equal(np.isnan(vg), np.isnan(vo), err_msg=f"{sc.name} {name}")
            np.testing.assert_allclose(vg, vo, rtol=1e-9, atol=1e-9, err_msg=f"{sc.name} {name}")
        assert graph.events["release_command.right"] == offline.events["release_command.right"]
