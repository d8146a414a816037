"""sim_core.fpmath: the CPU-independent elementary functions are accurate (against mpmath at 120
bits and against the platform's libm), exact at their special values, and its normal numbers
are normal, reproducible and extendable."""

import math

import numpy as np
import pytest
from numba import njit

from sim_core import fpmath as fm

mpmath = pytest.importorskip("mpmath")
mpmath.mp.prec = 120


@njit(cache=False)
def _map1(f, x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = f(x[i])
    return out


@njit(cache=False)
def _map2(f, a, b):
    out = np.empty_like(a)
    for i in range(a.size):
        out[i] = f(a[i], b[i])
    return out


def _ulps(got: float, ref) -> float:
    """|got - ref| in units of the last place of the double nearest ref."""
    r = float(ref)
    return float(abs(mpmath.mpf(got) - ref) / mpmath.mpf(np.spacing(abs(r)) if r else 5e-324))


RNG = np.random.default_rng(20261223)
ARGS = {
    "sin": np.concatenate([RNG.uniform(-20, 20, 3000), RNG.uniform(-1e5, 1e5, 500)]),
    "cos": np.concatenate([RNG.uniform(-20, 20, 3000), RNG.uniform(-1e5, 1e5, 500)]),
    "atan": np.concatenate([RNG.uniform(-5, 5, 3000), np.exp(RNG.uniform(-40, 40, 500))]),
    "exp": np.concatenate([RNG.uniform(-20, 20, 3000), RNG.uniform(-700, 700, 500)]),
    "log": np.concatenate([RNG.uniform(0, 10, 3000), np.exp(RNG.uniform(-700, 700, 500))]),
    "erfc": np.concatenate([RNG.uniform(-6, 6, 3000), RNG.uniform(6, 27, 500)]),
}
# within one unit in the last place (fdlibm's bound; measured 0.71-0.83), erfc within three
# (measured 2.3), of the true value
TRUE_ULPS = {"sin": 1.0, "cos": 1.0, "atan": 1.0, "exp": 1.0, "log": 1.0, "erfc": 3.0}


@pytest.mark.parametrize("name", sorted(TRUE_ULPS))
def test_each_function_is_within_its_bound_of_the_true_value(name):
    f, ref = getattr(fm, name), getattr(mpmath, name)
    x = ARGS[name]
    got = _map1(f, x)
    worst = max(_ulps(g, ref(mpmath.mpf(float(v)))) for g, v in zip(got, x, strict=True))
    assert worst <= TRUE_ULPS[name], worst


def test_atan2_is_within_two_ulps_in_every_quadrant():
    y = RNG.normal(size=4000) * np.exp(RNG.uniform(-5, 5, 4000))
    x = RNG.normal(size=4000) * np.exp(RNG.uniform(-5, 5, 4000))
    got = _map2(fm.atan2, y, x)
    worst = max(
        _ulps(g, mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b))))
        for g, a, b in zip(got, y, x, strict=True)
    )
    assert worst <= 2.0, worst


def test_pow_is_within_its_stated_bound():
    """pow(x, p) = exp(p log x): within 2 |p ln x| + 2 units in the last place (log's rounding
    carried by p into the exponent, the product's and exp's own)."""
    x = RNG.uniform(1e-6, 1.0, 3000)
    p = RNG.uniform(0.3, 4.0, 3000)
    got = _map2(fm.pow, x, p)
    for g, a, b in zip(got, x, p, strict=True):
        ref = mpmath.power(mpmath.mpf(float(a)), mpmath.mpf(float(b)))
        assert _ulps(g, ref) <= 2.0 * abs(b * math.log(a)) + 2.0, (a, b)


