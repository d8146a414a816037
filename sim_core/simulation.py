"""One-call simulation of a deployment and its result (time series, events, evaluation)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import fpmath
from . import integrator as I
from . import layout as L
from .config import Config
from .deployment import DeploymentRun, Event
from .dynamics import WORK_SIZE, body_states, rhs
from .evaluation import (
    AUX_SERIES,
    LOAD_FACTOR_SERIES,
    Evaluation,
    evaluate,
    hinge_moment_series,
    wing_end_state,
)
from .flight import FlightLog, fsil_active, run_flight
from .interface.names import BODY_NAMES, RELEASE, WING_NAMES
from .model import Model, build_model
from .sequencers import Sequencer


def end_time(cfg: Config) -> float:
    """The run's end: the last release plus the paper's 2 s (Sec. 5.3), s."""
    d = cfg.deployment
    return max(d.T_SL, d.T_SR) + cfg.simulation.duration_after_last_release_s


def with_design(cfg: Config, F: float | None = None, T_SR: float | None = None) -> Config:
    """The config with the design variables F and T_SR replaced (validated)."""
    over = {}
    if F is not None:
        over["deployment.F"] = F
    if T_SR is not None:
        over["deployment.T_SR"] = T_SR
    return cfg.replace(**over) if over else cfg


@dataclass
class SimulationResult:
    """Samples at every accepted integrator step and event point, plus the evaluation."""

    model: Model
    t: np.ndarray  # (n,) s
    y: np.ndarray  # (n, 17) state, layout.Y_*
    aux: np.ndarray  # (n, layout.N_AUX) loads, layout.A_*
    mode: np.ndarray  # (n, 2) hinge modes of the segment that starts at each sample
    events: list[Event]
    evaluation: Evaluation
    t_end: float
    wall_time: float  # s
    extra: dict = field(default_factory=dict)
    flight: FlightLog | None = None  # the sequencer's commands, releases and sensor frames

    @property
    def config(self) -> Config:
        return self.model.config

    def summary(self) -> dict:
        """The JSON summary printed by ``simulate --json``."""
        d = self.evaluation.to_dict()
        d.update(
            {
                "F": self.config.deployment.F,
                "T_SR": self.config.deployment.T_SR,
                "T_SL": self.config.deployment.T_SL,
                "T_deploy_Nm": self.model.T_deploy,
                "sim_time": float(self.t[-1]) if len(self.t) else 0.0,
                "t_end": self.t_end,
                "wall_time": self.wall_time,
                "steps": len(self.t),
                "method": self.config.integrator.method,
                "events": [
                    {"t": e.t, "kind": e.kind, "wing": e.wing, "detail": e.detail}
                    for e in self.events
                ],
            }
        )
        if self.flight is not None and fsil_active(self.config):
            d["flight_software"] = {
                "sequencer": self.config.flight_software.sequencer,
                **self.flight.to_dict(),
            }
        return d

    def release_times(self) -> dict[str, float | None]:
        """When each wing's hinge was released in the run (s; None: never), whatever the
        configured schedule said: the sequencer's command after the actuator and any fault."""
        out: dict[str, float | None] = dict.fromkeys(WING_NAMES)
        for ev in self.events:
            if ev.kind == RELEASE and ev.wing in out and out[ev.wing] is None:
                out[ev.wing] = ev.t
        return out

    def resample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, y, aux) at a fixed interval dt (s); dt = 0 returns the samples themselves.

        Each point is one RK4 step from the last sample at or before it, in that sample's hinge
        mode (the dense output used everywhere in sim_core).
        """
        if dt <= 0:
            return self.t, self.y, self.aux
        t_last = float(self.t[-1])
        tk = np.arange(0.0, t_last + 1e-9, dt)
        if tk[-1] < t_last - 1e-9:
            tk = np.append(tk, t_last)
        m = self.model
        n = L.N_STATE
        ys = np.empty((len(tk), n))
        auxs = np.empty((len(tk), L.N_AUX))
        work = np.empty(WORK_SIZE)
        ks = [np.empty(n) for _ in range(5)]
        f = np.empty(n)
        idx = np.searchsorted(self.t, tk, side="right") - 1
        for k, (t, i) in enumerate(zip(tk, idx, strict=True)):
            i = max(int(i), 0)
            mode = self.mode[i]
            h = t - self.t[i]
            if h <= 0:
                ys[k] = self.y[i]
            else:
                I.rk4_step(self.y[i], h, mode, m.P, m.plates, m.table, work, ys[k], *ks)
            rhs(ys[k], mode, m.P, m.plates, m.table, f, auxs[k], work)
        return tk, ys, auxs

    def timeseries(self, dt: float | None = None) -> dict[str, np.ndarray]:
        """Named columns for ``timeseries.csv`` at ``output.dt_s`` by default (units in
        docs/commands.md, "File formats")."""
        dt = self.config.output.dt_s if dt is None else dt
        t, y, aux = self.resample(dt)
        return timeseries_columns(self.model, t, y, aux)


def euler_angles(q: np.ndarray) -> np.ndarray:
    """(phi, theta, psi) in deg, Z-Y-X sequence, of body-to-inertial quaternions (n, 4).

    The inertial reference is the paper's (X0 down, Y0 east, Z0 south): all angles are zero
    nose down with the upper surface facing north.
    """
    out = np.empty((q.shape[0], 3))
    _euler_rad(np.ascontiguousarray(q, dtype=float), out)
    return np.degrees(out)


@njit(cache=True)
def _euler_rad(q, out):
    """euler_angles in rad, with sim_core.fpmath's functions (the same bits on every CPU)."""
    for k in range(q.shape[0]):
        w, x, y, z = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        out[k, 0] = fpmath.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        s = min(1.0, max(-1.0, 2 * (w * y - z * x)))
        out[k, 1] = fpmath.atan2(s, math.sqrt((1.0 - s) * (1.0 + s)))  # asin(s)
        out[k, 2] = fpmath.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def timeseries_columns(model: Model, t: np.ndarray, y: np.ndarray, aux: np.ndarray) -> dict:
    """Column dict of the documented time-series format."""
    cols: dict[str, np.ndarray] = {"t": t}
    bs = np.empty((len(t), 3, 13))
    for k in range(len(t)):
        body_states(y[k], model.P, bs[k])
    for i, b in enumerate(BODY_NAMES):
        for c, name in enumerate(
            ["px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz"]
        ):
            cols[f"{b}_{name}"] = bs[:, i, c]
    cols["theta_B"] = np.degrees(y[:, L.Y_THETA_B])
    cols["theta_C"] = np.degrees(y[:, L.Y_THETA_C])
    cols["thetadot_B"] = np.degrees(y[:, L.Y_THETADOT_B])
    cols["thetadot_C"] = np.degrees(y[:, L.Y_THETADOT_C])
    cols["M_hinge_B"] = aux[:, L.A_M_HINGE_B]
    cols["M_hinge_C"] = aux[:, L.A_M_HINGE_C]
    cols["hinge_moment"] = hinge_moment_series(aux)
    cols["load_factor"] = aux[
        :, AUX_SERIES[LOAD_FACTOR_SERIES[model.config.evaluation.load_factor]]
    ]
    cols["load_factor_accel"] = aux[:, L.A_LOAD_FACTOR_ACCEL]
    cols["load_factor_aero"] = aux[:, L.A_LOAD_FACTOR_AERO]
    cols["load_factor_lift"] = aux[:, L.A_LOAD_FACTOR_LIFT]
    cols["M_bending"] = aux[:, L.A_M_BENDING]
    cols["F_ZAw"] = aux[:, L.A_F_ZAW]
    cols["h"] = aux[:, L.A_HEIGHT]
    cols["airspeed"] = aux[:, L.A_AIRSPEED]
    cols["alpha_A"] = aux[:, L.A_ALPHA]
    cols["beta_A"] = aux[:, L.A_BETA]
    eul = euler_angles(bs[:, 0, 6:10])
    cols["phi"], cols["theta"], cols["psi"] = eul[:, 0], eul[:, 1], eul[:, 2]
    return cols


