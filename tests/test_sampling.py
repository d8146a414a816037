"""The graph's published stream evaluates to simulate's verdict: an offline replica of what the
simulator node publishes (ros2_ws/.../simulator_node.py: ``run_scenario``, ``take_commands``,
``apply_due``, ``publish_state``) and what the monitor evaluates (``monitor_node.verdict``, a
RunningExtrema fed a sample at a time), on the example suite's scenarios and three more, against
``simulate``; and the peak hold's pieces (sim_core.evaluation.refined, hold_rows,
interval_extremes, extrema_of, RunningExtrema) by hand-made series.
"""

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from sim_core import DeploymentRun, build_model, load_config, simulate
from sim_core import layout as L
from sim_core.actuators import ReleaseActuator
from sim_core.evaluation import (
    PEAK_HOLD,
    RunningExtrema,
    _with_evaluated,
    aux_series,
    evaluate,
    evaluate_series,
    evaluation_of,
    extrema_of,
    hold_rows,
    interval_extremes,
    live_margins,
    peak,
    refined,
)
from sim_core.flight import run_end
from sim_core.interface import contract as C
from sim_core.interface import names as N
from sim_core.interface.messages import frame_from_messages, sensor_messages
from sim_core.interface.sensors import ReleaseCommand, time_frame
from sim_core.sampling import sample
from sim_core.scenario import load_suite
from sim_core.sensors import SensorModel
from sim_core.sequencers import Sequencer, load_sequencer

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "examples" / "fsil_suite.yaml"
RATE_HZ = 200.0  # the simulator node's default rate_hz
MARGINS = ("load_factor", "hinge_moment", "wing_bending")

# The bound on |graph - simulate| for a margin (N m for the moments, - for the load factor).
# The node steps the same DeploymentRun (advance_to never shortens a step, releases land at their
# own times: the finished run's samples are bit for bit simulate's, asserted below) and each
# published sample's peak hold carries the refined extremes of the integrator's steps
# (evaluation.hold_rows), which the monitor evaluates in place of its 200 Hz samples. So the
# margins are the same numbers, to the rounding of the float operations: FLOAT_TOL. One
# difference is inherent: the node publishes its last sample before it finishes the run, so the
# refinement of the last step before the end time through the end point is in no hold; that
# step's refinement (at most |v''| h^2 / 8, h <= integrator.h_max_s) is added per run
# (end_refinement) and is 0 on every run here (no extreme lies in the last 4 ms).
FLOAT_TOL = 1e-12
# A command's time travels as a whole-nanosecond stamp (marsdeploy_ros.common.stamp) that the
# nodes read back as the double nearest it (common.seconds): a sequencer commanding at times of
# its own (BetweenSamples: frame.t + 2.1 ms) has its wing released at simulate's time exactly,
# like every other case.


