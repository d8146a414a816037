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
    failure_cause,
    hinge_requirement,
    lock_slack,
    margin,
    peak,
    time_to_lock,
    wing_cause,
)
from sim_core.interface.names import (
    CONTACT_FAILURE,
    DIVERGED_FAILURE,
    HELD_BY_AIR,
    NOT_RELEASED,
    NUMERICAL,
    STILL_MOVING,
    TIPS_IN_CONTACT,
    UNKNOWN_CAUSE,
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


# ---- failure causes and lock slack ----------------------------------------------------------
def _end(theta_deg, rate_deg_s, released=True):
    return {"theta_deg": theta_deg, "rate_deg_s": rate_deg_s, "released": released}


def test_wing_cause_rule_by_hand(cfg):
    """Default rule: still moving when rate >= 5 deg/s and (180 - theta) / rate <= 2 s."""
    rule = cfg.evaluation.failure_cause
    assert (rule.lock_horizon_s, rule.min_rate_deg_s) == (2.0, 5.0)
    assert time_to_lock(170.0, 50.0) == pytest.approx(0.2)
    assert time_to_lock(170.0, 0.0) == time_to_lock(170.0, -3.0) == float("inf")
    assert wing_cause(_end(170.0, 50.0), rule) == STILL_MOVING  # 0.2 s from the lock
    assert wing_cause(_end(80.0, 50.0), rule) == STILL_MOVING  # 2 s: the horizon itself
    assert wing_cause(_end(79.0, 50.0), rule) == HELD_BY_AIR  # 2.02 s: too slow
    assert wing_cause(_end(179.0, 5.0), rule) == STILL_MOVING  # the least rate itself
    assert wing_cause(_end(179.5, 4.9), rule) == HELD_BY_AIR  # stopped though nearly there
    assert wing_cause(_end(158.0, -14.0), rule) == HELD_BY_AIR  # swinging back
    assert wing_cause(_end(0.0, 0.0, released=False), rule) == NOT_RELEASED
    # the thresholds are the configured ones
    wide = cfg.replace(**{"evaluation.failure_cause.lock_horizon_s": 3.0}).evaluation.failure_cause
    assert wing_cause(_end(79.0, 50.0), wide) == STILL_MOVING
    slow = cfg.replace(**{"evaluation.failure_cause.min_rate_deg_s": 60.0})
    assert wing_cause(_end(170.0, 50.0), slow.evaluation.failure_cause) == HELD_BY_AIR


def test_run_cause_precedence_and_events(cfg):
    rule = cfg.evaluation.failure_cause
    unlocked = {"right": None, "left": None}
    moving, held = _end(170.0, 50.0), _end(150.0, 2.0)
    # a wing no longer run could save decides: not released, then held, then still moving
    assert failure_cause(FAILURE, None, unlocked, {"right": moving, "left": moving}, rule) == (
        STILL_MOVING
    )
    assert failure_cause(FAILURE, None, unlocked, {"right": moving, "left": held}, rule) == (
        HELD_BY_AIR
    )
    stuck = _end(0.0, 0.0, released=False)
    assert failure_cause(FAILURE, None, unlocked, {"right": stuck, "left": held}, rule) == (
        NOT_RELEASED
    )
    # a locked wing's state does not count
    one = {"right": None, "left": 2.0}
    assert failure_cause(FAILURE, None, one, {"right": moving, "left": held}, rule) == STILL_MOVING
    # a run-ending event decides whatever the wings were doing
    ends = {"right": held, "left": held}
    assert failure_cause(FAILURE, CONTACT_FAILURE, unlocked, ends, rule) == TIPS_IN_CONTACT
    diverged = f"{DIVERGED_FAILURE} (step size below h_min)"
    assert failure_cause(FAILURE, diverged, unlocked, ends, rule) == NUMERICAL
    # no end state, or another status
    assert failure_cause(FAILURE, None, unlocked, {}, rule) == UNKNOWN_CAUSE
    assert failure_cause(SUCCESS, None, {"right": 1.0, "left": 2.0}, ends, rule) is None


def test_lock_slack():
    assert lock_slack({"right": 2.7, "left": 2.4}, 3.0) == pytest.approx(0.3)
    assert lock_slack({"right": 2.998, "left": 1.0}, 3.0) == pytest.approx(0.002)
    assert lock_slack({"right": None, "left": 2.4}, 3.0) is None


def test_evaluation_carries_cause_and_slack(cfg):
    lim, rule = cfg.limits, cfg.evaluation.failure_cause
    t = np.arange(3.0)
    aux = np.zeros((3, L.N_AUX))
    ends = {"right": _end(170.0, 50.0), "left": _end(180.0, 0.0)}
    ev = evaluate(t, aux, lim, {"right": None, "left": 1.5}, 3.0, wing_end=ends, cause_rule=rule)
    d = ev.to_dict()
    assert d["failure_cause"] == STILL_MOVING and d["lock_slack_s"] is None
    assert d["wing_end"]["right"]["cause"] == STILL_MOVING
    assert d["wing_end"]["right"]["time_to_lock_s"] == pytest.approx(0.2)
    assert d["wing_end"]["left"]["cause"] is None  # locked
    ok = evaluate(t, aux, lim, {"right": 2.5, "left": 1.5}, 3.0, wing_end=ends, cause_rule=rule)
    assert ok.status == SUCCESS and ok.failure_cause is None
    assert ok.lock_slack_s == pytest.approx(0.5)
    # without the wings' end state a wing not locked has no known cause
    assert evaluate(t, aux, lim, {"right": None, "left": 1.5}, 3.0).failure_cause == UNKNOWN_CAUSE
    with pytest.raises(ValueError, match="cause_rule"):
        evaluate(t, aux, lim, {"right": None, "left": 1.5}, 3.0, wing_end=ends)


@pytest.mark.parametrize(
    ("overrides", "cause"),
    [
        # the run ends 0.3 s after the right release: both wings are mid-stroke
        ({"simulation.duration_after_last_release_s": 0.3}, STILL_MOVING),
        # the right wing 1.6 s from its lock at 4 s
        ({"deployment.F": 0.15, "deployment.T_SR": 2.0}, STILL_MOVING),
        # a weak spring: both wings pinned folded by the air to the end
        ({"deployment.F": 0.05}, HELD_BY_AIR),
        ({"faults.release_right.kind": "stuck"}, NOT_RELEASED),
        ({"deployment.T_SR": 0.0}, TIPS_IN_CONTACT),  # both at once: the tips meet
        (
            {
                "integrator.rtol": 1e-13,
                "integrator.atol": 1e-13,
                "integrator.h_min_s": 1e-3,
                "integrator.h_init_s": 1e-3,
            },
            NUMERICAL,
        ),
    ],
)
def test_causes_of_simulated_failures(cfg, overrides, cause):
    from sim_core import simulate

    r = simulate(cfg.replace(**overrides))
    ev = r.evaluation
    assert ev.status == FAILURE and ev.failure_cause == cause, ev.failure_reason
    for w, end in ev.wing_end.items():  # the end state is the run's last state
        j = 0 if w == "right" else 1
        assert end["theta_deg"] == pytest.approx(np.degrees(r.y[-1, L.Y_THETA_B + j]))
        assert end["rate_deg_s"] == pytest.approx(np.degrees(r.y[-1, L.Y_THETADOT_B + j]))
    if cause == STILL_MOVING:
        unlocked = [e for w, e in ev.wing_end.items() if ev.lock_time[w] is None]
        horizon = cfg.evaluation.failure_cause.lock_horizon_s
        assert all(0 < e["time_to_lock_s"] <= horizon for e in unlocked)


def test_lock_slack_of_a_successful_run(cfg):
    from sim_core import simulate

    r = simulate(cfg.replace(**{"gust.speed_mps": 0.0}))  # (the nominal run is in danger)
    ev = r.evaluation
    assert ev.status == SUCCESS and ev.failure_cause is None
    assert ev.lock_slack_s == pytest.approx(r.t_end - max(ev.lock_time.values()))
    assert 0 < ev.lock_slack_s < 2.0
