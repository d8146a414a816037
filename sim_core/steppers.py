"""Steppers: the integration methods behind the one interface the event loop drives.

A :class:`Stepper` integrates the equations of motion in fixed hinge modes between events, the
way the solvers of ``scipy.integrate`` share ``OdeSolver``; the event loop
(:class:`sim_core.deployment.DeploymentRun`) owns everything else: release commands, locating
and processing lock and contact, the mode switches, divergence and the record of samples. A
stepper

* restarts at (t, y, mode) (:meth:`Stepper.restart`);
* takes steps up to a time (:meth:`Stepper.advance`), appending every accepted step's end to the
  run's :class:`SampleRecord`, and stops early after the first step at whose end an event function
  (:func:`sim_core.events.occurred`) has reached 0, or when it fails;
* holds the last accepted step [``t_prev``, ``t``], its end state ``y`` and the loads ``aux``
  there, and gives that step's dense interpolant (:meth:`Stepper.interpolant`, on which events
  are located) and the state it lands on at a time inside it (:meth:`Stepper.state_at`);
* makes a time inside the last step its current point, dropping what lies beyond
  (:meth:`Stepper.cut_to`).

Two methods: :class:`AbmPece`, the compiled Adams-Bashforth-Moulton loop of
:mod:`sim_core.integrator` (many steps per call, the event check compiled inside it), and
:class:`Dop853`, the compiled DOP853 of :mod:`sim_core.dop853` taken one step at a time. ``integrator.method`` picks one
(:func:`make_stepper`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from . import integrator as I
from . import layout as L
from .dynamics import WORK_SIZE, rhs
from .events import N_EVENTS, occurred
from .model import Model

# what Stepper.advance returns
REACHED = I.REACHED  # t >= t_stop
EVENT = I.EVENT  # an event function reached 0 in the last step
DIVERGED = I.DIVERGED  # non-finite state, or no step the method accepts (Stepper.message)
SINGULAR = I.SINGULAR  # mass matrix not positive definite


class SampleRecord:
    """The run's samples, one row per accepted step and event point: t, y, aux and the hinge
    modes of the segment that starts there, in buffers that grow as needed (the compiled ABM loop
    writes into them directly)."""

    def __init__(self, capacity: int = 2048):
        self.t = np.empty(capacity)
        self.y = np.empty((capacity, L.N_STATE))
        self.aux = np.empty((capacity, L.N_AUX))
        self.mode = np.empty((capacity, 2), dtype=np.int64)
        self.n = 0

    def append(self, t: float, y: np.ndarray, aux: np.ndarray, mode: np.ndarray) -> None:
        if self.n >= self.t.shape[0]:
            self.grow()
        b = self.n
        self.t[b] = t
        self.y[b] = y
        self.aux[b] = aux
        self.mode[b] = mode
        self.n = b + 1

    def drop_last(self) -> None:
        self.n -= 1

    def grow(self) -> None:
        cap = 2 * self.t.shape[0]
        n = self.n

        def grown(a):
            out = np.empty((cap, *a.shape[1:]), dtype=a.dtype)
            out[:n] = a[:n]
            return out

        self.t, self.y = grown(self.t), grown(self.y)
        self.aux, self.mode = grown(self.aux), grown(self.mode)


class Stepper(ABC):
    """One integration method in fixed hinge modes between events (see the module docstring).

    After :meth:`restart` and :meth:`advance`: ``t_prev`` and ``t`` bound the last accepted step
    (equal right after a restart), ``y_prev`` is the state at ``t_prev``, ``y`` and ``aux`` the
    state and the loads at ``t``, and
    ``mode`` the hinge modes integrated in. ``message`` says why an advance failed.
    """

    def __init__(self, model: Model):
        self.model = model
        it = model.config.integrator
        self.rtol, self.atol = it.rtol, it.atol
        self.h_min, self.h_max, self.h_init = it.h_min_s, it.h_max_s, it.h_init_s
        self.mode = np.full(2, L.MODE_HELD, dtype=np.int64)
        self.message = ""
        self._work = np.empty(WORK_SIZE)
        self._g = np.empty(N_EVENTS)

    def evaluate(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f, aux) at state y in the current modes; FloatingPointError if M is singular."""
        f = np.empty(L.N_STATE)
        aux = np.empty(L.N_AUX)
        m = self.model
        if rhs(y, self.mode, m.P, m.plates, m.table, f, aux, self._work):
            raise FloatingPointError("mass matrix not positive definite")
        return f, aux

    @abstractmethod
    def restart(self, t: float, y: np.ndarray, mode: np.ndarray) -> None:
        """Start afresh at (t, y) in the hinge modes ``mode`` (copied)."""

    @abstractmethod
    def advance(self, t_stop: float, record: SampleRecord) -> int:
        """Take steps until t >= t_stop, appending each accepted step's end to ``record``; stop
        after the first step at whose end an event has happened. Returns REACHED, EVENT,
        DIVERGED or SINGULAR."""

    @abstractmethod
    def interpolant(self) -> Callable[[float], np.ndarray]:
        """The dense interpolant of the last step: a function of t in [t_prev, t], equal to
        y_prev and y at the ends."""

    @abstractmethod
    def state_at(self, t: float) -> np.ndarray:
        """The state at t in the last step, the point the stepper lands on for an event there."""

    @abstractmethod
    def cut_to(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Make t (inside the last step) the current point, dropping the step beyond it; the
        next advance continues from there. Returns (y, aux) at t."""


class AbmPece(Stepper):
    """The compiled ABM PECE loop (:func:`sim_core.integrator.run`).

    Interpolant: the cubic Hermite through both ends of the step. Landing on a time inside the
    step: one RK4 step from its start (what the integrator's starting procedure takes anyway).
    """

    def __init__(self, model: Model):
        super().__init__(model)
        n = L.N_STATE
        self.y = np.zeros(n)
        self.y_prev = np.zeros(n)
        self.f_prev = np.zeros(n)
        self.Fh = np.zeros((I.N_HIST, n))
        self.aux = np.zeros(L.N_AUX)
        self.st = np.zeros(3)
        self.ist = np.zeros(I.N_ISTATE, dtype=np.int64)

    @property
    def t(self) -> float:
        return self.st[I.S_T]

    @property
    def t_prev(self) -> float:
        return self.st[I.S_T_PREV]

    def restart(self, t: float, y: np.ndarray, mode: np.ndarray) -> None:
        self.mode[:] = mode
        f, aux = self.evaluate(y)
        self.y[:] = y
        self.y_prev[:] = y
        self.f_prev[:] = f
        self.Fh[:] = 0.0
        self.Fh[0] = f
        self.aux[:] = aux
        self.st[:] = (t, self.h_init, t)
        self.ist[I.I_NVALID] = 1

    def advance(self, t_stop: float, record: SampleRecord) -> int:
        m = self.model
        while True:
            self.ist[I.I_NBUF] = record.n
            code = I.run(
                self.st,
                self.ist,
                self.y,
                self.y_prev,
                self.f_prev,
                self.Fh,
                self.aux,
                self.mode,
                m.P,
                m.plates,
                m.table,
                self.rtol,
                self.atol,
                self.h_min,
                self.h_max,
                self.h_init,
                t_stop,
                record.t,
                record.y,
                record.aux,
                record.mode,
            )
            record.n = int(self.ist[I.I_NBUF])
            if code != I.BUFFER_FULL:
                break
            record.grow()
        if code == DIVERGED:
            self.message = f"non-finite state or step below h_min at h={self.st[I.S_H]:.3g} s"
        elif code == SINGULAR:
            self.message = "mass matrix not positive definite"
        return code

    def interpolant(self) -> Callable[[float], np.ndarray]:
        t0, t1 = self.st[I.S_T_PREV], self.st[I.S_T]
        y0, f0 = self.y_prev.copy(), self.f_prev.copy()
        y1, f1 = self.y.copy(), self.Fh[0].copy()

        def at(t: float) -> np.ndarray:
            out = np.empty(L.N_STATE)
            I.hermite(t0, y0, f0, t1, y1, f1, t, out)
            return out

        return at

    def state_at(self, t: float) -> np.ndarray:
        t0 = self.st[I.S_T_PREV]
        if t == t0:
            return self.y_prev.copy()
        n = L.N_STATE
        m = self.model
        out = np.empty(n)
        ks = [np.empty(n) for _ in range(5)]
        I.rk4_step(
            self.y_prev,
            t - t0,
            self.mode,
            m.P,
            m.plates,
            m.table,
            self._work,
            out,
            *ks,
        )
        return out

    def cut_to(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        y = self.state_at(t)
        f, aux = self.evaluate(y)
        self.y[:] = y
        self.Fh[0] = f
        self.aux[:] = aux
        self.st[I.S_T] = t
        self.ist[I.I_NVALID] = 1  # the step was shortened: the multistep history restarts here
        return y, aux


class Dop853(Stepper):
    """DOP853 (explicit Runge-Kutta of order 8, error estimates of orders 5 and 3) with scipy's
    tableau and step control, compiled in :mod:`sim_core.dop853` so that it takes the same steps
    on every CPU; ``rtol``, ``atol``, ``h_max_s`` as the largest and ``h_init_s`` as the first
    step after every restart (the smallest: 10 ulp of t, as scipy's). Interpolant and landing: the
    method's 7th-order dense output of the step.
    """

    def __init__(self, model: Model):
        super().__init__(model)
        # imported here: its tableau comes with scipy.integrate (0.3 s of CPU), which a process
        # that never integrates by DOP853 (every node of the graph) need not import
        from . import dop853

        self._rk = dop853
        n = L.N_STATE
        self.t = self.t_prev = 0.0
        self.y = self.y_prev = np.zeros(n)
        self.aux = np.zeros(L.N_AUX)
        self._h_abs = self.h_init
        self._K = np.zeros((self._rk.N_STAGES_EXTENDED, n))
        self._ytmp = np.empty(n)
        self._scratch_aux = np.empty(L.N_AUX)
        self._out = np.empty(3)
        self._f_start = np.zeros(n)
        self._dense = None  # the last step's dense output, made when first asked for

    def restart(self, t: float, y: np.ndarray, mode: np.ndarray) -> None:
        self.mode[:] = mode
        f, self.aux = self.evaluate(y)
        self._K[0] = f
        self.t = self.t_prev = t
        self.y = np.array(y, dtype=float)
        self.y_prev = self.y.copy()
        self._h_abs = self.h_init
        self._dense = None

    def advance(self, t_stop: float, record: SampleRecord) -> int:
        m = self.model
        K, out = self._K, self._out
        while self.t < t_stop:
            y_new, aux = np.empty(L.N_STATE), np.empty(L.N_AUX)
            code = self._rk.step(
                self.t,
                self.y,
                self._h_abs,
                self.h_max,
                self.rtol,
                self.atol,
                K,
                self.mode,
                m.P,
                m.plates,
                m.table,
                self._work,
                y_new,
                aux,
                self._ytmp,
                out,
            )
            if code == self._rk.SINGULAR:
                self.message = "mass matrix not positive definite"
                return SINGULAR
            if code == self._rk.TOO_SMALL:
                self.message = f"step below 10 ulp of t at t={self.t:.6g} s"
                return DIVERGED
            self._dense = None
            self.t_prev, self.y_prev = self.t, self.y
            self.t, self.y, self.aux = float(out[0]), y_new, aux
            self._h_abs = float(out[2])
            record.append(self.t, self.y, self.aux, self.mode)
            if not (np.all(np.isfinite(self.y)) and np.all(np.isfinite(self.aux))):
                self.message = "non-finite state"
                return DIVERGED
            self._f_start = K[0].copy()  # the step's own f(y_prev), for its dense output
            K[0] = K[self._rk.N_STAGES]  # f at the new point starts the next step
            if occurred(self.y, self.mode, self.model.P, self._g):
                return EVENT
        return REACHED

    def interpolant(self) -> Callable[[float], np.ndarray]:
        if self._dense is None:
            if self.t == self.t_prev:  # right after a restart
                y = self.y.copy()
                return lambda _t: y.copy()
            m = self.model
            t0, y0, t1, y1 = self.t_prev, self.y_prev.copy(), self.t, self.y.copy()
            h = t1 - t0
            K = self._K.copy()  # the step's stages, but K[0] now holds f(y1)
            K[0] = self._f_start
            F = np.empty((self._rk.INTERPOLATOR_POWER, L.N_STATE))
            if self._rk.dense_coefficients(
                y0,
                y1,
                h,
                K,
                self.mode,
                m.P,
                m.plates,
                m.table,
                self._work,
                self._ytmp,
                self._scratch_aux,
                F,
            ):
                raise FloatingPointError("mass matrix not positive definite")

            def at(t: float) -> np.ndarray:
                # exactly the step's ends there (the polynomial may differ from them by an ulp,
                # which could flip the sign of an event function that has just crossed 0)
                if t == t0:
                    return y0.copy()
                if t == t1:
                    return y1.copy()
                out = np.empty(L.N_STATE)
                self._rk.dense_at(t, t0, h, y0, F, out)
                return out

            self._dense = at
        return self._dense

    def state_at(self, t: float) -> np.ndarray:
        if t == self.t:
            return self.y.copy()
        return self.interpolant()(t)

    def cut_to(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        y = self.state_at(t)
        f, aux = self.evaluate(y)
        self.t, self.y, self.aux = t, y, aux
        self._K[0] = f
        self._h_abs = self.h_init  # the next advance starts afresh from the cut point
        self._dense = None
        return y, aux


STEPPERS: dict[str, type[Stepper]] = {"abm": AbmPece, "dop853": Dop853}


def make_stepper(model: Model) -> Stepper:
    """The stepper that ``integrator.method`` names."""
    return STEPPERS[model.config.integrator.method](model)
