"""Reference path: the same right-hand side integrated by scipy's DOP853, for accuracy checks.

Segments run between the scheduled releases; lock and contact are terminal ``solve_ivp`` events
(located by scipy on its dense output), after which the hinge mode switches and a new segment
starts. Samples are scipy's accepted steps plus the event points, with the loads evaluated there,
so the evaluation is the same as for the ABM path.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from . import layout as L
from .deployment import Event
from .dynamics import WORK_SIZE, contact_gap, rhs
from .evaluation import evaluate
from .model import Model, initial_state


def simulate_reference(model: Model, rtol: float | None = None, atol: float | None = None):
    """Run the model's deployment with DOP853; returns a SimulationResult."""
    from .simulation import SimulationResult, end_time

    cfg = model.config
    if cfg.hinges.lock.model == "kinematic":
        from .config import ConfigError

        raise ConfigError("integrator.method dop853 does not model hinges.lock.model kinematic "
                          "(a plastic impact); use abm")  # fmt: skip
    it = cfg.integrator
    rtol = it.rtol if rtol is None else rtol
    atol = it.atol if atol is None else atol
    t_end = end_time(cfg)
    P, plates, table = model.P, model.plates, model.table
    work = np.empty(WORK_SIZE)
    mode = np.full(2, L.MODE_HELD, dtype=np.int64)
    f = np.empty(L.N_STATE)
    aux = np.empty(L.N_AUX)

    def fun(_t, y):
        out = np.empty(L.N_STATE)
        rhs(y, mode, P, plates, table, out, aux, work)
        return out

    def lock_event(j):
        def ev(_t, y):
            return y[L.Y_THETA_B + j] - np.pi

        ev.terminal = True
        ev.direction = 1
        return ev

    def contact_event(_t, y):
        return contact_gap(y, P)

    contact_event.terminal = True
    contact_event.direction = -1

    ts, ys, auxs, modes = [], [], [], []

    def record(t, y):
        a = np.empty(L.N_AUX)
        rhs(y, mode, P, plates, table, f, a, work)
        ts.append(t)
        ys.append(y.copy())
        auxs.append(a)
        modes.append(mode.copy())

    d = cfg.deployment
    releases = sorted([(d.T_SL, 1), (d.T_SR, 0)])
    lock_time: dict[str, float | None] = {"right": None, "left": None}
    events: list[Event] = []
    failure = None
    wall0 = time.perf_counter()
    t, y = 0.0, initial_state(model)
    record(t, y)
    names = ("right", "left")
    while failure is None and t < t_end - 1e-12:
        while releases and releases[0][0] <= t + 1e-12:
            _, j = releases.pop(0)
            mode[j] = L.MODE_FREE
            events.append(Event(t, "release", names[j]))
            record(t, y)
        t_next = min([r[0] for r in releases] + [t_end])
        evs = [lock_event(j) for j in range(2) if mode[j] == L.MODE_FREE]
        which = [j for j in range(2) if mode[j] == L.MODE_FREE]
        if P[L.P_CONTACT_ON] > 0.5:
            evs.append(contact_event)
        sol = solve_ivp(fun, (t, t_next), y, method="DOP853", rtol=rtol, atol=atol,
                        max_step=it.h_max_s, first_step=it.h_init_s, events=evs or None)  # fmt: skip
        if sol.status == -1:
            failure = f"numerical divergence ({sol.message})"
            events.append(Event(float(sol.t[-1]), "diverged", None, failure))
        for k in range(1, len(sol.t)):
            record(float(sol.t[k]), sol.y[:, k])
        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status == 1:
            for k, te in enumerate(sol.t_events):
                if len(te) == 0:
                    continue
                if k < len(which):
                    j = which[k]
                    lock_time[names[j]] = t
                    events.append(Event(t, "lock", names[j]))
                    mode[j] = L.MODE_LOCKED
                    record(t, y)
                else:
                    failure = "wing contact: right wing tip touched the left wing"
                    events.append(Event(t, "contact", None, "right wing tip touched the left wing"))
    wall = time.perf_counter() - wall0
    aux_arr = np.array(auxs)
    ev = evaluate(np.array(ts), aux_arr, cfg.limits, lock_time, t_end, failure,
                  cfg.evaluation.load_factor)  # fmt: skip
    return SimulationResult(model, np.array(ts), np.array(ys), aux_arr, np.array(modes), events,
                            ev, t_end, wall)  # fmt: skip