def _stamped(t: float) -> float:
    """A sim time as the graph carries it: marsdeploy_ros.common.stamp, then seconds."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return (sec * 1_000_000_000 + nsec) / 1e9


class BetweenSamples(Sequencer):
    """A user's sequencer (reads the sensors, so the run is visited at every sample): each wing
    released between two 200 Hz samples, inside an integrator step."""

    def reset(self, cfg):
        super().reset(cfg)
        self.todo = {"left": (0.01, 0.0021), "right": (cfg.deployment.T_SR - 0.1, 0.0033)}

    def step(self, frame):
        due = [w for w, (t, _) in self.todo.items() if frame.t >= t]
        return [ReleaseCommand(w, frame.t + self.todo.pop(w)[1]) for w in due]


def graph_equivalent(cfg, sequencer: Sequencer | None = None, rate_hz: float = RATE_HZ):
    """The monitor's verdict on the stream the simulator node publishes for ``cfg`` in lockstep
    with the sequencer node (the shipped nodes' logic, step for step; no ROS): the Evaluation
    and the finished DeploymentRun."""
    model = build_model(cfg)
    dep = DeploymentRun(model)
    dt = 1.0 / rate_hz
    actuator = ReleaseActuator(cfg)
    sensors = SensorModel(model)
    seq = sequencer or load_sequencer(cfg.flight_software.sequencer)
    seq.reset(cfg)
    sent: set[str] = set()  # the sequencer node's: one command per wing
    received: dict[str, float] = {}  # /deployment/release/<wing> stamps
    taken: set[str] = set()
    actuations: list[tuple[float, str]] = []
    fsw_times: list[float] = []
    lock_time: dict[str, float | None] = {"right": None, "left": None}  # the monitor's
    failure = None
    t_published = -1.0
    n_events = 0
    times, rows = [], []

    def take_commands():
        for w, t_cmd in received.items():
            if w in taken:
                continue
            taken.add(w)
            t = max(t_cmd, dep.t)
            fsw_times.append(t)
            sensors.note_command(w, t)  # a sensor fault may start on it (as the node does)
            for wing, t_eff in actuator.command(ReleaseCommand(w, t)):
                actuations.append((t_eff, wing))
                fsw_times.append(t_eff)
        actuations.sort()

    def apply_due(t_until):
        while actuations and actuations[0][0] <= t_until + 1e-12:
            t_eff, w = actuations.pop(0)
            if dep.terminated:
                return
            if t_eff > dep.t:
                dep.advance_to(t_eff)
            if dep.release_time[w] is None:
                dep.release(w)

    def flush_events():  # /deployment/events as the monitor reads them
        nonlocal n_events, failure
        for e in dep.events[n_events:]:
            if e.kind == N.LOCK:
                lock_time[e.wing] = e.t
            elif e.kind in N.RUN_ENDING:
                failure = N.failure_text(e.kind, e.detail)
        n_events = len(dep.events)

    k = 0
    while True:
        take_commands()
        apply_due(dep.t)
        y, aux = dep.state()
        frame = sensors.sample(dep.t, y, aux, dep.mode, dep.events) if seq.needs_sensors else None
        between = dep.loads_between(t_published, dep.t)  # publish_state
        t_published = dep.t
        smp = sample(model.P, y, aux, None, cfg.evaluation.load_factor, between)
        times.append(_stamped(dep.t))
        rows.append(list(smp.loads))
        flush_events()
        # the sequencer node on this /clock, from the sensor messages of this time
        t_clock = _stamped(dep.t)
        if frame is None:
            f = time_frame(t_clock)
        else:
            m = dict(sensor_messages(frame))
            f = frame_from_messages(
                t_clock,
                imu_msg=m[C.IMU],
                encoders_msg=m[C.ENCODERS],
                latch_msgs={w: m.get(C.LATCH[w]) for w in C.WINGS},
                static_msg=m[C.PRESSURE_STATIC],
                dynamic_msg=m[C.PRESSURE_DYNAMIC],
            )
        for cmd in seq.step(f):
            if cmd.wing not in sent:
                sent.add(cmd.wing)
                received[cmd.wing] = _stamped(cmd.t)
        take_commands()  # lockstep: this /clock's commands take effect at it
        apply_due(dep.t)
        t_end = run_end(cfg, fsw_times, len(taken) >= len(C.WINGS), dep.terminated)
        if dep.terminated or dep.t >= t_end - 1e-12:
            break
        k += 1
        t_next = min(k * dt, t_end)
        apply_due(t_next - 1e-9)
        flush_events()
        if not dep.terminated:
            dep.advance_to(t_next)
    dep.finish()
    # the finished event: its lock times and failure complete the monitor's
    lock_time.update({w: v for w, v in dep.lock_time.items() if v is not None})
    failure = dep.failure or failure
    series = {n: np.array([r[i] for r in rows]) for i, n in enumerate(C.LOAD_NAMES)}
    t = np.array(times)
    lf = cfg.evaluation.load_factor
    ev = evaluate_series(t, series, cfg.limits, lock_time, dep.t, failure, lf)
    live = live_margins(t, series, cfg.limits, lf)
    # the monitor's way: a sample at a time, the same extremes after every sample (checked at
    # every 50th and the last) and the same verdict, to the bit
    running = RunningExtrema(lf)
    for k, row in enumerate(rows):
        running.add(times[k], dict(zip(C.LOAD_NAMES, row, strict=True)))
        if k % 50 == 0 or k == len(rows) - 1:
            prefix = _with_evaluated({n: v[: k + 1] for n, v in series.items()}, lf)
            assert same_floats(running.extrema(), extrema_of(t[: k + 1], prefix, lf)), k
    monitors = evaluation_of(running.extrema(), cfg.limits, lock_time, dep.t, failure, lf)
    assert same_floats(monitors.to_dict(), ev.to_dict())
    return ev, live, dep


def same_floats(a, b) -> bool:
    """The same nested values and floats, bit for bit (a NaN equal to a NaN), keys in order."""
    return json.dumps(a, allow_nan=True) == json.dumps(b, allow_nan=True)


def end_refinement(result) -> float:
    """How far the refinement of a run's last step before its end time raises (lowers) a held
    series' extreme beyond that step's own value: the one part of simulate's extremes that no
    peak hold of the stream carries (see FLOAT_TOL)."""
    s = _with_evaluated(aux_series(result.aux), result.config.evaluation.load_factor)
    out = 0.0
    for k in PEAK_HOLD:
        for sign in (1.0, -1.0):
            r = sign * refined(result.t, s[k], sign)
            out = max(out, r[-2] - sign * s[k][-2])
    return out


EXTRA = {  # the cases reported beside the suite's
    "gust_36mps": ({"gust.speed_mps": 36.0}, None),
    "user_sequencer_between_samples": ({"deployment.T_SR": 2.0}, BetweenSamples),
    "closed_loop_jitter": (
        {"flight_software.sequencer": "closed_loop", "actuators.jitter_s": 0.01},
        None,
    ),
}
CASES = [s.name for s in load_suite(SUITE)] + list(EXTRA)


def _case(name):
    base = load_config()
    if name in EXTRA:
        over, seq = EXTRA[name]
        return base.replace(**over), seq
    (sc,) = [s for s in load_suite(SUITE) if s.name == name]
    return sc.config(base), None


@pytest.mark.parametrize("name", CASES)
def test_graph_stream_evaluates_to_simulates_verdict(name):
    """Status and failure reason exactly simulate's; release and lock times and the finished
    run's samples bit for bit (a sequencer's own command times included); the margins
    within FLOAT_TOL plus the last step's refinement, the live margins at the end too."""
    cfg, seq = _case(name)
    res = simulate(cfg, sequencer=seq() if seq else None)
    ref = res.evaluation
    ev, live, dep = graph_equivalent(cfg, seq() if seq else None)
    assert ev.status == ref.status
    assert ev.failure_reason == ref.failure_reason
    released = {
        w: next((e.t for e in res.events if e.kind == N.RELEASE and e.wing == w), None)
        for w in N.WING_NAMES
    }
    assert dep.release_time == released
    assert ev.lock_time == ref.lock_time
    t, y, aux, _ = dep.samples()
    assert np.array_equal(t, res.t) and np.array_equal(y, res.y)
    assert np.array_equal(aux, res.aux)
    bound = FLOAT_TOL + end_refinement(res)
    for k in MARGINS:
        assert abs(ev.margins[k] - ref.margins[k]) <= bound, k
        assert abs(live[k] - ref.margins[k]) <= bound, k


