"""The peak refinement's rule, stated once (sim_core.evaluation: "Extremes").

A series sampled at the integrator's steps under-reads a peak that falls between two of them; each
interior local maximum is raised to the vertex of the parabola through it and its two neighbours.
The rule is plain arithmetic on floats: the compiled loops over whole series
(:mod:`sim_core.refinement_kernels`, numba) inline it, and a stream followed a sample at a time
(sim_core.evaluation.RunningExtrema, the monitor node) calls it as it is; with the same IEEE-754
operations in the same order and nothing fused or reassociated (numba without ``fastmath``), both
give the same floats.
"""

from __future__ import annotations


def raised_at(t0: float, t1: float, t2: float, v0: float, v1: float, v2: float) -> float:
    """The sample v1 at t1 of a series, raised to the vertex of the parabola through it and its
    neighbours (t0, v0), (t2, v2) when it is a local maximum with increasing times around it and
    the vertex lies between them (sim_core.evaluation.refined). Times in s, values in any one
    unit. A repeated time is no local maximum (no division by zero)."""
    if not (t0 < t1 and t1 < t2 and v1 >= v0 and v1 >= v2):
        return v1  # not a local maximum with increasing times around it
    # divided differences of the interpolating parabola
    d1 = (v1 - v0) / (t1 - t0)
    d2 = ((v2 - v1) / (t2 - t1) - d1) / (t2 - t0)
    if not d2 < 0.0:
        return v1  # no maximum of the parabola
    # its vertex
    tv = 0.5 * (t0 + t1) - d1 / (2.0 * d2)
    top = v0 + d1 * (tv - t0) + d2 * (tv - t0) * (tv - t1)
    if t0 <= tv and tv <= t2 and not v1 >= top:
        return top  # the larger of the sample and the vertex (a NaN vertex propagates)
    return v1
