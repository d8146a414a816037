"""Flight software in the loop: the sensors (physics of each reading, noise statistics, faults,
seeds), the release actuator and its faults, the sequencers (fixed, closed loop, module:Class),
the offline loop (with the defaults exactly today's run) and the scenario format."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from sim_core import layout as L
from sim_core import load_config
from sim_core.actuators import ReleaseActuator
from sim_core.cli import main
from sim_core.config import ConfigError
from sim_core.deployment import DeploymentRun
from sim_core.interface import contract as C
from sim_core.interface import messages as M
from sim_core.interface.sensors import ReleaseCommand, SensorFrame
from sim_core.model import build_model
from sim_core.scenario import load_scenario, load_suite, scenario_from_dict
from sim_core.sensors import G_UNIT, SensorModel
from sim_core.sequencers import ClosedLoop, FixedDelay, Sequencer, load_sequencer, reads_sensors
from sim_core.simulation import run_deployment, simulate

QUIET = {  # every sensor error off
    "sensors.imu.accel_noise_density_ug_per_rtHz": 0.0,
    "sensors.imu.accel_bias_mg": 0.0,
    "sensors.imu.accel_bias_walk_ug_per_s_rtHz": 0.0,
    "sensors.imu.gyro_noise_density_dps_per_rtHz": 0.0,
    "sensors.imu.gyro_bias_dps": 0.0,
    "sensors.imu.gyro_bias_walk_dps_per_s_rtHz": 0.0,
    "sensors.encoder.noise_deg": 0.0,
    "sensors.pressure.static_noise_Pa": 0.0,
    "sensors.pressure.dynamic_noise_Pa": 0.0,
}


@pytest.fixture(scope="module")
def quiet():
    return load_config(overrides=QUIET)


def _state_at(cfg, t):
    """(y, aux, mode) of the default schedule's run at sim time t."""
    dep = DeploymentRun(build_model(cfg))
    for t_rel, wing in sorted([(cfg.deployment.T_SL, "left"), (cfg.deployment.T_SR, "right")]):
        if t_rel <= t:
            dep.advance_to(t_rel)
            dep.release(wing)
    dep.advance_to(t)
    y, aux = dep.state()
    return y, aux, dep.mode.copy()


def _held_initial(cfg):
    model = build_model(cfg)
    dep = DeploymentRun(model)
    y, aux = dep.state()
    return model, y, aux, np.array([L.MODE_HELD, L.MODE_HELD], dtype=np.int64)


# ---- the defaults: today's run, bit for bit, with no sensors computed -----------------------------
@pytest.mark.parametrize(
    "over",
    [
        {},
        {"deployment.T_SR": 0.4},
        {"deployment.T_SR": 1.2345},
        {"deployment.F": 0.3},
        {"integrator.method": "dop853"},
        {"deployment.T_SR": 0.0},
    ],
)
def test_default_sequencer_gives_todays_run_bit_for_bit(cfg, over):
    c = cfg.replace(**over)
    dep = run_deployment(build_model(c))
    t, y, aux, mode = dep.samples()
    for record in (False, True):  # sampling the sensors does not touch the trajectory
        r = simulate(c, record_sensors=record)
        assert np.array_equal(r.t, t) and np.array_equal(r.y, y) and np.array_equal(r.aux, aux)
        assert np.array_equal(r.mode, mode) and r.events == dep.events
        d = c.deployment
        assert r.t_end == max(d.T_SL, d.T_SR) + c.simulation.duration_after_last_release_s
        assert "flight_software" not in r.summary()


