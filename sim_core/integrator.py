"""Adams-Bashforth-Moulton PECE integrator (4th order) with step control, compiled with numba.

Method (the paper's, Sec. 3): predict with the 4-step Adams-Bashforth formula, evaluate, correct
with the 3-step Adams-Moulton formula, evaluate again (PECE):

    y_p = y_n + h/24 (55 f_n - 59 f_n-1 + 37 f_n-2 - 9 f_n-3)
    y_c = y_n + h/24 (9 f(y_p) + 19 f_n - 5 f_n-1 + f_n-2)

Local error estimate (Milne's device): ``E = 19/270 |y_c - y_p|``, scaled component-wise by
``atol + rtol |y|`` and combined as an RMS norm.

Step control: a rejected step (norm > 1) halves h, with the back values at the new spacing from
the cubic interpolating the old ones; after an accepted step with norm < 1/128 (so that the doubled
step, whose error grows by 2^5, stays near 1/4) and at least 7 back values at the current spacing,
h doubles, taking every other back value. h stays within [h_min, h_max].

Starting procedure: after the start and after every event (release, lock), three classical RK4
steps of ``h_init`` build the four back values the Adams formulas need.

Events are not handled here: the run loop stops after the first step at whose end a state event
(:func:`sim_core.events.occurred`: a free wing passing 180 deg, wing contact) has happened, and
the event loop (:class:`sim_core.deployment.DeploymentRun`, through
:class:`sim_core.steppers.AbmPece`) locates it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .dynamics import WORK_SIZE, derivative, rhs
from .events import N_EVENTS, occurred

# return codes of run()
REACHED = 1  # t >= t_stop
EVENT = 2  # a state event occurred in the last step
BUFFER_FULL = 3  # the sample buffer is full; grow it and call again
DIVERGED = 4  # non-finite state or step below h_min
SINGULAR = 5  # mass matrix not positive definite

# indices into the float / int state arrays shared with the driver
S_T = 0  # current time, s
S_H = 1  # current step, s
S_T_PREV = 2  # start of the last accepted step, s
I_NVALID = 0  # back values at the current spacing (1..8)
I_NBUF = 1  # samples written
I_NEVAL = 2  # right-hand side evaluations so far (with or without the loads), never reset
N_ISTATE = 3
N_HIST = 8

_C19_270 = 19.0 / 270.0


@njit(cache=True)
def rk4_step(y, h, mode, P, plates, table, work, out, k1, k2, k3, k4, tmp):
    """One classical Runge-Kutta step of size h from y into out (four evaluations of the
    derivative alone: no stage's loads are read); returns the rhs status."""
    n = y.shape[0]
    s = derivative(y, mode, P, plates, table, k1, work)
    for i in range(n):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    s |= derivative(tmp, mode, P, plates, table, k2, work)
    for i in range(n):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    s |= derivative(tmp, mode, P, plates, table, k3, work)
    for i in range(n):
        tmp[i] = y[i] + h * k3[i]
    s |= derivative(tmp, mode, P, plates, table, k4, work)
    for i in range(n):
        out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return s


@njit(cache=True)
def _finite(y):
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return False
    return True


@njit(cache=True)
def run(
    st,
    ist,
    y,
    y_prev,
    f_prev,
    Fh,
    aux,
    mode,
    P,
    plates,
    table,
    rtol,
    atol,
    h_min,
    h_max,
    h_init,
    t_stop,
    buf_t,
    buf_y,
    buf_aux,
    buf_mode,
):
    """Integrate from st[S_T] until t >= t_stop, a state event, a full buffer or a failure.

    Fh[0] holds f at the current time, Fh[k] the back values at spacing st[S_H]; ist[I_NVALID]
    says how many are valid. After each accepted step [st[S_T_PREV], st[S_T]], y_prev and f_prev
    hold the state and its derivative at the step's start, y, Fh[0] and aux those at its end.
    Every accepted step is appended to the sample buffers. Returns one of the codes REACHED,
    EVENT, BUFFER_FULL, DIVERGED, SINGULAR.
    """
    n = y.shape[0]
    work = np.empty(WORK_SIZE)
    yp = np.empty(n)
    yc = np.empty(n)
    fp = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    g = np.empty(N_EVENTS)
    cap = buf_t.shape[0]
    while True:
        t = st[S_T]
        h = st[S_H]
        if t >= t_stop:
            return REACHED
        if ist[I_NBUF] >= cap:
            return BUFFER_FULL
        nvalid = ist[I_NVALID]
        err = 0.0
        if nvalid < 4:
            # starting procedure: RK4 at the current step
            ist[I_NEVAL] += 4
            if rk4_step(y, h, mode, P, plates, table, work, yc, k1, k2, k3, k4, tmp):
                return SINGULAR
        else:
            for i in range(n):
                yp[i] = y[i] + h / 24.0 * (
                    55.0 * Fh[0, i] - 59.0 * Fh[1, i] + 37.0 * Fh[2, i] - 9.0 * Fh[3, i]
                )
            ist[I_NEVAL] += 1
            if derivative(yp, mode, P, plates, table, fp, work):  # the predictor's loads: unread
                return SINGULAR
            acc = 0.0
            for i in range(n):
                yc[i] = y[i] + h / 24.0 * (
                    9.0 * fp[i] + 19.0 * Fh[0, i] - 5.0 * Fh[1, i] + Fh[2, i]
                )
                sc = atol + rtol * max(abs(y[i]), abs(yc[i]))
                e = _C19_270 * (yc[i] - yp[i]) / sc
                acc += e * e
            err = math.sqrt(acc / n)
            if not err <= 1.0:
                # reject: halve, interpolating the back values at the new spacing
                if 0.5 * h < h_min or not math.isfinite(err):
                    return DIVERGED
                for i in range(n):
                    f0, f1, f2, f3 = Fh[0, i], Fh[1, i], Fh[2, i], Fh[3, i]
                    Fh[1, i] = (5.0 * f0 + 15.0 * f1 - 5.0 * f2 + f3) / 16.0
                    Fh[3, i] = (-f0 + 9.0 * f1 + 9.0 * f2 - f3) / 16.0
                    Fh[2, i] = f1
                ist[I_NVALID] = 4
                st[S_H] = 0.5 * h
                continue
        # accept: final evaluation at the new point, its loads the step's
        ist[I_NEVAL] += 1
        if rhs(yc, mode, P, plates, table, fp, aux, work):
            return SINGULAR
        for k in range(N_HIST - 1, 0, -1):
            for i in range(n):
                Fh[k, i] = Fh[k - 1, i]
        for i in range(n):
            f_prev[i] = Fh[0, i]
            Fh[0, i] = fp[i]
            y_prev[i] = y[i]
            y[i] = yc[i]
        st[S_T_PREV] = t
        st[S_T] = t + h
        nvalid = min(nvalid + 1, N_HIST)
        ist[I_NVALID] = nvalid
        b = ist[I_NBUF]
        buf_t[b] = t + h
        for i in range(n):
            buf_y[b, i] = y[i]
        for i in range(aux.shape[0]):
            buf_aux[b, i] = aux[i]
        buf_mode[b, 0] = mode[0]
        buf_mode[b, 1] = mode[1]
        ist[I_NBUF] = b + 1
        if not _finite(y) or not _finite(aux):
            return DIVERGED
        if occurred(y, mode, P, g):
            return EVENT
        if nvalid >= 7 and err < 1.0 / 128.0 and 2.0 * h <= h_max * (1.0 + 1e-12):
            for i in range(n):
                Fh[1, i] = Fh[2, i]
                Fh[2, i] = Fh[4, i]
                Fh[3, i] = Fh[6, i]
            ist[I_NVALID] = 4
            st[S_H] = 2.0 * h


@njit(cache=True)
def hermite(t0, y0, f0, t1, y1, f1, t, out):
    """Cubic Hermite interpolation of the state between two accepted points."""
    h = t1 - t0
    s = (t - t0) / h
    h00 = (1 + 2 * s) * (1 - s) * (1 - s)
    h10 = s * (1 - s) * (1 - s)
    h01 = s * s * (3 - 2 * s)
    h11 = s * s * (s - 1)
    for i in range(y0.shape[0]):
        out[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i]