@pytest.mark.parametrize(
    "name,platform,x",
    [
        ("sin", math.sin, RNG.uniform(-1e3, 1e3, 200_000)),
        ("cos", math.cos, RNG.uniform(-1e3, 1e3, 200_000)),
        ("atan", math.atan, RNG.uniform(-50, 50, 200_000)),
        ("exp", math.exp, RNG.uniform(-700, 700, 200_000)),
        ("log", math.log, np.exp(RNG.uniform(-700, 700, 200_000))),
        ("erfc", math.erfc, RNG.uniform(-7, 27, 200_000)),
    ],
)
def test_each_function_is_close_to_the_platforms_over_many_arguments(name, platform, x):
    got = _map1(getattr(fm, name), x)
    ref = np.array([platform(v) for v in x.tolist()])
    ulps = np.abs(got - ref) / np.spacing(np.maximum(np.abs(got), np.abs(ref)))
    assert ulps.max() <= TRUE_ULPS[name] + 2.0  # both sides of the true value
    assert np.mean(got == ref) > 0.5  # mostly the same double: the same algorithms


SPECIAL = [0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, 5e-324, -5e-324, 1e300, -1e300]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (
        a == b and math.copysign(1, a) == math.copysign(1, b)
    )


def test_atan2_special_values_are_cs():
    for y in [*SPECIAL, math.nan]:
        for x in [*SPECIAL, math.nan]:
            assert _same(fm.atan2(y, x), math.atan2(y, x)), (y, x)


@pytest.mark.parametrize("name", ["sin", "cos", "atan", "exp", "erfc"])
def test_special_values_are_cs(name):
    f, platform = getattr(fm, name), getattr(math, name)
    for x in [*SPECIAL, math.nan, 709.78, 710.0, -745.2, -746.0, 1e-20, 2.0**-60]:
        try:
            want = platform(x)
        except (ValueError, OverflowError):
            want = math.nan if name in ("sin", "cos") else math.inf
        assert _same(f(x), want) or abs(f(x) - want) <= 2 * np.spacing(abs(want)), (x, f(x), want)


def test_log_and_pow_edges():
    assert fm.log(1.0) == 0.0 and fm.log(0.0) == -math.inf and math.isnan(fm.log(-1.0))
    assert fm.log(math.inf) == math.inf and math.isnan(fm.log(math.nan))
    assert fm.pow(0.0, 1.3) == 0.0 and fm.pow(1.0, 7.7) == 1.0 and fm.pow(0.3, 0.0) == 1.0
    assert fm.pow(0.0, -1.0) == math.inf and math.isnan(fm.pow(-0.5, 1.5))


def test_sin_and_cos_beyond_the_exact_reduction_are_the_platforms():
    for x in (2.0e6, -3.7e9, 1e300):
        assert fm.sin(x) == math.sin(x) and fm.cos(x) == math.cos(x)


def test_standard_normal_is_normal():
    z = fm.standard_normal(np.random.default_rng(1), 200_000)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    # Kolmogorov-Smirnov against Phi (from fpmath.erfc): D below its 1 % critical value
    s = np.sort(z)
    cdf = np.array([0.5 * fm.erfc(-v / math.sqrt(2.0)) for v in s.tolist()])
    n = len(s)
    d = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert d < 1.63 / math.sqrt(n), d
    # the tails are there: P(|z| > 3) = 0.0027
    assert 0.002 < np.mean(np.abs(z) > 3.0) < 0.0035


def test_standard_normal_is_reproducible_and_a_longer_draw_extends_a_shorter():
    a = fm.standard_normal(np.random.default_rng([7, 2]), 101)
    b = fm.standard_normal(np.random.default_rng([7, 2]), 250)
    assert np.array_equal(a, b[:101])
    c = fm.standard_normal(np.random.default_rng([7, 2]), (25, 4))
    assert c.shape == (25, 4) and np.array_equal(c.ravel(), b[:100])
    # two uniforms per pair, whatever the count
    rng = np.random.default_rng(3)
    fm.standard_normal(rng, 5)
    ref = np.random.default_rng(3)
    ref.random(6)
    assert rng.random() == ref.random()