def test_fixed_sequencer_computes_no_sensors(cfg, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("sensors sampled")

    monkeypatch.setattr(SensorModel, "sample", boom)
    r = simulate(cfg)
    assert r.flight.frames == []
    assert [c["t"] for c in r.flight.commands] == [0.0, 1.0]


# ---- the IMU ----------------------------------------------------------------------------------------
def test_imu_reads_zero_in_free_fall_without_air(quiet):
    c = quiet.replace(**{"aero.enabled": False})
    model, y, aux, held = _held_initial(c)
    f = SensorModel(model).sample(0.0, y, aux, held)
    assert np.allclose(f.imu_specific_force, 0.0, atol=1e-12)
    assert np.allclose(f.imu_angular_rate, y[L.Y_OMEGA : L.Y_OMEGA + 3], atol=0)


@pytest.mark.parametrize("t", [0.3, 0.9, 1.4, 2.6])
def test_imu_specific_force_is_the_accelerometer_load_factor_and_gyro_reads_omega(quiet, t):
    """The Z reading is -n_accel g (Z down; the load factor counts along -Z_A); the gyro reads
    A's angular velocity."""
    y, aux, mode = _state_at(quiet, t)
    f = SensorModel(quiet).sample(t, y, aux, mode)
    g = aux[L.A_G]
    assert f.imu_specific_force[2] == pytest.approx(-aux[L.A_LOAD_FACTOR_ACCEL] * g, rel=1e-9)
    assert abs(f.imu_specific_force[2]) > 0.1  # a real load, not a trivial zero
    assert np.allclose(f.imu_angular_rate, y[L.Y_OMEGA : L.Y_OMEGA + 3], rtol=0, atol=0)


def test_imu_saturates(quiet):
    c = quiet.replace(**{"sensors.imu.accel_range_g": 0.01, "sensors.imu.gyro_range_dps": 1.0})
    y, aux, mode = _state_at(c, 0.9)
    f = SensorModel(c).sample(0.9, y, aux, mode)
    assert max(abs(v) for v in f.imu_specific_force) == pytest.approx(0.01 * G_UNIT)
    assert abs(y[L.Y_OMEGA]) > math.radians(1.0)
    assert f.imu_angular_rate[0] == pytest.approx(math.copysign(math.radians(1.0), y[L.Y_OMEGA]))


def _readings(cfg, n, seed=None):
    model, y, aux, held = _held_initial(cfg)
    sm = SensorModel(model, seed)
    rate = cfg.sensors.rate_hz
    frames = [sm.sample(k / rate, y, aux, held) for k in range(n)]
    truth = SensorModel(cfg.replace(**QUIET)).sample(0.0, y, aux, held)
    return frames, truth


def test_noise_std_is_density_times_sqrt_rate(quiet):
    c = quiet.replace(
        **{
            "sensors.imu.accel_noise_density_ug_per_rtHz": 175.0,
            "sensors.imu.gyro_noise_density_dps_per_rtHz": 0.014,
            "sensors.pressure.static_noise_Pa": 0.5,
        }
    )
    n = 4000
    frames, truth = _readings(c, n)
    acc = np.array([f.imu_specific_force for f in frames]) - truth.imu_specific_force
    gyr = np.array([f.imu_angular_rate for f in frames]) - truth.imu_angular_rate
    ps = np.array([f.static_pressure_Pa for f in frames]) - truth.static_pressure_Pa
    tol = 5 / math.sqrt(2 * n)  # 5 standard errors of a sample std
    root_rate = math.sqrt(c.sensors.rate_hz)
    assert acc.std(axis=0) == pytest.approx([175e-6 * G_UNIT * root_rate] * 3, rel=tol)
    assert gyr.std(axis=0) == pytest.approx([math.radians(0.014) * root_rate] * 3, rel=tol)
    assert ps.std() == pytest.approx(0.5, rel=tol)
    assert abs(acc.mean()) < 5 * 175e-6 * G_UNIT * root_rate / math.sqrt(n)


def test_bias_drift_grows_like_sqrt_t(quiet):
    walk = 100.0  # ug / (s sqrt(Hz))
    c = quiet.replace(**{"sensors.imu.accel_bias_walk_ug_per_s_rtHz": walk})
    model, y, aux, held = _held_initial(c)
    truth = SensorModel(model).specific_force(y, held)[0]
    rate = c.sensors.rate_hz
    ks = (25, 200)  # t = 0.125 s and 1 s
    seeds = 300
    bias = np.empty((seeds, len(ks)))
    for s in range(seeds):
        sm = SensorModel(model, seed=s)
        for k in range(ks[-1] + 1):
            f = sm.sample(k / rate, y, aux, held)
            if k in ks:
                bias[s, ks.index(k)] = f.imu_specific_force[0] - truth
    for j, k in enumerate(ks):
        expected = walk * 1e-6 * G_UNIT * math.sqrt(k / rate)
        assert bias[:, j].std() == pytest.approx(expected, rel=0.15)


def test_initial_bias_has_the_configured_sigma(quiet):
    c = quiet.replace(**{"sensors.imu.gyro_bias_dps": 1.0})
    model, y, aux, held = _held_initial(c)
    b = [
        SensorModel(model, seed=s).sample(0.0, y, aux, held).imu_angular_rate[1] for s in range(800)
    ]
    assert np.std(b) == pytest.approx(math.radians(1.0), rel=0.12)


# ---- encoders, latch switches, pressure ----------------------------------------------------------
def test_encoders_quantize_to_the_resolution(quiet):
    res = math.radians(quiet.sensors.encoder.resolution_deg)
    model, y, aux, held = _held_initial(quiet)
    sm = SensorModel(model)
    for theta in (0.1234567, 1.0, 2.9876, math.pi):
        y2 = y.copy()
        y2[L.Y_THETA_B] = y2[L.Y_THETA_C] = theta
        f = sm.sample(0.0, y2, aux, held)
        for a in f.encoder_angle:
            assert abs(a - theta) <= res / 2 + 1e-15
            assert a / res == pytest.approx(round(a / res), abs=1e-9)


def test_latch_switch_closes_exactly_within_travel_of_aligned(quiet):
    travel = math.radians(quiet.sensors.latch_switch.travel_deg)
    model, y, aux, held = _held_initial(quiet)
    sm = SensorModel(model)
    for theta, closed in [
        (math.pi - travel - 1e-9, False),
        (math.pi - travel, True),
        (math.pi - travel / 2, True),
        (math.pi + 0.01, True),
        (1.0, False),
    ]:
        y2 = y.copy()
        y2[L.Y_THETA_C] = theta
        assert sm.sample(0.0, y2, aux, held).latch_closed == (False, closed)


def test_pressures_are_the_atmosphere_and_half_rho_v_squared(quiet):
    a = quiet.atmosphere
    for t in (0.0, 1.5):
        y, aux, mode = _state_at(quiet, t)
        f = SensorModel(quiet).sample(t, y, aux, mode)
        h = -y[L.Y_POS]
        assert f.static_pressure_Pa == pytest.approx(
            a.p0_kPa * 1000 * math.exp(-a.p_decay_per_m * h), rel=1e-12
        )
        assert f.dynamic_pressure_Pa == pytest.approx(
            0.5 * aux[L.A_RHO] * aux[L.A_AIRSPEED] ** 2, rel=1e-12
        )
        assert f.dynamic_pressure_Pa == pytest.approx(aux[L.A_QBAR], rel=1e-9)


# ---- seeds ------------------------------------------------------------------------------------------
def test_same_seed_same_samples_other_seed_other_samples(cfg):
    a = simulate(cfg, record_sensors=True).flight.frames
    b = simulate(cfg, record_sensors=True).flight.frames
    c = simulate(cfg.replace(**{"sensors.seed": 1}), record_sensors=True).flight.frames
    assert a == b
    assert a[10].imu_specific_force != c[10].imu_specific_force


# ---- sensor faults --------------------------------------------------------------------------------
def _frames(cfg, **over):
    return simulate(cfg.replace(**over), record_sensors=True).flight.frames


def test_sensor_dropout(quiet):
    fr = _frames(
        quiet,
        **{
            "faults.sensor.kind": "dropout",
            "faults.sensor.channel": "imu",
            "faults.sensor.t_start_s": 0.5,
            "faults.sensor.t_end_s": 0.8,
        },
    )
    inside = [f for f in fr if 0.5 <= f.t < 0.8]
    outside = [f for f in fr if not 0.5 <= f.t < 0.8]
    assert inside and all(not f.imu_valid and math.isnan(f.imu_angular_rate[0]) for f in inside)
    assert all(f.imu_valid and math.isfinite(f.imu_angular_rate[0]) for f in outside)


def test_sensor_stuck_holds_the_last_value(quiet):
    fr = _frames(
        quiet,
        **{
            "faults.sensor.kind": "stuck",
            "faults.sensor.channel": "encoder_left",
            "faults.sensor.t_start_s": 0.2,
            "faults.sensor.t_end_s": 1.0,
        },
    )
    before = [f for f in fr if f.t < 0.2][-1].encoder_angle[1]
    inside = {f.encoder_angle[1] for f in fr if 0.2 <= f.t < 1.0}
    assert inside == {before}
    assert next(f for f in fr if f.t >= 1.0).encoder_angle[1] > before + 1.0  # the wing moved on
    clean = _frames(quiet)
    assert [f.encoder_angle[0] for f in fr] == [f.encoder_angle[0] for f in clean]


def test_sensor_bias_step(quiet):
    over = {
        "faults.sensor.kind": "bias_step",
        "faults.sensor.channel": "pressure",
        "faults.sensor.t_start_s": 0.5,
        "faults.sensor.t_end_s": 1.0,
        "faults.sensor.bias": 7.0,
    }
    fr, clean = _frames(quiet, **over), _frames(quiet)
    for f, g in zip(fr, clean, strict=True):
        d = 7.0 if 0.5 <= f.t < 1.0 else 0.0
        assert f.static_pressure_Pa - g.static_pressure_Pa == pytest.approx(d, abs=1e-9)
        assert f.dynamic_pressure_Pa - g.dynamic_pressure_Pa == pytest.approx(d, abs=1e-9)


def test_bias_step_on_a_latch_switch_is_rejected(cfg):
    with pytest.raises(ConfigError, match=r"faults\.sensor\.kind"):
        cfg.replace(**{"faults.sensor.kind": "bias_step", "faults.sensor.channel": "latch_left"})


# ---- actuator and release faults -------------------------------------------------------------------
def _releases(r):
    return {e.wing: e.t for e in r.events if e.kind == "release"}


def test_latency_and_jitter_are_seeded(cfg):
    c = cfg.replace(**{"actuators.latency_s": 0.02, "actuators.jitter_s": 0.01})
    r1, r2 = simulate(c), simulate(c)
    rel = _releases(r1)
    assert rel == _releases(r2)
    for w, t0 in (("left", 0.0), ("right", 1.0)):
        assert t0 + 0.02 <= rel[w] <= t0 + 0.03
    other = _releases(simulate(c.replace(**{"sensors.seed": 5})))
    assert other != rel
    act = ReleaseActuator(c)
    ts = [act.command(ReleaseCommand("right", 0.0))[0][1]]
    assert ts[0] == rel["left"]  # the first draw of the actuator stream


def test_late_release(cfg):
    r = simulate(
        cfg.replace(**{"faults.release_right.kind": "late", "faults.release_right.late_s": 0.3})
    )
    assert _releases(r) == {"left": 0.0, "right": 1.3}
    assert r.t_end == pytest.approx(3.3)


def test_stuck_release_never_frees_the_wing(cfg):
    r = simulate(cfg.replace(**{"faults.release_right.kind": "stuck"}))
    assert _releases(r) == {"left": 0.0}
    assert r.evaluation.status == "failure"
    assert "right wing not locked" in r.evaluation.failure_reason
    assert np.all(r.y[:, L.Y_THETA_B] == 0.0)


def test_weak_spring_scales_t_deploy(cfg):
    c = cfg.replace(
        **{"faults.release_left.kind": "weak_spring", "faults.release_left.spring_fraction": 0.5}
    )
    m, m0 = build_model(c), build_model(cfg)
    o = L.P_HINGE + L.HINGE_STRIDE
    assert m.P[o + L.H_T_DEPLOY] == pytest.approx(0.5 * m0.T_deploy)
    assert m.P[L.P_HINGE + L.H_T_DEPLOY] == m0.T_deploy  # the right spring is untouched
    t = 0.3
    theta = simulate(c).resample(0.1)[1][3, L.Y_THETA_C]
    theta0 = simulate(cfg).resample(0.1)[1][3, L.Y_THETA_C]
    assert theta < theta0  # the weak spring opens the wing more slowly
    assert t > 0


def test_both_at_once(cfg):
    r = simulate(cfg.replace(**{"faults.both_at_once": True}))
    assert _releases(r) == {"left": 0.0, "right": 0.0}


# ---- sequencers ---------------------------------------------------------------------------------------
def _cl(cfg, **over):
    s = ClosedLoop()
    s.reset(cfg.replace(**over) if over else cfg)
    return s


def _frame(t, left_angle=0.0, enc_ok=True, latch=False, latch_ok=True):
    return SensorFrame(
        t,
        encoder_angle=(0.0, left_angle),
        encoder_valid=(True, enc_ok),
        latch_closed=(False, latch),
        latch_valid=(True, latch_ok),
    )


def test_closed_loop_releases_on_the_left_encoder_plus_margin(cfg):
    s = _cl(cfg)
    p = cfg.flight_software.closed_loop
    trig = math.radians(p.trigger_angle_deg)
    out = s.step(_frame(0.0))
    assert out == [ReleaseCommand("left", 0.0)]
    assert s.step(_frame(0.3, trig - 0.01)) == []
    assert s.step(_frame(0.305, trig + 0.01)) == []  # one sample: not yet (debounce)
    assert s.step(_frame(0.31, trig - 0.01)) == []  # the trigger must hold
    assert s.step(_frame(0.315, trig + 0.01)) == []
    out = s.step(_frame(0.32, trig + 0.02))
    assert out == [ReleaseCommand("right", 0.32 + p.margin_s)]
    assert s.step(_frame(0.4, 3.0)) == [] and s.next_action(0.4) == math.inf


def test_closed_loop_uses_the_latch_when_the_encoder_fails_and_times_out(cfg):
    s = _cl(cfg, **{"flight_software.closed_loop.margin_s": 0.0})
    s.step(_frame(0.0))
    s.step(_frame(0.5, 3.0, enc_ok=False, latch=True))
    assert s.step(_frame(0.505, 3.0, enc_ok=False, latch=True)) == [ReleaseCommand("right", 0.505)]
    # fallback timeout: at T_SL + timeout_s whatever the sensors say
    s = _cl(cfg, **{"flight_software.closed_loop.fallback": "timeout"})
    s.step(_frame(0.0))
    out = []
    for k in range(1, 400):
        out += s.step(_frame(k / 200, 0.5, latch=False))
    t_timeout = cfg.deployment.T_SL + cfg.flight_software.closed_loop.timeout_s
    assert out == [ReleaseCommand("right", t_timeout)] and s.reason == "timeout"


def test_closed_loop_never_releases_into_a_left_wing_seen_held(cfg):
    """fallback sensed (the default): a left wing seen short of the trigger (held by the air at
    0.5 rad) is waited for past the timeout, and the right wing follows once it is out; only a
    sequencer blind to the left wing (no valid encoder or latch switch, debounced) falls back to
    the timeout."""
    assert cfg.flight_software.closed_loop.fallback == "sensed"
    p = cfg.flight_software.closed_loop
    t_timeout = cfg.deployment.T_SL + p.timeout_s
    s = _cl(cfg)
    s.step(_frame(0.0))
    out = []
    for k in range(1, 600):  # 3 s held at 0.5 rad: no release
        out += s.step(_frame(k / 200, 0.5))
    assert out == [] and s.next_action(3.0) < math.inf
    trig = math.radians(p.trigger_angle_deg)
    s.step(_frame(3.0, trig + 0.01))
    assert s.step(_frame(3.005, trig + 0.02)) == [ReleaseCommand("right", 3.005 + p.margin_s)]
    assert s.reason == "left wing out"
    # blind: from the timeout, on the debounce_samples-th blind sample
    s = _cl(cfg)
    s.step(_frame(0.0))
    out = []
    for k in range(1, 400):
        blind = k / 200 >= 0.8
        out += s.step(_frame(k / 200, 0.5, enc_ok=not blind, latch_ok=not blind))
    assert out == [ReleaseCommand("right", t_timeout)]
    assert s.reason == "timeout, left wing unseen"
    # one blind sample past the timeout is not blindness yet
    s = _cl(cfg)
    s.step(_frame(0.0))
    out = []
    for k in range(1, 400):
        blind = k == 250
        out += s.step(_frame(k / 200, 0.5, enc_ok=not blind, latch_ok=not blind))
    assert out == []


def test_closed_loop_in_a_full_simulation(cfg):
    c = cfg.replace(**{"flight_software.sequencer": "closed_loop", **QUIET})
    r = simulate(c)
    cmd = next(x for x in r.flight.commands if x["wing"] == "right")
    assert _releases(r)["right"] == pytest.approx(cmd["t"] + c.flight_software.closed_loop.margin_s)
    frames = {f.t: f for f in r.flight.frames}
    trig = math.radians(c.flight_software.closed_loop.trigger_angle_deg)
    assert frames[cmd["t"]].encoder_angle[1] >= trig
    before = [f for f in r.flight.frames if f.t < cmd["t"]][-2]
    assert before.encoder_angle[1] < trig  # the first samples at the trigger, debounced
    # both wings deploy and lock (the verdict is the hinge moment's, as the fixed delay's)
    assert r.evaluation.failure_reason is None and None not in r.evaluation.lock_time.values()
    assert r.summary()["flight_software"]["sequencer"] == "closed_loop"
    # with the left encoder lost it releases on the left latch switch (closed before the timeout)
    lost = c.replace(
        **{
            "faults.sensor.kind": "dropout",
            "faults.sensor.channel": "encoder_left",
            "faults.sensor.t_end_s": 10.0,
        }
    )
    r = simulate(lost)
    cmd = next(x for x in r.flight.commands if x["wing"] == "right")
    assert cmd["t"] < c.deployment.T_SL + c.flight_software.closed_loop.timeout_s
    frames = {f.t: f for f in r.flight.frames}
    assert frames[cmd["t"]].latch_closed[1] and not frames[cmd["t"]].encoder_valid[1]
    assert _releases(r)["right"] == pytest.approx(cmd["t"] + c.flight_software.closed_loop.margin_s)


def test_fixed_delay_issues_exact_times_at_the_last_sample_before(cfg):
    s = FixedDelay()
    s.reset(cfg.replace(**{"deployment.T_SR": 0.0123}))
    assert s.step(SensorFrame(0.0)) == [ReleaseCommand("left", 0.0)]
    assert s.next_action(0.0) == 0.01
    assert s.step(SensorFrame(0.01)) == [ReleaseCommand("right", 0.0123)]
    assert s.next_action(0.01) == math.inf


class _Both(Sequencer):
    needs_sensors = False

    def reset(self, cfg):
        super().reset(cfg)
        self.done = False

    def step(self, frame):
        if self.done:
            return []
        self.done = True
        return [ReleaseCommand("left", frame.t), ReleaseCommand("right", frame.t + 0.5)]


def test_load_sequencer_builtin_module_class_and_errors(cfg, tmp_path, monkeypatch):
    assert isinstance(load_sequencer("fixed"), FixedDelay)
    assert isinstance(load_sequencer("closed_loop"), ClosedLoop)
    (tmp_path / "my_fsw.py").write_text(
        textwrap.dedent(
            """
            from sim_core.interface.sensors import ReleaseCommand
            from sim_core.sequencers import Sequencer

            class Early(Sequencer):
                needs_sensors = False

                def reset(self, cfg):
                    super().reset(cfg)
                    self.sent = False

                def step(self, frame):
                    if self.sent:
                        return []
                    self.sent = True
                    return [ReleaseCommand("left", 0.0), ReleaseCommand("right", 0.6)]
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    r = simulate(cfg.replace(**{"flight_software.sequencer": "my_fsw:Early"}))
    assert _releases(r) == {"left": 0.0, "right": 0.6}
    assert _releases(simulate(cfg, sequencer=_Both())) == {"left": 0.0, "right": 0.5}
    for bad in ("nope", "no_such_module:X", "sim_core.config:Config"):
        with pytest.raises(ConfigError, match=r"flight_software\.sequencer"):
            load_sequencer(bad)
    with pytest.raises(ConfigError, match=r"flight_software\.sequencer"):
        cfg.replace(**{"flight_software.sequencer": "not a spec"})


def test_reads_sensors_without_importing_the_users_module():
    """The simulator node decides whether to publish the sensors from t = 0 by the configured
    name alone: a built-in's needs_sensors, and True for a user's module:Class, never imported."""
    import sys

    assert reads_sensors("fixed") is FixedDelay.needs_sensors is False
    assert reads_sensors("closed_loop") is ClosedLoop.needs_sensors is True
    assert reads_sensors("no_such_fsw_module:Seq") is True
    assert "no_such_fsw_module" not in sys.modules


# ---- scenarios ---------------------------------------------------------------------------------------
def test_scenario_applies_overrides_dispersions_seed_sequencer(cfg, tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(
        "name: gusty\nseed: 7\nsequencer: closed_loop\n"
        "config: {faults: {release_right: {kind: late, late_s: 0.1}}, actuators.latency_s: 0.01}\n"
        "dispersions: {gust: 1.0, pitch: -0.5}\nexpect: {status: success}\n"
    )
    sc = load_scenario(p)
    c = sc.config(cfg)
    assert c.gust.speed_mps == 36.0 and c.dispersions.gust.mean == 36.0
    assert c.initial.pitch_deg == -5.0
    assert c.sensors.seed == 7 and c.flight_software.sequencer == "closed_loop"
    assert c.faults.release_right.kind == "late" and c.actuators.latency_s == 0.01
    assert sc.expect.check({"status": "success", "failure_reason": None}) is None
    bad = sc.expect.check({"status": "failure", "failure_reason": "right wing not locked"})
    assert "expected success" in bad and "right wing not locked" in bad


@pytest.mark.parametrize(
    "text, key",
    [
        ("nam: x", "nam"),
        ("config: {gust.sped: 1}", "gust.sped"),
        ("config: {deployment: {F: -1}}", "deployment.F"),
        ("dispersions: {wind: 1}", "dispersions.wind"),
        ("dispersions: {gust: big}", "dispersions.gust"),
        ("seed: -1", "seed"),
        ("expect: {status: ok}", "expect.status"),
        ("expect: {colour: red}", "expect.colour"),
        ("sequencer: 'bad spec'", "flight_software.sequencer"),
    ],
)
def test_bad_scenarios_name_the_key(cfg, tmp_path, text, key, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text(text + "\n")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_scenario(p).config(cfg)
    assert main(["simulate", "--scenario", str(p)]) == 2
    assert key in capsys.readouterr().err


def test_suite_merges_defaults(cfg, tmp_path):
    p = tmp_path / "suite.yaml"
    p.write_text(
        "defaults: {sequencer: closed_loop, config: {actuators.latency_s: 0.01}, expect: {status: success}}\n"
        "scenarios:\n  - {name: a}\n  - {name: b, config: {actuators: {jitter_s: 0.02}}, expect: {status: failure}}\n"
    )
    a, b = load_suite(p)
    assert a.sequencer == b.sequencer == "closed_loop"
    assert b.overrides == {"actuators.latency_s": 0.01, "actuators.jitter_s": 0.02}
    assert a.expect.status == "success" and b.expect.status == "failure"
    p.write_text("scenarios:\n  - {name: a}\n  - {name: a}\n")
    with pytest.raises(ConfigError, match="repeats"):
        load_suite(p)
    with pytest.raises(ConfigError, match="must be a mapping"):
        scenario_from_dict([1])


def test_scenario_on_the_command_line(tmp_path, capsys):
    p = tmp_path / "s.yaml"
    p.write_text("name: late\nconfig: {faults.release_right.kind: stuck}\n")
    assert main(["simulate", "--scenario", str(p), "--json"]) == 0
    out = capsys.readouterr().out
    assert '"failure"' in out and "right wing not locked" in out
    assert main(["simulate", "--sequencer", "closed_loop", "--json"]) == 0
    assert '"closed_loop"' in capsys.readouterr().out
    # the expected verdict decides the exit code: met 0, not met 1 (naming what differs)
    p.write_text(
        "name: stuck\nconfig: {faults.release_right.kind: stuck}\n"
        "expect: {status: failure, failure_contains: right wing not locked}\n"
    )
    assert main(["simulate", "--scenario", str(p)]) == 0
    assert "expectation met" in capsys.readouterr().err
    p.write_text(
        "name: stuck\nconfig: {faults.release_right.kind: stuck}\nexpect: {status: success}\n"
    )
    assert main(["simulate", "--scenario", str(p)]) == 1
    err = capsys.readouterr().err
    assert "NOT MET" in err and "expected success; got failure" in err


# ---- messages -----------------------------------------------------------------------------------------
def test_sensor_messages_and_back(cfg):
    f = simulate(cfg, record_sensors=True).flight.frames[100]
    msgs = dict(M.sensor_messages(f))
    assert set(msgs) == set(C.SENSOR_TOPICS)
    # REP 103: published in base_link (FLU), the frame's vectors are in A's axes (FRD)
    assert msgs[C.IMU]["header"]["frame_id"] == C.FRAME_BASE_LINK == "base_link"
    sf, om = msgs[C.IMU]["linear_acceleration"], msgs[C.IMU]["angular_velocity"]
    assert (sf["x"], -sf["y"], -sf["z"]) == f.imu_specific_force
    assert (om["x"], -om["y"], -om["z"]) == f.imu_angular_rate
    assert msgs[C.IMU]["orientation_covariance"][0] == -1.0
    back = M.frame_from_messages(
        f.t,
        msgs[C.IMU],
        msgs[C.ENCODERS],
        {w: msgs[C.LATCH[w]] for w in C.WINGS},
        msgs[C.PRESSURE_STATIC],
        msgs[C.PRESSURE_DYNAMIC],
    )
    assert back == f
    lost = SensorFrame(f.t)
    back = M.frame_from_messages(f.t, M.imu(lost), M.encoders(lost))
    assert not back.imu_valid and back.encoder_valid == (False, False)
    assert back.latch_valid == (False, False) and not back.pressure_valid
    assert M.latch(lost, "left") is None


def test_simulate_mcap_writes_the_sensor_topics(cfg, tmp_path):
    pytest.importorskip("mcap")
    from sim_core.recording import write_mcap

    r = simulate(cfg, record_sensors=True)
    try:
        counts = write_mcap(r, tmp_path / "run.mcap")
    except Exception as exc:  # the message definitions come with the ROS message packages
        pytest.skip(f"no message definitions: {exc}")
    n = len(r.flight.frames)
    for topic in C.SENSOR_TOPICS:
        assert counts[topic] == n
    assert C.LOADS == "/truth/loads" and counts[C.LOADS] == n


def test_simulate_mcap_records_the_commands_and_actuations(cfg, tmp_path):
    """An offline recording carries what the flight software did, as the graph records it: each
    command on /deployment/release/<wing> (stamp = commanded time, logged when issued), each
    effective release on /deployment/release_applied/<wing>, the commanded wings in 'finished'."""
    pytest.importorskip("mcap")
    from marsdeploy_tools.recording import read_recording

    from sim_core.recording import write_mcap

    late = cfg.replace(
        **{"actuators.latency_s": 0.03, "faults.release_left.kind": "stuck", "deployment.T_SR": 0.4}
    )
    r = simulate(late)
    assert [c["wing"] for c in r.flight.commands] == ["left", "right"]
    write_mcap(r, tmp_path / "run.mcap")
    rec = read_recording(tmp_path / "run.mcap")
    for c in r.flight.commands:
        (m,) = rec.of(C.RELEASE[c["wing"]])
        assert m.log_ns == round(c["t"] * 1e9)
        assert m.msg.frame_id == c["wing"]
        st = m.msg.stamp
        assert st.sec + st.nanosec * 1e-9 == pytest.approx(c["t_cmd"], abs=1e-9)
    # the stuck left wing was commanded but never freed; the right one 30 ms after its command
    assert rec.topics.get(C.RELEASE_APPLIED["left"]) is None
    (applied,) = rec.of(C.RELEASE_APPLIED["right"])
    st = applied.msg.stamp
    assert st.sec + st.nanosec * 1e-9 == pytest.approx(0.43, abs=1e-9)
    assert rec.event("finished")["commanded"] == ["left", "right"]
    # what the simulator node counts: not the sequencer's commands, not the derived transforms
    assert C.RELEASE["left"] not in rec.event("finished")["published"]


class _Repeating(Sequencer):
    """Commands the left wing again at every sample (a sequencer may; both loops keep the first:
    sequencers.GuardedSequencer)."""

    needs_sensors = True

    def step(self, frame):
        return [ReleaseCommand("left", frame.t)] if frame.t < 0.1 else []


def test_simulate_mcap_records_one_command_per_wing(cfg, tmp_path):
    pytest.importorskip("mcap")
    from marsdeploy_tools.recording import read_recording

    from sim_core.recording import write_mcap

    r = simulate(cfg, sequencer=_Repeating())
    assert [c["t"] for c in r.flight.commands if c["wing"] == "left"] == [0.0]  # repeats dropped
    write_mcap(r, tmp_path / "run.mcap")
    (m,) = read_recording(tmp_path / "run.mcap").of(C.RELEASE["left"])
    assert m.msg.stamp.sec == 0 and m.msg.stamp.nanosec == 0  # the first one


def test_grid_and_montecarlo_take_a_scenario(tmp_path, capsys):
    import json

    p = tmp_path / "s.yaml"
    p.write_text("name: cl\nsequencer: closed_loop\ndispersions: {gust: 1.0}\n")
    grid = ["grid", "--F", "0.7", "--t-sr", "1.0", "--scenario", str(p), "--workers", "1"]
    assert main([*grid, "--out", str(tmp_path / "g"), "--no-report"]) == 0
    assert (
        main(
            [
                "montecarlo",
                "--samples",
                "2",
                "--joint",
                "--scenario",
                str(p),
                "--workers",
                "1",
                "--out",
                str(tmp_path / "m"),
                "--json",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert json.loads(out[out.index("{") :])["samples"] == 2
    from sim_core.robustness.store import Store

    cfg = Store.open_existing(tmp_path / "g").cfg
    assert cfg.flight_software.sequencer == "closed_loop" and cfg.gust.speed_mps == 36.0
    (tmp_path / "bad.yaml").write_text("sequencer: 3\n")
    assert (
        main([*grid[:-4], "--scenario", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "x")])
        == 2
    )
    assert not (tmp_path / "x").exists()
