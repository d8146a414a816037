"""The state-event functions: one definition, compiled, used by every stepper and the event loop.

``event_values`` writes one value per event; each is negative before its event and reaches 0 at
it, so an event has happened in a step when its value is >= 0 at the step's end and it is located
as the root of the value on the step's interpolant. An event that cannot happen in the current
hinge modes (a wing that is not free cannot lock; contact switched off, or both wings fixed to A,
held or rigid, so that the gap stays what it was) reads ``-inf``.
"""

from __future__ import annotations

import math

from numba import njit

from . import layout as L
from .dynamics import contact_gap
from .interface.names import CONTACT, LOCK

EV_LOCK_B = 0  # the right wing B (free) reaches 180 deg: theta_B - pi
EV_LOCK_C = 1  # the left wing C (free) reaches 180 deg: theta_C - pi
EV_CONTACT = 2  # the right wing's tip touches the left wing: minus the contact gap
N_EVENTS = 3
KINDS = ((LOCK, "right"), (LOCK, "left"), (CONTACT, None))  # (Event.kind, Event.wing)


@njit(cache=True, inline="always")
def _moves(mode):
    """Whether a wing in this hinge mode can turn relative to A (free, or latched)."""
    return mode == L.MODE_FREE or mode == L.MODE_LOCKED


@njit(cache=True, inline="always")
def event_values(y, mode, P, g):
    """Write the event functions at state y in the hinge modes ``mode`` into g (N_EVENTS)."""
    for j in range(2):
        if mode[j] == L.MODE_FREE:
            g[EV_LOCK_B + j] = y[L.Y_THETA_B + j] - math.pi
        else:
            g[EV_LOCK_B + j] = -math.inf
    if P[L.P_CONTACT_ON] > 0.5 and (_moves(mode[0]) or _moves(mode[1])):
        g[EV_CONTACT] = -contact_gap(y, P)
    else:
        g[EV_CONTACT] = -math.inf


@njit(cache=True)
def occurred(y, mode, P, g):
    """Whether any event has happened at state y (some event value >= 0); fills g as above."""
    event_values(y, mode, P, g)
    for k in range(N_EVENTS):
        if g[k] >= 0.0:
            return True
    return False
