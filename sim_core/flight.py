"""The offline flight-software loop: a sequencer, the sensors and the release actuator around one
:class:`~sim_core.deployment.DeploymentRun` (docs/fsil.md, "Sequencer interface").

At each sensor sample time (``k / sensors.rate_hz``) the loop advances the run, samples the
sensors (only when the sequencer needs them or they are recorded), steps the sequencer, passes
its commands through the actuator and releases each wing at its effective time (advance to it,
then release). A sequencer that needs no sensors is visited only at its ``next_action`` times.
Because ``DeploymentRun.advance_to`` never shortens a step, visiting the run more often does not
change its trajectory: with the fixed sequencer, no latency and no faults the run is exactly
``simulation.run_deployment``'s.

The run ends ``simulation.duration_after_last_release_s`` after the last release or command, and
not before the configured schedule's end (max(T_SL, T_SR) + that duration, the paper's window);
while a wing has not been commanded it runs to ``flight_software.max_time_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .actuators import ReleaseActuator
from .deployment import DeploymentRun
from .interface.names import WING_NAMES
from .interface.sensors import SensorFrame, time_frame
from .model import Model
from .sensors import SensorModel
from .sequencers import (
    GuardedSequencer,
    Sequencer,
    load_guarded,
    sample_index_after,
    sample_time,
)


@dataclass
class FlightLog:
    """What the flight software did: the sensor frames (when sampled), the commands and the
    releases they caused."""

    frames: list[SensorFrame] = field(default_factory=list)
    commands: list[dict] = field(default_factory=list)  # {"t", "wing", "t_cmd"}: issued at t
    actuations: list[dict] = field(default_factory=list)  # {"t", "wing"}: effective release
    t_end: float = 0.0

    def to_dict(self) -> dict:
        return {"commands": self.commands, "actuations": self.actuations, "t_end": self.t_end}


def fsil_active(cfg) -> bool:
    """True when the run departs from the paper's schedule: another sequencer, an actuator delay
    or a fault (the summary then reports the flight software's commands and releases)."""
    f = cfg.faults
    return (
        cfg.flight_software.sequencer != "fixed"
        or cfg.actuators.latency_s > 0
        or cfg.actuators.jitter_s > 0
        or f.both_at_once
        or f.sensor.kind != "none"
        or f.release_right.kind != "none"
        or f.release_left.kind != "none"
    )


def run_end(cfg, times: list[float], all_commanded: bool, terminated: bool) -> float:
    """The end time of a run so far (s): ``simulation.duration_after_last_release_s`` after the
    last command or release (``times``), not before the configured schedule's end, and
    ``flight_software.max_time_s`` at least while a wing has not been commanded (and the run
    goes on). The one rule of the offline loop and the graph's simulator node."""
    d = cfg.deployment
    dur = cfg.simulation.duration_after_last_release_s
    end = max(max(d.T_SL, d.T_SR) + dur, max(times) + dur if times else 0.0)
    if not all_commanded and not terminated:
        return max(end, cfg.flight_software.max_time_s)
    return end


def run_flight(
    model: Model, sequencer: Sequencer | None = None, record_sensors: bool = False
) -> tuple[DeploymentRun, FlightLog]:
    """Run the deployment under the sequencer (default: ``flight_software.sequencer``), guarded
    (``sequencers.GuardedSequencer``): a sequencer that raises, or issues a command that cannot
    be carried out (an unknown wing, a time that is not finite, before its frame or after
    ``flight_software.max_time_s``), ends the run with a SequencerError naming it."""
    cfg = model.config
    if sequencer is None:
        seq = load_guarded(cfg.flight_software.sequencer)
    else:
        seq = GuardedSequencer(
            sequencer, f"{type(sequencer).__module__}:{type(sequencer).__name__}"
        )
    seq.reset(cfg)
    act = ReleaseActuator(cfg)
    sensing = seq.needs_sensors or record_sensors
    sensors = SensorModel(model) if sensing else None
    rate = cfg.sensors.rate_hz
    dep = DeploymentRun(model)
    log = FlightLog()
    pending: list[tuple[float, str]] = []
    times: list[float] = []

    def horizon() -> float:
        return run_end(cfg, times, len(act.commanded) >= len(WING_NAMES), dep.terminated)

    k = 0
    t_v = 0.0
    while True:
        t_end = horizon()
        while pending and pending[0][0] <= min(t_v, t_end):
            te, w = pending.pop(0)
            dep.advance_to(te)
            dep.release(w)
            log.actuations.append({"t": te, "wing": w})
        if t_v > t_end or dep.terminated:
            break
        dep.advance_to(t_v)
        if dep.terminated:
            break
        if sensing:
            y, aux = dep.state()
            frame = sensors.sample(t_v, y, aux, dep.mode, dep.events)
            log.frames.append(frame)
        else:
            frame = time_frame(t_v)
        for c in seq.step(frame):
            log.commands.append({"t": t_v, "wing": c.wing, "t_cmd": c.t})
            times.append(c.t)
            if sensors is not None:  # a sensor fault may start on the command
                sensors.note_command(c.wing, c.t)
            for w, te in act.command(c):
                pending.append((te, w))
                times.append(te)
            pending.sort()
        if not record_sensors and seq.next_action(t_v) == math.inf:
            break  # the sequencer is done: no more samples are needed
        if sensing:
            k = sample_index_after(t_v, rate)
            t_v = sample_time(k, rate)
        else:
            nxt = seq.next_action(t_v)
            t_v = nxt if nxt > t_v else sample_time(sample_index_after(t_v, rate), rate)
    t_end = horizon()
    while pending and pending[0][0] <= t_end and not dep.terminated:
        te, w = pending.pop(0)
        dep.advance_to(te)
        dep.release(w)
        log.actuations.append({"t": te, "wing": w})
    dep.advance_to(max(t_end, dep.t))
    dep.finish()
    log.t_end = t_end
    return dep, log


def frames_array(frames: list[SensorFrame]) -> dict[str, np.ndarray]:
    """The frames as named columns (time series of every channel)."""
    return {
        "t": np.array([f.t for f in frames]),
        "specific_force": np.array([f.imu_specific_force for f in frames]),
        "angular_rate": np.array([f.imu_angular_rate for f in frames]),
        "imu_valid": np.array([f.imu_valid for f in frames]),
        "encoder": np.array([f.encoder_angle for f in frames]),
        "encoder_valid": np.array([f.encoder_valid for f in frames]),
        "latch": np.array([f.latch_closed for f in frames]),
        "latch_valid": np.array([f.latch_valid for f in frames]),
        "static_pressure": np.array([f.static_pressure_Pa for f in frames]),
        "dynamic_pressure": np.array([f.dynamic_pressure_Pa for f in frames]),
        "pressure_valid": np.array([f.pressure_valid for f in frames]),
    }
