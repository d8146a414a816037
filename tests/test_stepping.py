"""The stepping interface and the one-call path give the same trajectory; failures never crash;
both steppers (ABM PECE, DOP853) honour the interface the event loop drives."""

import numpy as np
import pytest
from conftest import kinetic_energy

from sim_core import DeploymentRun, simulate
from sim_core import events as E
from sim_core import layout as L
from sim_core import steppers as S
from sim_core.model import build_model, initial_state
from sim_core.simulation import end_time


@pytest.mark.parametrize(("T_SR", "method"), [(1.0, "abm"), (0.7321, "abm"), (0.7321, "dop853")])
def test_stepped_run_equals_one_call(cfg, T_SR, method):
    """A 200 Hz stepper (like the ROS node) releasing at the same times gives the same samples,
    whichever stepper the event loop drives."""
    c = cfg.replace(**{"deployment.T_SR": T_SR, "integrator.method": method})
    ref = simulate(c)
    dep = DeploymentRun(build_model(c))
    dt = 0.005
    t_end = end_time(c)
    released_right = False
    dep.release("left")
    k = 0
    while dep.t < t_end - 1e-12:
        assert not dep.terminated, dep.failure  # a failed run stops advancing: fail, never spin
        t_next = min((k + 1) * dt, t_end)
        if not released_right and t_next >= T_SR:
            dep.advance_to(T_SR)
            dep.release("right")
            released_right = True
        dep.advance_to(t_next)
        y, aux = dep.state()
        assert np.all(np.isfinite(y)) and aux.shape == (L.N_AUX,)
        k += 1
    dep.finish()
    t, y, aux, _ = dep.samples()
    assert len(t) == len(ref.t)
    assert np.array_equal(t, ref.t)
    assert np.array_equal(y, ref.y)
    assert np.array_equal(aux, ref.aux)


def test_state_between_steps_is_the_dense_output(cfg):
    dep = DeploymentRun(build_model(cfg))
    dep.release("left")
    dep.advance_to(0.1234)
    y, _ = dep.state()
    r = simulate(cfg)
    _, yr, _ = r.resample(0.1234)
    assert np.allclose(y, yr[1], atol=1e-9)


def test_release_is_idempotent_and_validated(cfg):
    dep = DeploymentRun(build_model(cfg))
    assert dep.release("left") == 0.0
    dep.advance_to(0.05)
    assert dep.release("left") == 0.05  # already free: nothing changes
    assert [e.kind for e in dep.events] == ["release"]
    with pytest.raises(ValueError, match="wing must be"):
        dep.release("middle")
    with pytest.raises(ValueError, match="backwards"):
        dep.advance_to(0.01)


def test_no_spring_is_a_failure(cfg):
    """F = 0: released wings with no spring never deploy (the air swings them about; the right
    tip meets the left wing, or neither locks): a failure, never a crash."""
    r = simulate(cfg.replace(**{"deployment.F": 0.0}))
    assert r.evaluation.status == "failure"
    assert "not locked" in r.evaluation.failure_reason or "contact" in r.evaluation.failure_reason
    assert r.evaluation.lock_time == {"right": None, "left": None}


def test_simultaneous_release_hits_the_left_wing(cfg):
    r = simulate(cfg.replace(**{"deployment.T_SR": 0.0}))
    assert r.evaluation.status == "failure"
    assert "contact" in r.evaluation.failure_reason
    assert r.events[-1].kind == "contact"


def test_divergence_is_a_failure_not_a_crash(cfg):
    c = cfg.replace(
        **{
            "integrator.rtol": 1e-13,
            "integrator.atol": 1e-13,
            "integrator.h_min_s": 1e-3,
            "integrator.h_init_s": 1e-3,
        }
    )
    r = simulate(c)
    assert r.evaluation.status == "failure"
    assert "numerical divergence" in r.evaluation.failure_reason


# ---- the stepper interface ------------------------------------------------------------------
FREE = np.array([L.MODE_FREE, L.MODE_FREE], dtype=np.int64)


@pytest.fixture(scope="module")
def vacuum(cfg):
    """Aerodynamics, gravity, contact and the absorber off: the spring alone does work."""
    return cfg.replace(
        **{
            "aero.enabled": False,
            "gravity.enabled": False,
            "simulation.contact_enabled": False,
            "hinges.absorber.law": "none",
            "integrator.rtol": 1e-10,
            "integrator.atol": 1e-10,
        }
    )


@pytest.mark.parametrize(("method", "stepper_cls"), [("abm", S.AbmPece), ("dop853", S.Dop853)])
def test_stepper_conserves_energy_and_stops_at_the_lock(vacuum, method, stepper_cls):
    """Both wings free from folded: each stepper's samples keep KE - T_deploy (theta_B + theta_C)
    constant, it stops (EVENT) after the step in which a wing passes 180 deg, and that step's
    interpolant joins its two ends and brackets the event."""
    m = build_model(vacuum.replace(**{"integrator.method": method}))
    y0 = initial_state(m)
    st = S.make_stepper(m)
    assert type(st) is stepper_cls
    rec = S.SampleRecord(capacity=4)  # grows as needed
    st.restart(0.0, y0, FREE)
    assert st.t == st.t_prev == 0.0 and np.array_equal(st.y, y0)
    code = st.advance(10.0, rec)
    assert code == S.EVENT and 0.0 < st.t < 10.0 and rec.n > 20
    assert np.array_equal(rec.t[rec.n - 1], st.t) and np.array_equal(rec.y[rec.n - 1], st.y)
    assert np.all(np.diff(rec.t[: rec.n]) > 0)
    e0 = kinetic_energy(m, y0)
    for k in range(rec.n):
        y = rec.y[k]
        work = m.T_deploy * (y[L.Y_THETA_B] + y[L.Y_THETA_C])
        assert kinetic_energy(m, y) - e0 == pytest.approx(work, abs=1e-7 * m.T_deploy)
    g0, g1 = np.empty(E.N_EVENTS), np.empty(E.N_EVENTS)
    E.event_values(st.y_prev, FREE, m.P, g0)
    E.event_values(st.y, FREE, m.P, g1)
    assert g1.max() >= 0.0 > g0.max()  # a lock in the last step, none at its start
    assert g1[E.EV_CONTACT] == -np.inf  # contact switched off: not armed
    at = st.interpolant()
    assert np.allclose(at(st.t_prev), st.y_prev, atol=1e-12)
    assert np.allclose(at(st.t), st.y, atol=1e-10)
    tm = 0.5 * (st.t_prev + st.t)
    assert np.allclose(st.state_at(tm), at(tm), atol=1e-8)
    assert np.allclose(st.aux, st.evaluate(st.y)[1])


def test_steppers_agree_at_a_time(vacuum):
    """ABM and DOP853 cut to the same time inside their last steps land on the same state."""
    out = {}
    for method in ("abm", "dop853"):
        m = build_model(vacuum.replace(**{"integrator.method": method}))
        st = S.make_stepper(m)
        rec = S.SampleRecord()
        st.restart(0.0, initial_state(m), FREE)
        assert st.advance(0.2, rec) == S.REACHED and st.t >= 0.2
        n = rec.n
        y, aux = st.cut_to(0.2)
        assert st.t == 0.2 and rec.n == n  # cutting leaves the record to the event loop
        out[method] = y, aux
    (ya, auxa), (yb, auxb) = out["abm"], out["dop853"]
    assert ya[L.Y_THETA_B] > 0.1  # the wings are on their way
    assert np.allclose(ya, yb, atol=1e-8)
    assert np.allclose(auxa, auxb, atol=1e-6)
