"""DOP853 (Dormand and Prince's explicit Runge-Kutta of order 8, Hairer's error estimate of
orders 5 and 3 and 7th-order dense output), compiled, one accepted step per call.

The tableau is scipy's (the class attributes of ``scipy.integrate.DOP853``) and the step control is
that of ``scipy.integrate.DOP853`` (safety 0.9, factors within [0.2, 10], no growth right after
a rejection, the smallest step 10 ulp of t), so a run takes scipy's steps; but every stage sum,
the error norm and the dense output are loops in a fixed order, and the step factor's power is
:func:`sim_core.fpmath.pow`. scipy forms those sums with BLAS (``np.dot``), whose kernels
(Prescott, Haswell, Zen ...) add in different orders on different CPUs, so the same run took
different steps on different machines; here it takes the same steps everywhere.
``tests/test_dop853.py`` checks the steps and states against scipy's solver.

The state of one step: ``K`` (N_STAGES_EXTENDED x n) holds the stages, K[0] the derivative at the
step's start and K[N_STAGES] the one at its end once :func:`step` has accepted it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.integrate import DOP853 as _SCIPY_DOP853

from . import fpmath
from .dynamics import rhs

# scipy's tableau, from its public solver class: the 12 stages of the step (A, B, C), the error
# weights of orders 5 and 3 (E5, E3, over the 12 stages and f at the step's end), and the three
# extra stages (A_EXTRA, C_EXTRA) and weights (D) of the 7th-order dense output
N_STAGES = _SCIPY_DOP853.n_stages  # 12
N_STAGES_EXTENDED = N_STAGES + 1 + len(_SCIPY_DOP853.A_EXTRA)  # 16
INTERPOLATOR_POWER = _SCIPY_DOP853.D.shape[0] + 3  # 7
A = np.zeros((N_STAGES_EXTENDED, N_STAGES_EXTENDED))  # row N_STAGES (f at the end) is unused
A[:N_STAGES, :N_STAGES] = _SCIPY_DOP853.A
A[N_STAGES + 1 :] = _SCIPY_DOP853.A_EXTRA
C = np.zeros(N_STAGES_EXTENDED)
C[:N_STAGES] = _SCIPY_DOP853.C
C[N_STAGES] = 1.0
C[N_STAGES + 1 :] = _SCIPY_DOP853.C_EXTRA
B = np.ascontiguousarray(_SCIPY_DOP853.B, dtype=float)  # (12,)
E3 = np.ascontiguousarray(_SCIPY_DOP853.E3, dtype=float)  # (13,)
E5 = np.ascontiguousarray(_SCIPY_DOP853.E5, dtype=float)  # (13,)
D = np.ascontiguousarray(_SCIPY_DOP853.D, dtype=float)  # (4, 16)

SAFETY = 0.9  # scipy's: steps from the error's asymptotic behaviour times this
MIN_FACTOR = 0.2  # the smallest step decrease
MAX_FACTOR = 10.0  # the largest step increase
ERROR_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)

# what step returns
ACCEPTED = 0
TOO_SMALL = 1  # the step fell below 10 ulp of t
SINGULAR = 2  # the mass matrix was not positive definite at a stage


@njit(cache=True)
def _stages(y, h, first, last, K, mode, P, plates, table, work, ytmp, aux):
    """K[s] = f(y + h sum_r A[s, r] K[r]) for s in [first, last). Returns 1 if rhs failed, 2 if
    a stage's state was not finite (a trial step far too long: f is not evaluated there)."""
    n = y.shape[0]
    for s in range(first, last):
        for i in range(n):
            acc = 0.0
            for r in range(s):
                acc += K[r, i] * A[s, r]
            ytmp[i] = y[i] + acc * h
            if not math.isfinite(ytmp[i]):
                return 2
        if rhs(ytmp, mode, P, plates, table, K[s], aux, work):
            return 1
    return 0


