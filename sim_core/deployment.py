"""The stepping interface: advance to a time, release a wing now, read the state and loads.

:class:`Deployment` drives the compiled ABM integrator and handles events exactly:

* releases are commands that take effect at the current time (the time last advanced to);
* a free wing reaching 180 deg (lock) and right-tip / left-wing contact are state events, located
  by root-finding on the cubic Hermite interpolant of the step in which they occur;
* at an event (and at a release inside the last step) the integrator returns to the start of
  that step, takes one RK4 step to the event time, switches the hinge mode and restarts.

``advance_to`` never shortens a step to land on the requested time; it interpolates instead, so
the trajectory does not depend on how often a caller looks at it. :func:`sim_core.simulate` uses
this same object, which is why the one-call and the stepped runs agree step for step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from . import integrator as I
from . import layout as L
from .dynamics import W_MASS, WORK_SIZE, contact_gap, rhs
from .model import Model, build_model, initial_state

WINGS = {"right": 0, "left": 1}
_INITIAL_CAPACITY = 2048


@dataclass(frozen=True)
class Event:
    """Something that happened at a sim time: a release, a lock, contact or a failure."""

    t: float  # s
    kind: str  # "release", "lock", "contact", "diverged"
    wing: str | None = None  # "right", "left" or None
    detail: str = ""


class Deployment:
    """One deployment, advanced by the caller. Times in seconds of sim time from the drop."""

    def __init__(self, model: Model):
        self.model = model
        it = model.config.integrator
        self.rtol, self.atol = it.rtol, it.atol
        self.h_min, self.h_max, self.h_init = it.h_min_s, it.h_max_s, it.h_init_s
        n = L.N_STATE
        self.mode = np.full(2, L.MODE_HELD, dtype=np.int64)
        self.y = initial_state(model)
        self.y_prev = self.y.copy()
        self.Fh = np.zeros((I.N_HIST, n))
        self.aux = np.zeros(L.N_AUX)
        self.st = np.zeros(3)
        self.ist = np.zeros(2, dtype=np.int64)
        self._work = np.empty(WORK_SIZE)
        self._f = np.empty(n)
        self._buf_t = np.empty(_INITIAL_CAPACITY)
        self._buf_y = np.empty((_INITIAL_CAPACITY, n))
        self._buf_aux = np.empty((_INITIAL_CAPACITY, L.N_AUX))
        self._buf_mode = np.empty((_INITIAL_CAPACITY, 2), dtype=np.int64)
        self.t = 0.0  # the time the caller has advanced to
        self.events: list[Event] = []
        self.lock_time: dict[str, float | None] = {"right": None, "left": None}
        self.release_time: dict[str, float | None] = {"right": None, "left": None}
        self.failure: str | None = None  # set when the run cannot go on (contact, divergence)
        self._pending = False  # the last step holds an event not yet processed
        self._restart(0.0, self.y)

    @classmethod
    def from_config(cls, config) -> Deployment:
        return cls(build_model(config))

    # ---- public interface -----------------------------------------------------------------
    @property
    def terminated(self) -> bool:
        return self.failure is not None

    def advance_to(self, t: float) -> None:
        """Integrate until sim time t (s); events on the way are handled. No-op once failed."""
        if t < self.t:
            raise ValueError(f"cannot advance backwards: t={t} < current {self.t}")
        while not self.terminated:
            if self._pending:
                t_e = self._locate_event()
                if t_e > t:
                    break
                self._process_event(t_e)
                continue
            if self.st[I.S_T] >= t:
                break
            code = I.run(
                self.st, self.ist, self.y, self.y_prev, self.Fh, self.aux, self.mode,
                self.model.P, self.model.plates, self.model.table, self.rtol, self.atol,
                self.h_min, self.h_max, self.h_init, t, self._buf_t, self._buf_y, self._buf_aux,
                self._buf_mode,
            )  # fmt: skip
            if code == I.BUFFER_FULL:
                self._grow()
            elif code == I.EVENT:
                self._pending = True
            elif code == I.DIVERGED:
                self._fail(self.st[I.S_T], "numerical divergence (non-finite state or step "
                           f"below h_min at h={self.st[I.S_H]:.3g} s)")  # fmt: skip
            elif code == I.SINGULAR:
                self._fail(self.st[I.S_T], "numerical divergence (mass matrix not positive "
                           "definite)")  # fmt: skip
        self.t = t if not self.terminated else min(t, self.st[I.S_T])

    def release(self, wing: str) -> float:
        """Release a folded wing ("right" or "left") at the current time; returns that time."""
        if wing not in WINGS:
            raise ValueError(f"wing must be 'right' or 'left', got {wing!r}")
        j = WINGS[wing]
        if self.terminated or self.mode[j] != L.MODE_HELD:
            return self.t
        self._cut_to(self.t)
        self._switch(j, L.MODE_FREE)
        self.release_time[wing] = self.t
        self.events.append(Event(self.t, "release", wing))
        return self.t

    def finish(self) -> None:
        """End the run at the current time: drop any integration beyond it."""
        if not self.terminated:
            self._cut_to(self.t)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(y, aux) at the current time: the state vector and the loads (layout.A_*)."""
        t_int = self.st[I.S_T]
        if t_int == self.t or self.terminated:
            return self.y.copy(), self.aux.copy()
        y = self._rk4_from_prev(self.t)
        aux = np.empty(L.N_AUX)
        rhs(y, self.mode, self.model.P, self.model.plates, self.model.table, self._f, aux,
            self._work)  # fmt: skip
        return y, aux

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every accepted step and event point so far: (t, y, aux, mode) up to the current time."""
        n = int(self.ist[I.I_NBUF])
        t = self._buf_t[:n]
        keep = t <= self.t + 1e-12
        return (t[keep].copy(), self._buf_y[:n][keep].copy(), self._buf_aux[:n][keep].copy(),
                self._buf_mode[:n][keep].copy())  # fmt: skip

    def loads_between(self, t0: float, t1: float) -> np.ndarray:
        """The loads (layout.A_*) of the accepted steps and event points with t0 < t <= t1."""
        n = int(self.ist[I.I_NBUF])
        t = self._buf_t[:n]
        i0 = int(np.searchsorted(t, t0, side="right"))
        i1 = int(np.searchsorted(t, t1 + 1e-12, side="right"))
        return self._buf_aux[i0:i1].copy()

    # ---- internals ------------------------------------------------------------------------
    def _append(self, t: float, y: np.ndarray, aux: np.ndarray) -> None:
        if self.ist[I.I_NBUF] >= self._buf_t.shape[0]:
            self._grow()
        b = int(self.ist[I.I_NBUF])
        self._buf_t[b] = t
        self._buf_y[b] = y
        self._buf_aux[b] = aux
        self._buf_mode[b] = self.mode
        self.ist[I.I_NBUF] = b + 1

    def _grow(self) -> None:
        cap = 2 * self._buf_t.shape[0]
        n = int(self.ist[I.I_NBUF])

        def grown(a):
            out = np.empty((cap, *a.shape[1:]), dtype=a.dtype)
            out[:n] = a[:n]
            return out

        self._buf_t, self._buf_y = grown(self._buf_t), grown(self._buf_y)
        self._buf_aux, self._buf_mode = grown(self._buf_aux), grown(self._buf_mode)

    def _eval(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = np.empty(L.N_STATE)
        aux = np.empty(L.N_AUX)
        if rhs(y, self.mode, self.model.P, self.model.plates, self.model.table, f, aux,
               self._work):  # fmt: skip
            raise FloatingPointError("mass matrix not positive definite")
        return f, aux

    def _restart(self, t: float, y: np.ndarray) -> None:
        """Start the multistep method afresh at (t, y) in the current mode."""
        f, aux = self._eval(y)
        self.y[:] = y
        self.y_prev[:] = y
        self.Fh[:] = 0.0
        self.Fh[0] = f
        self.aux[:] = aux
        self.st[:] = (t, self.h_init, t)
        self.ist[I.I_NVALID] = 1
        self._append(t, y, aux)

    def _rk4_from_prev(self, t: float) -> np.ndarray:
        """The state at t in the last step [t_prev, t_int], by one RK4 step from its start."""
        t0 = self.st[I.S_T_PREV]
        if t == t0:
            return self.y_prev.copy()
        n = L.N_STATE
        out = np.empty(n)
        ks = [np.empty(n) for _ in range(5)]
        I.rk4_step(self.y_prev, t - t0, self.mode, self.model.P, self.model.plates,
                   self.model.table, self._work, out, *ks, np.empty(L.N_AUX))  # fmt: skip
        return out

    def _cut_to(self, t: float) -> None:
        """Make t (inside the last step) the current integration point, dropping what lies beyond."""
        self._pending = False
        if self.st[I.S_T] == t:
            return
        y = self._rk4_from_prev(t)
        self.ist[I.I_NBUF] -= 1  # the step beyond t
        f, aux = self._eval(y)
        self._append(t, y, aux)
        self.y[:] = y
        self.Fh[0] = f
        self.aux[:] = aux
        self.st[I.S_T] = t
        self.ist[I.I_NVALID] = 1  # the step was shortened: restart from here

    def _switch(self, j: int, mode: int) -> None:
        self.mode[j] = mode
        self._restart(self.st[I.S_T], self.y.copy())

    def _event_functions(self, y: np.ndarray) -> list[tuple[str, str | None, float]]:
        out = []
        for wing, j in WINGS.items():
            if self.mode[j] == L.MODE_FREE:
                out.append(("lock", wing, y[L.Y_THETA_B + j] - np.pi))
        if self.model.P[L.P_CONTACT_ON] > 0.5:
            out.append(("contact", None, contact_gap(y, self.model.P)))
        return out

    def _locate_event(self) -> float:
        """Earliest event time in the last step (Hermite interpolant + Brent)."""
        t0, t1 = self.st[I.S_T_PREV], self.st[I.S_T]
        y0, y1 = self.y_prev, self.y
        f0, f1 = self.Fh[1], self.Fh[0]
        buf = np.empty(L.N_STATE)

        def at(t: float) -> np.ndarray:
            I.hermite(t0, y0, f0, t1, y1, f1, t, buf)
            return buf

        g0 = self._event_functions(y0)
        g1 = self._event_functions(y1)
        best = t1
        self._event_kind = None
        for k, (kind, wing, v1) in enumerate(g1):
            v0 = g0[k][2]
            crossed = (kind == "lock" and v0 < 0 <= v1) or (kind == "contact" and v0 >= 0 > v1)
            if not crossed:
                continue
            te = brentq(lambda t, k=k: self._event_functions(at(t))[k][2], t0, t1, xtol=1e-12)
            if te <= best:
                best = te
                self._event_kind = (kind, wing)
        if self._event_kind is None:
            # the step started on the event surface (a restart right at an event): the event
            # holds from the step's start
            kind, wing, _ = next(
                g for g in g1 if (g[0] == "lock" and g[2] >= 0) or (g[0] == "contact" and g[2] < 0)
            )
            self._event_kind = (kind, wing)
            best = t0
        return best

    def _process_event(self, t_e: float) -> None:
        kind, wing = self._event_kind
        self._cut_to(t_e)
        if kind == "lock":
            # every free wing at aligned now locks now (a symmetric deployment locks both at once)
            for w, j in WINGS.items():
                if w == wing or (self.mode[j] == L.MODE_FREE
                                 and self.y[L.Y_THETA_B + j] >= np.pi - 1e-12):  # fmt: skip
                    self._lock(w, t_e)
        else:
            self.events.append(Event(t_e, "contact", None, "right wing tip touched the left wing"))
            self.failure = "wing contact: right wing tip touched the left wing"
            self.t = t_e

    def _lock(self, wing: str, t_e: float) -> None:
        self.lock_time[wing] = t_e
        j = WINGS[wing]
        if self.model.config.hinges.lock.model == "kinematic":
            absorbed = self._plastic_lock(j)
            self.events.append(Event(t_e, "lock", wing, f"kinematic lock: plastic impact, "
                                                        f"{absorbed:.3f} J absorbed"))  # fmt: skip
            self._switch(j, L.MODE_RIGID)
        else:
            self.events.append(Event(t_e, "lock", wing))
            self._switch(j, L.MODE_LOCKED)

    def _plastic_lock(self, j: int) -> float:
        """Kinematic lock of wing j at 180 deg: a plastic impact. The generalized speeds jump by
        the impulse that stops the hinge (and keeps held wings held), u+ = u - M^-1 J^T lambda
        with J u+ = 0: momentum is kept, kinetic energy is lost. Returns the energy lost, J."""
        y = self.y.copy()
        f, aux = np.empty(L.N_STATE), np.empty(L.N_AUX)
        free = np.array([L.MODE_FREE, L.MODE_FREE], dtype=np.int64)
        rhs(y, free, self.model.P, self.model.plates, self.model.table, f, aux, self._work)
        M = self._work[W_MASS : W_MASS + L.N_SPEEDS * L.N_SPEEDS].reshape(L.N_SPEEDS, -1).copy()
        rows = [k for k in (0, 1) if k == j or self.mode[k] in (L.MODE_HELD, L.MODE_RIGID)]
        J = np.zeros((len(rows), L.N_SPEEDS))
        for i, k in enumerate(rows):
            J[i, 6 + k] = 1.0
        u = y[L.Y_VEL : L.Y_VEL + L.N_SPEEDS]
        Minv_Jt = np.linalg.solve(M, J.T)
        lam = np.linalg.solve(J @ Minv_Jt, J @ u)
        u_new = u - Minv_Jt @ lam
        lost = 0.5 * (u @ M @ u - u_new @ M @ u_new)
        y[L.Y_VEL : L.Y_VEL + L.N_SPEEDS] = u_new
        y[L.Y_THETA_B + j] = np.pi
        self.y[:] = y
        return float(lost)

    def _fail(self, t: float, reason: str) -> None:
        self.events.append(Event(t, "diverged", None, reason))
        self.failure = reason
