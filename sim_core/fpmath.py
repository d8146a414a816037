"""Elementary functions that give the same bits on every x86-64 CPU, for the compiled kernels.

The platform's ``sin``, ``cos``, ``atan2``, ``exp``, ``log``, ``pow`` and ``erfc`` (glibc's
libm, which numba's ``math.*``, Python's ``math`` and its ``**`` call) pick an implementation by
the CPU they run on: with FMA and without it they differ in the last bit now and then (even
``x ** 2``), and a run then takes another step somewhere and ends elsewhere in its last digits.
numpy's own vector loops are chosen by CPU too (AVX2, AVX-512), and its
``Generator.standard_normal`` calls the platform's ``exp`` and ``log1p`` in the ziggurat's tails
(about one draw in twenty million differs between the two). So everything a run computes goes
through the functions here instead: they use only IEEE-754 additions, multiplications, divisions
and square roots (each correctly rounded, and numba fuses no multiply-add without ``fastmath``),
so they round the same way on every CPU.

The algorithms are those of fdlibm (Sun Microsystems, 1993) in the form FreeBSD's msun keeps
them: argument reduction by pi/2 in three parts (Cody and Waite), the minimax polynomials of
``__kernel_sin`` and ``__kernel_cos``, ``atan`` by four breakpoints and an odd polynomial,
``atan2`` from it by quadrant, ``exp`` by ``2^k exp(r)`` with a rational form for ``exp(r)``,
``log`` by ``2^k (1 + f)``, ``erfc`` by rational forms on four intervals. Against the true value
(``tests/test_fpmath.py``, mpmath at 120 bits): ``sin``, ``cos``, ``atan``, ``exp`` and ``log``
within one unit in the last place, ``atan2`` within two, ``erfc`` within three; against the
platform's over a million arguments, within those bounds plus its own. The bit-level steps of
the C code (high words) are written with ``frexp``, comparisons and Veltkamp's split.

Ranges: ``sin`` and ``cos`` reduce exactly for |x| < 2^20 pi/2 (1.6e6 rad); larger arguments,
which no state of the aircraft has, fall back to the platform's function. ``pow(x, p)`` is for
x >= 0 (the absorber's engagement fraction): ``exp(p log x)``, within 2 |p ln x| + 2 units in
the last place. :func:`standard_normal` draws normal numbers from a numpy Generator's uniform
doubles (which are the same everywhere) by the Box-Muller transform.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- exp -----------------------------------------------------------------------------------------
_LN2_HI = 6.93147180369123816490e-01  # 0x3fe62e42 fee00000: ln 2, its first 32 bits
_LN2_LO = 1.90821492927058770002e-10  # 0x3dea39ef 35793c76: the rest
_INV_LN2 = 1.44269504088896338700e00  # 0x3ff71547 652b82fe
_EXP_P1 = 1.66666666666666019037e-01
_EXP_P2 = -2.77777777770155933842e-03
_EXP_P3 = 6.61375632143793436117e-05
_EXP_P4 = -1.65339022054652515390e-06
_EXP_P5 = 4.13813679705723846039e-08
_EXP_OVER = 7.09782712893383973096e02  # above: +inf
_EXP_UNDER = -7.45133219101941108420e02  # below: 0
_HALF_LN2 = 0.5 * 6.93147180559945309417e-01
_THREE_HALF_LN2 = 1.5 * 6.93147180559945309417e-01
_TWO_M28 = 2.0**-28

# -- log -----------------------------------------------------------------------------------------
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_SQRT_HALF = 0.70710678118654752440

# -- sin, cos ------------------------------------------------------------------------------------
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_PIO4 = 7.85398163397448278999e-01
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # the first 33 bits of pi/2
_PIO2_1T = 6.07710050650619224932e-11  # pi/2 - _PIO2_1
_PIO2_2 = 6.07710050630396597660e-11  # the second 33 bits
_PIO2_2T = 2.02226624879595063154e-21
_PIO2_3 = 2.02226624871116645580e-21  # the third 33 bits
_PIO2_3T = 8.47842766036889956997e-32
_TO_INT = 6755399441055744.0  # 1.5 * 2^52: adding and subtracting it rounds to an integer
_REDUCE_MAX = 1647099.0  # just under 2^20 pi/2: the three-part reduction is exact below
_TWO_M27 = 2.0**-27

# -- atan, atan2 ---------------------------------------------------------------------------------
_ATAN_HI = (
    4.63647609000806093515e-01,  # atan(0.5)
    7.85398163397448278999e-01,  # atan(1)
    9.82793723247329054082e-01,  # atan(1.5)
    1.57079632679489655800e00,  # atan(inf)
)
_ATAN_LO = (
    2.26987774529616870924e-17,
    3.06161699786838301793e-17,
    1.39033110312309984516e-17,
    6.12323399573676603587e-17,
)
_AT0 = 3.33333333333329318027e-01
_AT1 = -1.99999999998764832476e-01
_AT2 = 1.42857142725034663711e-01
_AT3 = -1.11111104054623557880e-01
_AT4 = 9.09088713343650656196e-02
_AT5 = -7.69187620504482999495e-02
_AT6 = 6.66107313738753120669e-02
_AT7 = -5.83357013379057348645e-02
_AT8 = 4.97687799461593236017e-02
_AT9 = -3.65315727442169155270e-02
_AT10 = 1.62858201153657823623e-02
_PI = 3.1415926535897931160e00
_PI_LO = 1.2246467991473531772e-16  # pi - _PI
_PIO2 = 1.5707963267948965580e00
_TWO_66 = 2.0**66
_TWO_PI = 6.28318530717958647692e00

# -- erfc ----------------------------------------------------------------------------------------
_ERX = 8.45062911510467529297e-01
_PP = (
    1.28379167095512558561e-01,
    -3.25042107247001499370e-01,
    -2.84817495755985104766e-02,
    -5.77027029648944159157e-03,
    -2.37630166566501626084e-05,
)
_QQ = (
    3.97917223959155352819e-01,
    6.50222499887672944485e-02,
    5.08130628187576562776e-03,
    1.32494738004321644526e-04,
    -3.96022827877536812320e-06,
)
_PA = (
    -2.36211856075265944077e-03,
    4.14856118683748331666e-01,
    -3.72207876035701323847e-01,
    3.18346619901161753674e-01,
    -1.10894694282396677476e-01,
    3.54783043256182359371e-02,
    -2.16637559486879084300e-03,
)
_QA = (
    1.06420880400844228286e-01,
    5.40397917702171048937e-01,
    7.18286544141962662868e-02,
    1.26171219808761642112e-01,
    1.36370839120290507362e-02,
    1.19844998467991074170e-02,
)
_RA = (
    -9.86494403484714822705e-03,
    -6.93858572707181764372e-01,
    -1.05586262253232909814e01,
    -6.23753324503260060396e01,
    -1.62396669462573470355e02,
    -1.84605092906711035994e02,
    -8.12874355063065934246e01,
    -9.81432934416914548592e00,
)
_SA = (
    1.96512716674392571292e01,
    1.37657754143519042600e02,
    4.34565877475229228821e02,
    6.45387271733267880336e02,
    4.29008140027567833386e02,
    1.08635005541779435134e02,
    6.57024977031928170135e00,
    -6.04244152148580987438e-02,
)
_RB = (
    -9.86494292470009928597e-03,
    -7.99283237680523006574e-01,
    -1.77579549177547519889e01,
    -1.60636384855821916062e02,
    -6.37566443368389627722e02,
    -1.02509513161107724954e03,
    -4.83519191608651397019e02,
)
_SB = (
    3.03380607434824582924e01,
    3.25792512996573918826e02,
    1.53672958608443695994e03,
    3.19985821950859553908e03,
    2.55305040643316442583e03,
    4.74528541206955367215e02,
    -2.24409524465858183362e01,
)
_ERFC_MID = 2.857142857142857  # 1 / 0.35: the two rational forms of the tail meet here
_SPLIT = 134217729.0  # 2^27 + 1: Veltkamp's split of a double into two halves of 26 bits


@njit(cache=True)
def exp(x):
    """e^x."""
    if x != x:
        return x + x
    if x > _EXP_OVER:
        return math.inf
    if x < _EXP_UNDER:
        return 0.0
    ax = abs(x)
    k = 0
    hi = x
    lo = 0.0
    if ax > _HALF_LN2:
        if ax < _THREE_HALF_LN2:
            if x >= 0.0:
                hi, lo, k = x - _LN2_HI, _LN2_LO, 1
            else:
                hi, lo, k = x + _LN2_HI, -_LN2_LO, -1
        else:
            k = int(_INV_LN2 * x + (0.5 if x >= 0.0 else -0.5))  # truncated, as C's (int)
            t = float(k)
            hi = x - t * _LN2_HI
            lo = t * _LN2_LO
        r = hi - lo
    elif ax < _TWO_M28:
        return 1.0 + x
    else:
        r = x
    t = r * r
    c = r - t * (_EXP_P1 + t * (_EXP_P2 + t * (_EXP_P3 + t * (_EXP_P4 + t * _EXP_P5))))
    if k == 0:
        return 1.0 - ((r * c) / (c - 2.0) - r)
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    return math.ldexp(y, k)


@njit(cache=True)
def log(x):
    """The natural logarithm of x (NaN below 0, -inf at 0)."""
    if x != x or x < 0.0:
        return math.nan
    if x == 0.0:
        return -math.inf
    if math.isinf(x):
        return x
    m, e = math.frexp(x)  # x = m 2^e, 0.5 <= m < 1
    if m < _SQRT_HALF:
        m *= 2.0
        e -= 1
    f = m - 1.0  # exact: m in [sqrt(1/2), sqrt(2))
    k = float(e)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    R = t2 + t1
    hfsq = 0.5 * f * f
    return k * _LN2_HI - ((hfsq - (s * (hfsq + R) + k * _LN2_LO)) - f)


@njit(cache=True)
def pow(x, p):
    """x^p for x >= 0 (NaN for x < 0): exp(p log x), exact at x = 0 and x = 1 and for p = 0."""
    if p == 0.0 or x == 1.0:
        return 1.0
    if x == 0.0:
        return 0.0 if p > 0.0 else math.inf
    return exp(p * log(x))


@njit(cache=True)
def _kernel_sin(x, y, iy):
    """sin(x + y) for |x| <= pi/4, y the tail of x (used when iy is 1)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    if iy == 0:
        return x + v * (_S1 + z * r)
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@njit(cache=True)
def _kernel_cos(x, y):
    """cos(x + y) for |x| <= pi/4, y the tail of x."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@njit(cache=True)
def _reduce(x):
    """(n, y0, y1): x = n pi/2 + y0 + y1 with |y0 + y1| <= pi/4, for |x| < _REDUCE_MAX."""
    fn = (x * _INV_PIO2 + _TO_INT) - _TO_INT
    n = int(fn)
    r = x - fn * _PIO2_1
    w = fn * _PIO2_1T
    j = math.frexp(x)[1]
    y0 = r - w
    if j - math.frexp(y0)[1] > 16:  # cancellation: the second 33 bits of pi/2
        t = r
        w = fn * _PIO2_2
        r = t - w
        w = fn * _PIO2_2T - ((t - r) - w)
        y0 = r - w
        if j - math.frexp(y0)[1] > 49:  # and the third
            t = r
            w = fn * _PIO2_3
            r = t - w
            w = fn * _PIO2_3T - ((t - r) - w)
            y0 = r - w
    y1 = (r - y0) - w
    return n, y0, y1


@njit(cache=True)
def sin(x):
    """sin(x), x in rad."""
    ax = abs(x)
    if ax <= _PIO4:
        if ax < _TWO_M27:
            return x
        return _kernel_sin(x, 0.0, 0)
    if x != x or math.isinf(x):
        return x - x
    if ax >= _REDUCE_MAX:
        return math.sin(x)
    n, y0, y1 = _reduce(x)
    q = n & 3
    if q == 0:
        return _kernel_sin(y0, y1, 1)
    if q == 1:
        return _kernel_cos(y0, y1)
    if q == 2:
        return -_kernel_sin(y0, y1, 1)
    return -_kernel_cos(y0, y1)


@njit(cache=True)
def cos(x):
    """cos(x), x in rad."""
    ax = abs(x)
    if ax <= _PIO4:
        if ax < _TWO_M27:
            return 1.0
        return _kernel_cos(x, 0.0)
    if x != x or math.isinf(x):
        return x - x
    if ax >= _REDUCE_MAX:
        return math.cos(x)
    n, y0, y1 = _reduce(x)
    q = n & 3
    if q == 0:
        return _kernel_cos(y0, y1)
    if q == 1:
        return -_kernel_sin(y0, y1, 1)
    if q == 2:
        return -_kernel_cos(y0, y1)
    return _kernel_sin(y0, y1, 1)


@njit(cache=True)
def atan(x):
    """The arc tangent of x, in (-pi/2, pi/2)."""
    if x != x:
        return x + x
    ax = abs(x)
    if ax >= _TWO_66:
        return math.copysign(_ATAN_HI[3] + _ATAN_LO[3], x)
    if ax < 0.4375:
        if ax < _TWO_M27:
            return x
        idx = -1
        t = x
    elif ax < 0.6875:
        idx = 0
        t = (2.0 * ax - 1.0) / (2.0 + ax)
    elif ax < 1.1875:
        idx = 1
        t = (ax - 1.0) / (ax + 1.0)
    elif ax < 2.4375:
        idx = 2
        t = (ax - 1.5) / (1.0 + 1.5 * ax)
    else:
        idx = 3
        t = -1.0 / ax
    z = t * t
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if idx < 0:
        return t - t * (s1 + s2)
    z = _ATAN_HI[idx] - ((t * (s1 + s2) - _ATAN_LO[idx]) - t)
    return -z if x < 0.0 else z


@njit(cache=True)
def atan2(y, x):
    """The angle of the point (x, y) from the +x axis, in [-pi, pi], rad (C's atan2)."""
    if x != x or y != y:
        return x + y
    if x == 1.0:
        return atan(y)
    neg_y = math.copysign(1.0, y) < 0.0
    neg_x = math.copysign(1.0, x) < 0.0
    if y == 0.0:
        if not neg_x:
            return y  # +-0
        return -_PI if neg_y else _PI
    if x == 0.0:
        return -_PIO2 if neg_y else _PIO2
    if math.isinf(x):
        if math.isinf(y):
            z = 0.25 * _PI if not neg_x else 0.75 * _PI
        else:
            z = 0.0 if not neg_x else _PI
        return -z if neg_y else z
    if math.isinf(y):
        return -_PIO2 if neg_y else _PIO2
    k = math.frexp(y)[1] - math.frexp(x)[1]
    if k > 60:  # |y/x| > 2^60
        z = _PIO2 + 0.5 * _PI_LO
        return -z if neg_y else z
    if neg_x and k < -60:  # 0 > |y|/x > -2^-60
        z = 0.0
    else:
        z = atan(abs(y / x))
    if not neg_x:
        return -z if neg_y else z
    if not neg_y:
        return _PI - (z - _PI_LO)
    return (z - _PI_LO) - _PI


@njit(cache=True)
def erfc(x):
    """The complementary error function 1 - erf(x)."""
    if x != x:
        return x + x
    if math.isinf(x):
        return 0.0 if x > 0.0 else 2.0
    ax = abs(x)
    if ax < 0.84375:
        if ax < 2.0**-56:
            return 1.0 - x
        z = x * x
        r = _PP[0] + z * (_PP[1] + z * (_PP[2] + z * (_PP[3] + z * _PP[4])))
        s = 1.0 + z * (_QQ[0] + z * (_QQ[1] + z * (_QQ[2] + z * (_QQ[3] + z * _QQ[4]))))
        y = r / s
        if x < 0.25:
            return 1.0 - (x + x * y)
        return 0.5 - (x * y + (x - 0.5))
    if ax < 1.25:
        s = ax - 1.0
        P = _PA[0] + s * (
            _PA[1] + s * (_PA[2] + s * (_PA[3] + s * (_PA[4] + s * (_PA[5] + s * _PA[6]))))
        )
        Q = 1.0 + s * (
            _QA[0] + s * (_QA[1] + s * (_QA[2] + s * (_QA[3] + s * (_QA[4] + s * _QA[5]))))
        )
        if x >= 0.0:
            return (1.0 - _ERX) - P / Q
        return 1.0 + (_ERX + P / Q)
    if ax >= 28.0:
        return 0.0 if x > 0.0 else 2.0
    if x < -6.0:
        return 2.0
    s = 1.0 / (ax * ax)
    if ax < _ERFC_MID:
        R = _RA[0] + s * (
            _RA[1]
            + s * (_RA[2] + s * (_RA[3] + s * (_RA[4] + s * (_RA[5] + s * (_RA[6] + s * _RA[7])))))
        )
        S = 1.0 + s * (
            _SA[0]
            + s
            * (
                _SA[1]
                + s
                * (_SA[2] + s * (_SA[3] + s * (_SA[4] + s * (_SA[5] + s * (_SA[6] + s * _SA[7])))))
            )
        )
    else:
        R = _RB[0] + s * (
            _RB[1] + s * (_RB[2] + s * (_RB[3] + s * (_RB[4] + s * (_RB[5] + s * _RB[6]))))
        )
        S = 1.0 + s * (
            _SB[0]
            + s * (_SB[1] + s * (_SB[2] + s * (_SB[3] + s * (_SB[4] + s * (_SB[5] + s * _SB[6])))))
        )
    c = ax * _SPLIT
    z = c - (c - ax)  # ax to 26 bits, so that z * z is exact
    r = exp(-z * z - 0.5625) * exp((z - ax) * (z + ax) + R / S)
    return r / ax if x > 0.0 else 2.0 - r / ax


@njit(cache=True)
def _box_muller(u, out):
    """out[i] for i < len(out) from the uniform pairs (u[2k], u[2k+1]) in [0, 1)."""
    n = out.shape[0]
    for k in range((n + 1) // 2):
        r = math.sqrt(-2.0 * log(1.0 - u[2 * k]))  # 1 - u in (0, 1]
        a = _TWO_PI * u[2 * k + 1]
        out[2 * k] = r * cos(a)
        if 2 * k + 1 < n:
            out[2 * k + 1] = r * sin(a)


def standard_normal(rng: np.random.Generator, size: int | tuple[int, ...]) -> np.ndarray:
    """Standard normal numbers of the given size from ``rng``: two of its uniform doubles
    (``rng.random``, the same bits on every machine) per pair, by the Box-Muller transform with
    this module's functions. Consumes 2 ceil(n / 2) uniforms for n numbers."""
    if isinstance(size, int):
        shape, n = (size,), size
    else:
        shape = tuple(size)
        n = int(np.prod(shape, dtype=np.int64))
    u = rng.random(2 * ((n + 1) // 2))
    out = np.empty(n)
    _box_muller(u, out)
    return out.reshape(shape)