@njit(cache=True)
def step(t, y, h_abs, max_step, rtol, atol, K, mode, P, plates, table, work, y_new, aux, ytmp, out):
    """One accepted step from (t, y), K[0] holding f(y), trying h_abs first (s). On ACCEPTED:
    y_new and aux the state and loads at out[0] = t + h, out[1] = h the step taken, out[2] the
    step to try next, K the step's stages with K[N_STAGES] = f(y_new)."""
    n = y.shape[0]
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    h_abs = min(h_abs, max_step)
    if h_abs < min_step:
        h_abs = min_step
    rejected = False
    while True:
        if h_abs < min_step:
            return TOO_SMALL
        t_new = t + h_abs
        h = t_new - t
        h_abs = abs(h)
        code = _stages(y, h, 1, N_STAGES, K, mode, P, plates, table, work, ytmp, aux)
        if code == 1:
            return SINGULAR
        finite = code == 0
        if finite:
            for i in range(n):
                acc = 0.0
                for r in range(N_STAGES):
                    acc += K[r, i] * B[r]
                y_new[i] = y[i] + h * acc
                finite = finite and math.isfinite(y_new[i])
        if not finite:  # a trial state was not finite: shrink as far as allowed
            h_abs *= MIN_FACTOR
            rejected = True
            continue
        if rhs(y_new, mode, P, plates, table, K[N_STAGES], aux, work):
            return SINGULAR
        e5 = 0.0
        e3 = 0.0
        for i in range(n):
            sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
            a5 = 0.0
            a3 = 0.0
            for r in range(N_STAGES + 1):
                a5 += K[r, i] * E5[r]
                a3 += K[r, i] * E3[r]
            a5 /= sc
            a3 /= sc
            e5 += a5 * a5
            e3 += a3 * a3
        if e5 == 0.0 and e3 == 0.0:
            err = 0.0
        else:
            err = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
        if err < 1.0:
            if err == 0.0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * fpmath.pow(err, ERROR_EXPONENT))
            if rejected:
                factor = min(1.0, factor)
            out[0] = t_new
            out[1] = h
            out[2] = h_abs * factor
            return ACCEPTED
        if err != err:  # a non-finite derivative: shrink as far as allowed
            h_abs *= MIN_FACTOR
        else:
            h_abs *= max(MIN_FACTOR, SAFETY * fpmath.pow(err, ERROR_EXPONENT))
        rejected = True


@njit(cache=True)
def dense_coefficients(y_old, y, h, K, mode, P, plates, table, work, ytmp, aux, F):
    """F (INTERPOLATOR_POWER x n): the dense output of the accepted step of length h from
    y_old to y, K its stages (the three extra stages are evaluated into K). Returns 1 if rhs
    failed (or a stage was not finite)."""
    n = y.shape[0]
    if _stages(
        y_old, h, N_STAGES + 1, N_STAGES_EXTENDED, K, mode, P, plates, table, work, ytmp, aux
    ):
        return 1
    for i in range(n):
        dy = y[i] - y_old[i]
        F[0, i] = dy
        F[1, i] = h * K[0, i] - dy
        F[2, i] = 2.0 * dy - h * (K[N_STAGES, i] + K[0, i])
        for j in range(4):
            acc = 0.0
            for r in range(N_STAGES_EXTENDED):
                acc += D[j, r] * K[r, i]
            F[3 + j, i] = h * acc
    return 0


@njit(cache=True)
def dense_at(t, t_old, h, y_old, F, out):
    """The dense output at t of the step [t_old, t_old + h] whose coefficients are F."""
    x = (t - t_old) / h
    n = y_old.shape[0]
    for i in range(n):
        acc = 0.0
        for k in range(INTERPOLATOR_POWER):
            acc += F[INTERPOLATOR_POWER - 1 - k, i]
            if k % 2 == 0:
                acc *= x
            else:
                acc *= 1.0 - x
        out[i] = acc + y_old[i]
