"""sim_core.brent: Brent's method gives scipy.optimize.brentq's root to the bit, its iterates
included (the same function calls in the same order), and refuses what scipy refuses."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq as scipy_brentq

from sim_core.brent import BrentError, brentq

RNG = np.random.default_rng(20261224)


def _recorded(f):
    calls = []

    def g(x):
        calls.append(x)
        return f(x)

    return g, calls


def _functions():
    """Smooth, flat, steep, kinked and polynomial functions with a root in [0, 1], and the event
    kind the simulator solves for: a cubic interpolant's component crossing a level."""
    out = [
        lambda x: x - 0.3,
        lambda x: math.sin(5 * x) - 0.2,
        lambda x: (x - 0.7) ** 3,
        lambda x: math.exp(20 * (x - 0.5)) - 1.0,
        lambda x: abs(x - 0.25) ** 0.5 * math.copysign(1.0, x - 0.25),
        lambda x: math.atan(1e6 * (x - 0.61)),
        lambda x: x**9 - 0.001,
    ]
    for _ in range(60):
        c = RNG.normal(size=2)
        r = RNG.uniform(0.05, 0.95)
        out.append(lambda x, c=c, r=r: (x - r) * (c[0] ** 2 + 0.01 + c[1] * x * x))
        p = RNG.normal(size=2)
        y0, y1 = -abs(RNG.normal()) - 1e-3, abs(RNG.normal()) + 1e-3
        # a cubic Hermite segment from y0 < 0 to y1 > 0 with random slopes
        out.append(
            lambda x, p=p, y0=y0, y1=y1: (
                (2 * x**3 - 3 * x**2 + 1) * y0
                + (x**3 - 2 * x**2 + x) * p[0]
                + (-2 * x**3 + 3 * x**2) * y1
                + (x**3 - x**2) * p[1]
            )
        )
    return out


@pytest.mark.parametrize("xtol", [2e-12, 1e-12, 1e-6])
def test_the_root_and_every_iterate_are_scipys(xtol):
    compared = 0
    for f in _functions():
        a, b = 0.0, 1.0
        if f(a) * f(b) > 0:
            continue  # a random cubic without a sign change on [0, 1]
        g1, ours = _recorded(f)
        g2, theirs = _recorded(f)
        try:
            x2 = scipy_brentq(g2, a, b, xtol=xtol)
        except RuntimeError:  # no convergence within the iterations: ours neither
            with pytest.raises(BrentError, match="no convergence"):
                brentq(g1, a, b, xtol=xtol)
        else:
            x1 = brentq(g1, a, b, xtol=xtol)
            assert x1 == x2 and math.copysign(1.0, x1) == math.copysign(1.0, x2)
        assert ours == theirs
        compared += 1
    assert compared > 60


def test_brackets_given_either_way_round_and_roots_at_the_ends():
    f = lambda x: math.cos(3 * x) - 0.4  # noqa: E731
    assert brentq(f, 1.0, 0.0) == scipy_brentq(f, 1.0, 0.0)
    assert brentq(f, 0.0, 0.5) == scipy_brentq(f, 0.0, 0.5)
    assert brentq(lambda x: x - 2.0, 2.0, 3.0) == 2.0
    assert brentq(lambda x: x - 3.0, 2.0, 3.0) == 3.0


def test_what_scipy_refuses_is_refused():
    with pytest.raises(BrentError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(BrentError, match="NaN"):
        brentq(lambda x: math.nan, -1.0, 1.0)
    with pytest.raises(BrentError, match="xtol"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(BrentError, match="rtol"):
        brentq(lambda x: x, -1.0, 1.0, rtol=1e-17)
    with pytest.raises(BrentError, match="no convergence in 3"):
        brentq(lambda x: (x - 0.7) ** 3, 0.0, 1.0, maxiter=3)
    with pytest.raises(RuntimeError):
        scipy_brentq(lambda x: (x - 0.7) ** 3, 0.0, 1.0, maxiter=3)
