"""sim_core.dop853 is scipy's DOP853: on the aircraft's equations (the left wing's stroke in
flight), from each point scipy's solver steps from, it takes the step scipy takes, lands on the
same state and proposes the same next step, to the rounding that scipy's BLAS sums add. (The
error estimate is a sum of nearly cancelling stage terms: another summation order moves it by
about 1e-8, so over a whole run the two step sequences drift apart: the reason the sums are
written out in a fixed order at all.)"""

import numpy as np
from scipy import integrate

from sim_core import dop853
from sim_core import layout as L
from sim_core.dynamics import WORK_SIZE, rhs
from sim_core.model import build_model, initial_state

RTOL = ATOL = 1e-9
H0 = 1e-4  # s, the first step
T_END = 0.25  # s: the stroke until just before the left wing's arrival
# The error estimate sums twelve stage terms that nearly cancel (the weights E5 and E3 sum to 0):
# it keeps about 6 of its 16 digits, so a step derived from it (its -1/8 power) agrees with
# scipy's to about 1e-6 (measured: 1.0e-6 at most over this segment, 6e-8 next)
PROPOSAL_RTOL = 1e-5


def _segment(cfg):
    model = build_model(cfg)
    mode = np.array([L.MODE_HELD, L.MODE_FREE], dtype=np.int64)
    return model, mode, initial_state(model)


def test_each_step_is_scipys(cfg):
    model, mode, y0 = _segment(cfg)
    work, aux = np.empty(WORK_SIZE), np.empty(L.N_AUX)

    def fun(_t, y):
        f = np.empty(L.N_STATE)
        rhs(y, mode, model.P, model.plates, model.table, f, aux, work)
        return f

    ref = integrate.DOP853(fun, 0.0, y0, np.inf, rtol=RTOL, atol=ATOL, first_step=H0)
    K = np.zeros((dop853.N_STAGES_EXTENDED, L.N_STATE))
    ytmp, out, steps, rejected = np.empty(L.N_STATE), np.empty(3), 0, 0
    while ref.t < T_END:
        t0, y0_, f0, h0 = ref.t, ref.y.copy(), ref.f.copy(), ref.h_abs
        ref.step()
        assert ref.status == "running"
        K[0] = f0
        y_new = np.empty(L.N_STATE)
        code = dop853.step(
            t0, y0_, h0, np.inf, RTOL, ATOL, K, mode, model.P, model.plates, model.table, work,
            y_new, np.empty(L.N_AUX), ytmp, out,
        )  # fmt: skip
        assert code == dop853.ACCEPTED
        if ref.t != t0 + h0:  # scipy rejected h0: so did this, its shrink within the estimate's
            assert out[0] != t0 + h0 and abs(out[1] - (ref.t - t0)) <= PROPOSAL_RTOL * out[1]
            rejected += 1
            continue
        assert out[0] == ref.t and out[1] == ref.t - t0  # the same step taken
        scale = np.abs(ref.y) + 1.0
        assert np.all(np.abs(y_new - ref.y) <= 1e-13 * scale)
        assert abs(out[2] - ref.h_abs) <= PROPOSAL_RTOL * ref.h_abs  # the next step proposed
        # the dense output inside the step
        F = np.empty((dop853.INTERPOLATOR_POWER, L.N_STATE))
        assert not dop853.dense_coefficients(
            y0_, y_new, out[1], K.copy(), mode, model.P, model.plates, model.table, work, ytmp,
            np.empty(L.N_AUX), F,
        )  # fmt: skip
        for x in (0.13, 0.5, 0.91):
            t = t0 + x * (ref.t - t0)
            mid = np.empty(L.N_STATE)
            dop853.dense_at(t, t0, out[1], y0_, F, mid)
            assert np.all(np.abs(mid - ref.dense_output()(t)) <= 1e-12 * scale)
        steps += 1
    assert steps > 30 and rejected > 10  # both paths (the table's kinks reject many steps)
    assert ref.y[L.Y_THETA_C] > 2.0  # the left wing is well into its stroke


def test_a_rejected_step_shrinks_and_the_next_does_not_grow(cfg):
    """A first step far too long is rejected until accepted; the step proposed after a
    rejection is no longer than the one taken (scipy's rule)."""
    model, mode, y0 = _segment(cfg)
    work = np.empty(WORK_SIZE)
    K = np.zeros((dop853.N_STAGES_EXTENDED, L.N_STATE))
    aux, ytmp, out = np.empty(L.N_AUX), np.empty(L.N_STATE), np.empty(3)
    rhs(y0, mode, model.P, model.plates, model.table, K[0], aux, work)
    y_new = np.empty(L.N_STATE)
    code = dop853.step(
        0.0, y0, 5.0, np.inf, 1e-12, 1e-12, K, mode, model.P, model.plates, model.table, work,
        y_new, aux, ytmp, out,
    )  # fmt: skip
    assert code == dop853.ACCEPTED
    assert out[1] < 5.0 * dop853.MIN_FACTOR  # shrunk at least once
    assert out[2] <= out[1]