# ---- the peak hold's pieces ------------------------------------------------------------------
def test_every_local_extreme_is_refined():
    """Two peaks: the highest sample (1.95 at t = 1) tops a flat one; the other's samples (1.9 at
    t = 4 and 5) sit either side of a higher true peak, 2.0 at t = 4.5. The extreme is the
    refined 2.0, not the refinement of the highest sample alone (1.95)."""
    t = np.arange(7.0)
    v = np.concatenate([[1.94, 1.95, 1.94], 2.0 - 0.4 * (t[3:] - 4.5) ** 2])
    assert v[1] > v[4] == v[5]
    assert peak(t, v) == pytest.approx(2.0)
    assert peak(t, -v, -1.0) == pytest.approx(-2.0)
    r = refined(t, v)
    assert r[0] == v[0] and r[-1] == v[-1]  # the ends are not refined
    assert r[4] == pytest.approx(2.0) and r[5] == pytest.approx(2.0)
    assert r[2] == v[2] and r[3] == v[3]  # not local maxima


def test_refinement_skips_repeated_times():
    """An event point is recorded twice (the cut before the mode switch and the restart after):
    no parabola spans it."""
    t = np.array([0.0, 1.0, 1.0, 2.0])
    v = np.array([0.0, 1.0, 0.5, 0.0])
    assert np.array_equal(refined(t, v), v)