def run_deployment(model: Model) -> DeploymentRun:
    """Drive a DeploymentRun through the config's release schedule to the end time."""
    d = model.config.deployment
    dep = DeploymentRun(model)
    t_end = end_time(model.config)
    for t_rel, wing in sorted([(d.T_SL, "left"), (d.T_SR, "right")]):
        dep.advance_to(t_rel)
        dep.release(wing)
    dep.advance_to(t_end)
    dep.finish()
    return dep


def simulate(
    config: Config,
    F: float | None = None,
    T_SR: float | None = None,
    *,
    record_sensors: bool = False,
    sequencer: Sequencer | None = None,
) -> SimulationResult:
    """Run one deployment with the design variables F and T_SR (defaults from the config), with
    the stepper ``integrator.method`` names (ABM PECE or DOP853) at its tolerances, under the
    release sequencer ``flight_software.sequencer`` (or ``sequencer``); ``record_sensors`` keeps
    every sensor frame in ``result.flight.frames`` (``simulate --mcap`` writes them)."""
    cfg = with_design(config, F, T_SR)
    return simulate_model(build_model(cfg), record_sensors=record_sensors, sequencer=sequencer)


def simulate_model(
    model: Model, *, record_sensors: bool = False, sequencer: Sequencer | None = None
) -> SimulationResult:
    """Run the deployment of a built model (its config's design, sequencer, stepper) through the
    offline flight-software loop (:func:`sim_core.flight.run_flight`)."""
    cfg = model.config
    wall0 = time.perf_counter()
    dep, log = run_flight(model, sequencer, record_sensors)
    t, y, aux, mode = dep.samples(copy=False)  # the run is finished: its record is the result's
    t_end = log.t_end
    ev = evaluate(
        *(t, aux, cfg.limits, dep.lock_time, t_end, dep.failure, cfg.evaluation.load_factor),
        wing_end=wing_end_state(y[-1], dep.release_time),
        cause_rule=cfg.evaluation.failure_cause,
    )
    wall = time.perf_counter() - wall0
    return SimulationResult(model, t, y, aux, mode, dep.events, ev, t_end, wall, flight=log)
