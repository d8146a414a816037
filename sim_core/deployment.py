"""The simulation object: one deployment run, advanced by the caller, with the one event loop.

:class:`DeploymentRun` drives a :class:`~sim_core.steppers.Stepper` (``integrator.method``: the
compiled ABM PECE loop or scipy's DOP853) and handles every event the same way for both:

* releases are commands that take effect at the current time (the time last advanced to);
* a free wing reaching 180 deg (lock) and right-tip / left-wing contact are state events
  (:mod:`sim_core.events`): the stepper stops after the step in which one happens, and the loop
  locates it by root-finding (Brent) on that step's interpolant;
* at an event (and at a release inside the last step) the stepper lands on the event time
  (ABM: one RK4 step from the start of the step; DOP853: its dense output), the hinge mode
  switches (for the kinematic lock after the plastic impact) and the stepper restarts;
* a non-finite state, a step the method cannot take or a singular mass matrix ends the run
  ("numerical divergence").

``advance_to`` never shortens a step to land on the requested time; it interpolates instead, so
the trajectory does not depend on how often a caller looks at it. :func:`sim_core.simulate` uses
this same object, which is why the one-call and the stepped runs agree step for step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout as L
from . import steppers as S
from .brent import brentq
from .dynamics import WORK_SIZE, plastic_impact, rhs
from .evaluation import LoadsBlock, hold_rows
from .events import KINDS, N_EVENTS, event_values
from .interface.names import (
    CONTACT,
    DIVERGED,
    DIVERGED_FAILURE,
    LOCK,
    RELEASE,
    WING_NAMES,
    failure_text,
)
from .model import Model, build_model, initial_state

WINGS = {w: j for j, w in enumerate(WING_NAMES)}  # wing -> hinge index


@dataclass(frozen=True)
class Event:
    """Something that happened at a sim time: a release, a lock, contact or a failure."""

    t: float  # s
    kind: str  # interface.names: RELEASE, LOCK, CONTACT, DIVERGED
    wing: str | None = None  # "right", "left" or None
    detail: str = ""


class DeploymentRun:
    """One deployment run, advanced by the caller. Times in seconds of sim time from the drop."""

    def __init__(self, model: Model):
        self.model = model
        self.mode = np.full(2, L.MODE_HELD, dtype=np.int64)
        self.stepper = S.make_stepper(model)
        self.record = S.SampleRecord()
        self._work = np.empty(WORK_SIZE)
        self.t = 0.0  # the time the caller has advanced to
        self.events: list[Event] = []
        self.lock_time: dict[str, float | None] = {"right": None, "left": None}
        self.release_time: dict[str, float | None] = {"right": None, "left": None}
        self.failure: str | None = None  # set when the run cannot go on (contact, divergence)
        self._event: tuple[float, int] | None = None  # located in the last step, not processed
        # when the latched wings are to be held rigid with A (integrator.latched_wing), s
        self._rigid_at = np.inf
        self._restart(0.0, initial_state(model))

    @classmethod
    def from_config(cls, config) -> DeploymentRun:
        return cls(build_model(config))

    # ---- public interface -----------------------------------------------------------------
    @property
    def terminated(self) -> bool:
        return self.failure is not None

    def advance_to(self, t: float) -> None:
        """Integrate until sim time t (s); events on the way are handled. No-op once failed."""
        if t < self.t:
            raise ValueError(f"cannot advance backwards: t={t} < current {self.t}")
        stepper = self.stepper
        while not self.terminated:
            t_s = self._rigid_at
            if self._event is not None and self._event[0] <= t_s:
                if self._event[0] > t:
                    break
                self._process_event()
                continue
            if stepper.t >= t_s:
                if t_s > t:
                    break
                self._hold_rigid(t_s)
                continue
            if stepper.t >= t:
                break
            code = stepper.advance(min(t, t_s), self.record)
            if code == S.EVENT:
                self._event = self._locate_event()
            elif code in (S.DIVERGED, S.SINGULAR):
                self._fail(stepper.t, f"{DIVERGED_FAILURE} ({stepper.message})")
        self.t = t if not self.terminated else min(t, stepper.t)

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
        self.events.append(Event(self.t, RELEASE, wing))
        return self.t

    def finish(self) -> None:
        """End the run at the current time: drop any integration beyond it."""
        if not self.terminated:
            self._cut_to(self.t)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(y, aux) at the current time: the state vector and the loads (layout.A_*)."""
        st = self.stepper
        if st.t == self.t or self.terminated:
            return st.y.copy(), st.aux.copy()
        y = st.state_at(self.t)
        f = np.empty(L.N_STATE)
        aux = np.empty(L.N_AUX)
        m = self.model
        rhs(y, self.mode, m.P, m.plates, m.table, f, aux, self._work)
        return y, aux

    def samples(self, copy: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every accepted step and event point so far: (t, y, aux, mode) up to the current time.
        ``copy=False``: when the rows are in time order (the usual case), views of the record's
        first rows instead of copies, for a finished run whose record nothing writes again (a
        copy is fresh memory, about half a millisecond of page faults for a nominal run)."""
        r = self.record
        n = r.n
        t = r.t[:n]
        keep = t <= self.t + 1e-12
        k = int(np.count_nonzero(keep))
        if keep[:k].all():  # the usual case, times in order: the first k rows, as a block
            rows = (r.t[:k], r.y[:k], r.aux[:k], r.mode[:k])
            return tuple(a.copy() for a in rows) if copy else rows
        return (
            t[keep].copy(),
            r.y[:n][keep].copy(),
            r.aux[:n][keep].copy(),
            r.mode[:n][keep].copy(),
        )

    def loads_between(self, t0: float, t1: float) -> LoadsBlock:
        """The accepted steps and event points (times, loads layout.A_*) whose refined extremes a
        sample published at t1 (s, at most the current time) holds when the one before was
        published at t0 (:func:`sim_core.evaluation.hold_rows`). Every row up to the current time
        is final (a cut only drops the step beyond it), so over consecutive samples the blocks
        give exactly the extremes of the finished run's samples."""
        if t1 > self.t:
            raise ValueError(f"loads up to t={t1} asked for; the run is at {self.t}")
        r = self.record
        rows = hold_rows(r.t[: r.n], t0, t1)
        return LoadsBlock(r.t[rows].copy(), r.aux[rows].copy())

    # ---- internals ------------------------------------------------------------------------
    def _restart(self, t: float, y: np.ndarray) -> None:
        """Start the stepper afresh at (t, y) in the current modes; record that point."""
        st = self.stepper
        st.restart(t, y, self.mode)
        self.record.append(t, st.y, st.aux, self.mode)

    def _cut_to(self, t: float) -> None:
        """Make t (inside the last step) the current integration point, dropping what lies beyond."""
        self._event = None
        if self.stepper.t == t:
            return
        y, aux = self.stepper.cut_to(t)
        self.record.drop_last()  # the step beyond t
        self.record.append(t, y, aux, self.mode)

    def _switch(self, j: int, mode: int, y: np.ndarray | None = None) -> None:
        """Wing j's hinge into ``mode`` at the current integration point (its state jumped to y,
        if given), and the stepper restarted there."""
        self.mode[j] = mode
        self._restart(self.stepper.t, self.stepper.y.copy() if y is None else y)

    def _event_values(self, y: np.ndarray) -> np.ndarray:
        g = np.empty(N_EVENTS)
        event_values(y, self.mode, self.model.P, g)
        return g

    def _locate_event(self) -> tuple[float, int]:
        """(time, index in events.KINDS) of the earliest event in the last step: Brent on the
        stepper's interpolant of the step."""
        st = self.stepper
        t0, t1 = st.t_prev, st.t
        at = st.interpolant()
        g0 = self._event_values(st.y_prev)
        g1 = self._event_values(st.y)
        best, which = t1, None
        for k in range(N_EVENTS):
            if not g0[k] < 0.0 <= g1[k]:
                continue
            te = brentq(lambda t, k=k: self._event_values(at(t))[k], t0, t1, xtol=1e-12)
            if te <= best:
                best, which = te, k
        if which is None:
            # the step started on the event surface (a restart right at an event): the event
            # holds from the step's start
            which = next(k for k in range(N_EVENTS) if g1[k] >= 0.0)
            best = t0
        return best, which

    def _process_event(self) -> None:
        t_e, k = self._event
        kind, wing = KINDS[k]
        self._cut_to(t_e)
        if kind == LOCK:
            # every free wing at aligned now locks now (a symmetric deployment locks both at once)
            for w, j in WINGS.items():
                theta = self.stepper.y[L.Y_THETA_B + j]
                at_stop = self.mode[j] == L.MODE_FREE and theta >= np.pi - 1e-12
                if w == wing or at_stop:
                    self._lock(w, t_e)
        else:
            self.failure = failure_text(CONTACT)
            self.events.append(
                Event(t_e, CONTACT, None, self.failure.removeprefix("wing contact: "))
            )
            self.t = t_e

    def _lock(self, wing: str, t_e: float) -> None:
        self.lock_time[wing] = t_e
        j = WINGS[wing]
        if self.model.config.hinges.lock.model == "kinematic":
            y, absorbed = self._plastic_lock(j)
            detail = f"kinematic lock: plastic impact, {absorbed:.3f} J absorbed"
            self.events.append(Event(t_e, LOCK, wing, detail))
            self._switch(j, L.MODE_RIGID, y)
        else:
            self.events.append(Event(t_e, LOCK, wing))
            self._switch(j, L.MODE_LOCKED)
            it = self.model.config.integrator
            latch = self.model.config.hinges.lock.model == "latch"
            if latch and it.latched_wing == "rigid" and (self.mode == L.MODE_LOCKED).all():
                self._rigid_at = t_e + it.latch_settle_s

    def _hold_rigid(self, t: float) -> None:
        """Both wings, latched since ``integrator.latch_settle_s`` before t at least, held rigid
        with A from t at the angles they have then: a plastic impact stops what is left of their
        ringing, and each latch's moment is from then its constraint's reaction (docs/model.md,
        "Integrator")."""
        self._rigid_at = np.inf
        self._cut_to(t)
        y, _ = self._plastic_stop((0, 1))
        self.mode[:] = L.MODE_RIGID
        self._restart(t, y)

    def _plastic_lock(self, j: int) -> tuple[np.ndarray, float]:
        """Kinematic lock of wing j at 180 deg: a plastic impact (:meth:`_plastic_stop`) that
        stops the hinge and keeps held and rigid wings so. Returns the state after the impact and
        the energy lost, J."""
        held = tuple(k for k in (0, 1) if k == j or self.mode[k] in (L.MODE_HELD, L.MODE_RIGID))
        return self._plastic_stop(held, aligned=j)

    def _plastic_stop(
        self, wings: tuple[int, ...], aligned: int | None = None
    ) -> tuple[np.ndarray, float]:
        """A plastic impact that stops the hinges of ``wings``: the generalized speeds jump by
        the impulse that stops them, u+ = u - M^-1 J^T lambda with J u+ = 0: momentum is kept,
        kinetic energy is lost. Wing ``aligned`` (the kinematic lock's arriving wing) lands at
        180 deg. Returns the state after the impact and the energy lost, J. Only the state and
        the mass matrix at the impact enter, so this is the same for every stepper."""
        y = self.stepper.y.copy()
        f, aux = np.empty(L.N_STATE), np.empty(L.N_AUX)
        free = np.array([L.MODE_FREE, L.MODE_FREE], dtype=np.int64)
        rhs(y, free, self.model.P, self.model.plates, self.model.table, f, aux, self._work)
        rows = np.array([6 + k for k in wings], dtype=np.int64)
        u = y[L.Y_VEL : L.Y_VEL + L.N_SPEEDS].copy()
        u_new = np.empty(L.N_SPEEDS)
        lost = plastic_impact(self._work, rows, u, u_new)
        y[L.Y_VEL : L.Y_VEL + L.N_SPEEDS] = u_new
        if aligned is not None:
            y[L.Y_THETA_B + aligned] = np.pi
        return y, float(lost)

    def _fail(self, t: float, reason: str) -> None:
        self.events.append(Event(t, DIVERGED, None, reason))
        self.failure = reason
