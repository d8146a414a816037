"""The peak refinement compiled over whole series (numba), for sim_core.evaluation.

The rule is :func:`sim_core.refinement.raised_at`, stated there once; here it is inlined into
loops over a run's samples. Compiled with ``error_model="numpy"``: the division is IEEE-754's (a
repeated time gives an infinite or NaN difference, which no comparison of the rule admits), not
a ZeroDivisionError, and without ``fastmath`` nothing is reassociated or fused, so each element is
the same float as the rule run by the interpreter.
"""

from numba import njit

from .refinement import raised_at

_raised_at = njit(cache=True, error_model="numpy", inline="always")(raised_at)


@njit(cache=True, error_model="numpy")
def raise_local_maxima(t, v, r):
    """r = v with each interior local maximum raised (refinement.raised_at); t, v, r of one
    length, t in s."""
    n = v.shape[0]
    for i in range(n):
        r[i] = v[i]
    for i in range(1, n - 1):
        r[i] = _raised_at(t[i - 1], t[i], t[i + 1], v[i - 1], v[i], v[i + 1])


@njit(cache=True, error_model="numpy")
def raise_local_extrema(t, v, up, down):
    """up = v with each interior local maximum raised, down = -v with each interior local
    maximum of -v (a minimum of v) raised (refinement.raised_at): both signs of
    evaluation.refined in one pass."""
    n = v.shape[0]
    for i in range(n):
        up[i] = v[i]
        down[i] = -1.0 * v[i]
    for i in range(1, n - 1):
        t0, t1, t2 = t[i - 1], t[i], t[i + 1]
        up[i] = _raised_at(t0, t1, t2, v[i - 1], v[i], v[i + 1])
        down[i] = _raised_at(t0, t1, t2, -1.0 * v[i - 1], -1.0 * v[i], -1.0 * v[i + 1])