def test_held_blocks_give_the_whole_runs_extremes():
    """A run's samples cut at arbitrary publish times into hold_rows blocks, each from the rows
    recorded by then (an event point's second row recorded after the sample at its time, as a
    release after the lockstep's sample): the extremes of the blocks' refined rows are the
    refined extremes of the whole run, exactly."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 1.0, 400))
    t[100] = t[101]  # an event point: two rows at one time
    aux = np.zeros((len(t), L.N_AUX))
    aux[:, L.A_M_HINGE_B] = np.sin(37.0 * t) * np.exp(-t) + 0.01 * rng.standard_normal(len(t))
    aux[:, L.A_M_HINGE_C] = -np.cos(23.0 * t)
    aux[:, L.A_M_BENDING] = np.sin(51.0 * t)
    aux[:, L.A_M_BENDING][101] = 3.0  # the extreme is the row recorded after its time's sample
    aux[:, L.A_LOAD_FACTOR_AERO] = t * np.cos(9.0 * t)
    whole = evaluate(t, aux, load_config().limits, {}, 1.0).extrema
    assert whole["M_bending"]["max"] == 3.0
    publish = np.sort([*rng.uniform(0.0, 1.0, 60), t[100], t[-1]])
    held = {f"{k}_{m}": [] for k in PEAK_HOLD for m in ("min", "max")}
    t0 = -1.0
    for t1 in publish:
        n = 101 if t1 == t[100] and t0 < t1 else int(np.searchsorted(t, t1, side="right"))
        rows = hold_rows(t[:n], t0, t1)
        for key, v in interval_extremes(t[:n][rows], aux[:n][rows]).items():
            held[key].append(v)
        t0 = t1
    for k in PEAK_HOLD:
        assert np.nanmax(held[f"{k}_max"]) == whole[k]["max"], k
        assert np.nanmin(held[f"{k}_min"]) == whole[k]["min"], k


def test_held_stream_is_evaluated_from_its_holds():
    """A stream whose samples (interpolated points) would read a peak higher than the held steps
    is evaluated from the holds and its last sample alone, and the evaluated load factor's own
    channel (load_factor_aero) gets the held extremes: the verdict's margins are the live ones."""
    lim = load_config().limits
    t = np.array([0.0, 0.005, 0.01, 0.015])
    series = {
        "load_factor": np.array([1.0, 1.0, 1.0, 1.5]),
        "load_factor_aero": np.array([1.0, 1.0, 1.0, 1.5]),
        "M_hinge_B": np.array([0.0, 9.0, 10.0, 0.0]),  # a parabola over these overshoots 10
        "M_hinge_C": np.zeros(4),
        "M_bending": np.zeros(4),
        "load_factor_min": np.array([1.0, 1.0, -2.5, 1.0]),
        "load_factor_max": np.array([1.0, 4.0, 1.0, 1.0]),
        "hinge_moment_min": np.zeros(4),
        "hinge_moment_max": np.array([0.0, 9.5, 10.0, 3.0]),
        "M_bending_min": np.zeros(4),
        "M_bending_max": np.array([0.0, 0.0, 0.0, math.nan]),  # an empty block
    }
    ev = evaluate_series(t, series, lim, {"right": 1.0, "left": 0.5}, 0.015)
    assert ev.extrema["hinge_moment"]["max"] == 10.0
    assert ev.extrema["load_factor_aero"] == {"min": -2.5, "max": 4.0}
    assert ev.margins["load_factor"] == pytest.approx(min(-2.5 + 3.0, 5.0 - 4.0))
    assert ev.margins == live_margins(t, series, lim)
    series["load_factor"] = series["load_factor_aero"] = np.array([1.0, 1.0, 1.0, 5.5])
    assert evaluate_series(t, series, lim, {}, 0.015).extrema["load_factor"]["max"] == 5.5


