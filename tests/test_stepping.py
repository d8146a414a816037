"""The stepping interface and the one-call path give the same trajectory; failures never crash."""

import numpy as np
import pytest

from sim_core import Deployment, simulate
from sim_core import layout as L
from sim_core.model import build_model
from sim_core.simulation import end_time


@pytest.mark.parametrize("T_SR", [1.0, 0.7321])
def test_stepped_run_equals_one_call(cfg, T_SR):
    """A 200 Hz stepper (like the ROS node) releasing at the same times gives the same samples."""
    c = cfg.replace(**{"deployment.T_SR": T_SR})
    ref = simulate(c)
    dep = Deployment(build_model(c))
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
    dep = Deployment(build_model(cfg))
    dep.release("left")
    dep.advance_to(0.1234)
    y, _ = dep.state()
    r = simulate(cfg)
    _, yr, _ = r.resample(0.1234)
    assert np.allclose(y, yr[1], atol=1e-9)


def test_release_is_idempotent_and_validated(cfg):
    dep = Deployment(build_model(cfg))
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
    c = cfg.replace(**{"integrator.rtol": 1e-13, "integrator.atol": 1e-13,
                       "integrator.h_min_s": 1e-3, "integrator.h_init_s": 1e-3})  # fmt: skip
    r = simulate(c)
    assert r.evaluation.status == "failure"
    assert "numerical divergence" in r.evaluation.failure_reason
