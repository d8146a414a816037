"""Brent's root finder on a bracket, as scipy's ``optimize.brentq`` (its C function, line for line).

The events (release, lock, contact) are located with it on a step's interpolant, in every run, so
it is here rather than imported: ``scipy.optimize`` costs about 0.3 s of CPU to import, paid again
by every process that simulates (the simulator node of each graph, each CLI run). The arithmetic is
the C code's, operation for operation and in its order, in IEEE-754 doubles (scipy's wheels are
built for the x86-64 baseline, without fused multiply-adds), so the iterates and the root are the
same bits as scipy's: ``tests/test_brent.py`` holds the two equal over many functions and brackets.

The method keeps the root bracketed between ``xcur`` (the best estimate) and ``xblk``, tries the
secant step (the bracket's ends are the last two estimates) or inverse quadratic extrapolation
(three points), and bisects whenever the trial would not shrink the bracket fast enough; it stops
when the bracket's half-width is below ``(xtol + rtol |xcur|) / 2`` (Brent 1973, ch. 4).
"""

from __future__ import annotations

import math
from collections.abc import Callable

XTOL = 2e-12  # scipy's default absolute tolerance on the root
RTOL = 4 * 2.220446049250313e-16  # scipy's default (and least) relative tolerance: 4 eps
MAXITER = 100  # scipy's default iteration limit


class BrentError(ValueError):
    """A bracket without a sign change, a NaN value or no convergence within the iterations."""


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    xtol: float = XTOL,
    rtol: float = RTOL,
    maxiter: int = MAXITER,
) -> float:
    """A root of ``f`` in the bracket [a, b] (f(a) and f(b) of opposite signs, or one zero), to
    ``xtol + rtol |x|``; the same float as ``scipy.optimize.brentq(f, a, b, xtol=xtol, rtol=rtol,
    maxiter=maxiter)``. BrentError where scipy raises (no sign change, f NaN, no convergence)."""
    if xtol <= 0:
        raise BrentError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < RTOL:
        raise BrentError(f"rtol too small ({rtol:g} < {RTOL:g})")

    def value(x: float) -> float:
        fx = float(f(x))
        if math.isnan(fx):
            raise BrentError(f"the function is NaN at {x!r}")
        return fx

    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = value(xpre), value(xcur)
    if fpre * fcur > 0:
        raise BrentError("f(a) and f(b) must have different signs")
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate (secant)
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate (inverse quadratic)
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            room = 3 * abs(sbis) - delta
            if 2 * abs(stry) < (abs(spre) if abs(spre) < room else room):  # C's MIN
                spre, scur = scur, stry  # a good short step
            else:
                spre = scur = sbis  # bisect
        else:
            spre = scur = sbis  # bisect
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = value(xcur)
    raise BrentError(f"no convergence in {maxiter} iterations (last estimate {xcur!r})")
