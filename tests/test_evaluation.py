"""Eq. (13), (14), (15) by hand-worked cases (the kernel's loads at hand-built states: test_hand_derivations)."""

import numpy as np
import pytest

from sim_core import layout as L
from sim_core.evaluation import (
    DANGER,
    FAILURE,
    SUCCESS,
    bending_moment,
    evaluate,
    hinge_requirement,
    margin,
    peak,
)


def test_eq14_hinge_requirement():
    # 8 x 4.62 x 3.7 x 0.8^2 / (2 x 2.4) = 18.2 N m (Table 2 rounds to 18)
    assert hinge_requirement(8, 4.62, 3.7, 0.8, 2.4) == pytest.approx(18.2, abs=0.05)
    assert hinge_requirement(8, 4.62, 3.7, 0.8, 2.4) == pytest.approx(8 * 4.62 * 3.7 * 0.64 / 4.8)


@pytest.mark.parametrize(
    ("F_ZAw", "M_B", "M_C", "expected"),
    [
        (10.0, 5.0, -3.0, 10 * 0.8 / 8 + 3.0),  # opposite: + sgn(M_B) min(|M_B|, |M_C|)
        (10.0, -2.0, 6.0, 1.0 - 2.0),  # opposite, M_B negative
        (10.0, 5.0, 3.0, 1.0),  # same direction: no hinge term
        (-8.0, -1.0, -4.0, -0.8),
        (0.0, 0.0, -4.0, 0.0),  # product zero: the ">= 0" branch
    ],
)
def test_eq15_bending(F_ZAw, M_B, M_C, expected):
    assert bending_moment(F_ZAw, M_B, M_C, 0.8) == pytest.approx(expected)


def test_eq13_margin():
    t = np.arange(8.0)
    v = np.array([0.0, 2.0, 4.0, 2.0, -2.0, -3.0, -2.0, 0.0])  # extremes 4 and -3, symmetric
    # min(min - low, high - max): min(-3 + 4, 5 - 4) = 1
    assert margin(t, v, -4.0, 5.0) == pytest.approx(1.0)
    assert margin(t, v, None, 18.0) == pytest.approx(14.0)
    assert margin(t, v, -2.0, 5.0) == pytest.approx(-1.0)


def test_peak_refines_a_sampled_parabola():
    t = np.array([0.0, 0.3, 0.7, 1.0])
    v = 2.0 - (t - 0.5) ** 2
    assert peak(t, v) == pytest.approx(2.0)
    assert peak(t, -v, -1.0) == pytest.approx(-2.0)


def test_status_rules(cfg):
    lim = cfg.limits
    t = np.arange(3.0)
    aux = np.zeros((3, L.N_AUX))
    locked = {"right": 1.0, "left": 0.5}
    assert evaluate(t, aux, lim, locked, 3.0).status == SUCCESS
    aux[1, L.A_M_HINGE_B] = 19.0
    ev = evaluate(t, aux, lim, locked, 3.0)
    assert ev.status == DANGER and ev.danger_reasons == ["hinge_moment"]
    ev = evaluate(t, aux, lim, {"right": None, "left": 0.5}, 3.0)
    assert ev.status == FAILURE and "right wing not locked" in ev.failure_reason