def test_running_extrema_are_the_whole_series_extrema_after_every_sample():
    """RunningExtrema, fed a sample at a time, gives extrema_of over the samples so far after each
    one, bit for bit: on random series with peaks between samples, plateaus (ties), repeated
    times, NaN samples and empty hold blocks (NaN companions), for each load-factor choice."""
    rng = np.random.default_rng(20261224)
    for trial in range(40):
        n = int(rng.integers(1, 60))
        t = np.cumsum(rng.choice([0.0, 0.005, 0.005, 0.0037], size=n))  # repeats now and then
        base = {
            name: np.round(np.sin(rng.uniform(1, 40) * t + rng.uniform(0, 6)) * 10, 1)
            for name in ("load_factor", "load_factor_aero", "load_factor_accel", "M_hinge_B")
        }
        base["M_hinge_C"] = -np.abs(rng.normal(size=n))
        base["M_bending"] = rng.normal(size=n)
        for k in PEAK_HOLD:
            lo = rng.normal(size=n) - 3.0
            hi = rng.normal(size=n) + 3.0
            empty = rng.random(n) < (0.3 if trial % 5 else 1.0)  # every fifth: no hold at all
            lo[empty], hi[empty] = math.nan, math.nan
            base[f"{k}_min"], base[f"{k}_max"] = lo, hi
        if trial % 7 == 3:
            base["M_bending"][rng.integers(n)] = math.nan  # a NaN sample: the extreme is NaN
        lf = ("aero_normal", "accelerometer", "aero_lift")[trial % 3]
        running = RunningExtrema(lf)
        for k in range(n):
            running.add(float(t[k]), {name: float(v[k]) for name, v in base.items()})
            prefix = _with_evaluated({name: v[: k + 1] for name, v in base.items()}, lf)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # nanmin of an all-NaN hold
                whole = extrema_of(t[: k + 1], prefix, lf)
            assert same_floats(running.extrema(), whole), (trial, k)
    with pytest.raises(ValueError, match="no samples"):
        RunningExtrema().extrema()
    running = RunningExtrema()
    running.add(0.0, {"load_factor": 1.0, "M_hinge_B": 0.0, "M_hinge_C": 0.0})
    with pytest.raises(ValueError, match="sample 1 names"):
        running.add(0.005, {"load_factor": 1.0, "M_hinge_B": 0.0, "M_hinge_C": 0.0, "h": 1.0})


def test_loads_are_held_only_up_to_the_current_time(cfg):
    dep = DeploymentRun(build_model(cfg))
    dep.release("left")
    dep.advance_to(0.01)
    block = dep.loads_between(-1.0, 0.01)
    assert block.t[0] == 0.0 and block.t[-1] <= 0.01 and len(block.t) == len(block.aux)
    with pytest.raises(ValueError, match=r"t=0\.02"):
        dep.loads_between(0.01, 0.02)


def test_offline_recording_verdict_is_simulates(cfg, tmp_path):
    """``simulate --mcap`` writes the verdict a monitor gives its stream: simulate's margins."""
    pytest.importorskip("mcap")
    import json

    from marsdeploy_tools.recording import read_recording

    from sim_core.recording import write_mcap

    r = simulate(cfg)
    write_mcap(r, tmp_path / "run.mcap")
    (m,) = read_recording(tmp_path / "run.mcap").of(C.VERDICT)
    v = json.loads(m.msg.data)
    assert v["status"] == r.evaluation.status
    for k in MARGINS:
        assert abs(v["margins"][k] - r.evaluation.margins[k]) <= FLOAT_TOL, k
