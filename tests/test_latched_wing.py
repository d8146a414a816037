"""The latched wings held rigid with A once they have rung down (``integrator.latched_wing``).

The switch is a numerical treatment, not a change of the aircraft: it must keep momentum, take
out only the little energy left in the latch's ringing, not depend on how a caller steps the run,
and give the verdicts of the latch resolved to the end (the grid-wide check is the step study,
docs/model.md).
"""

import numpy as np
import pytest
from conftest import VACUUM, kinetic_energy, momenta

from sim_core import ConfigError, simulate
from sim_core import layout as L
from sim_core.deployment import DeploymentRun
from sim_core.model import build_model
from sim_core.robustness.convergence import LOCK_BOUND_S, MARGIN_BOUND


def _rigid_from(r) -> float:
    """The first time both wings are rigid with A."""
    rigid = (r.mode == L.MODE_RIGID).all(axis=1)
    assert rigid.any()
    return float(r.t[np.argmax(rigid)])


def test_both_wings_rigid_after_the_last_lock_and_its_settling(cfg):
    assert cfg.integrator.latched_wing == "rigid"  # the default
    r = simulate(cfg)
    last_lock = max(r.evaluation.lock_time.values())
    t_rigid = _rigid_from(r)
    assert t_rigid == pytest.approx(last_lock + cfg.integrator.latch_settle_s, abs=1e-12)
    before = (r.t > last_lock) & (r.t < t_rigid)
    assert (r.mode[before] == L.MODE_LOCKED).all()
    after = r.t > t_rigid
    assert (r.mode[after] == L.MODE_RIGID).all()
    # held where they were: the hinge angles no longer move, their rates are zero
    for k in (L.Y_THETA_B, L.Y_THETA_C):
        assert np.all(r.y[after, k] == r.y[np.argmax(after), k])
        assert abs(np.degrees(r.y[np.argmax(after), k]) - 180.0) < 1.0  # the latch's deflection
    assert np.all(r.y[after, L.Y_THETADOT_B] == 0.0)
    assert np.all(r.y[after, L.Y_THETADOT_C] == 0.0)


def test_the_verdict_is_the_latch_resolved(cfg):
    """The same margins and lock times as the latch resolved to the end, within the step
    study's bounds, and the rigid wings' hinge moment is the latch's, to its ringing."""
    rigid = simulate(cfg)
    resolved = simulate(cfg.replace(**{"integrator.latched_wing": "resolved"}))
    a, b = rigid.evaluation, resolved.evaluation
    assert a.status == b.status
    for name, bound in MARGIN_BOUND.items():
        assert abs(a.margins[name] - b.margins[name]) <= bound / 10
    for wing in ("right", "left"):
        assert abs(a.lock_time[wing] - b.lock_time[wing]) <= LOCK_BOUND_S / 10
    assert len(rigid.t) < len(resolved.t) - 100  # the point of it: fewer steps
    # the recovered hinge moments (constraint reactions) follow the latch's moment
    t0 = _rigid_from(rigid) + 0.05
    for col in (L.A_M_HINGE_B, L.A_M_HINGE_C):
        ta, ma = rigid.t[rigid.t > t0], rigid.aux[rigid.t > t0, col]
        mb = np.interp(ta, resolved.t, resolved.aux[:, col])
        assert np.max(np.abs(ma - mb)) < 0.05 * np.max(np.abs(mb)) + 0.05


def test_holding_rigid_keeps_momentum_and_takes_only_the_rings_energy(cfg):
    c = cfg.replace(**VACUUM)
    r = simulate(c)
    i = int(np.flatnonzero(r.t == _rigid_from(r))[0])  # the samples before and after the switch
    assert r.mode[i - 1].tolist() == [L.MODE_LOCKED, L.MODE_LOCKED]
    lin0, ang0 = momenta(r.model, r.y[0])
    for k in (i - 1, i, len(r.t) - 1):
        lin, ang = momenta(r.model, r.y[k])
        assert np.allclose(lin, lin0, rtol=0, atol=1e-6 * np.linalg.norm(lin0))
        assert np.allclose(ang, ang0, atol=1e-8)
    lost = kinetic_energy(r.model, r.y[i - 1]) - kinetic_energy(r.model, r.y[i])
    spring = r.model.T_deploy * np.pi * 2
    assert -1e-9 * spring <= lost < 1e-3 * spring  # the ring had died down
    # rigid, in vacuum: the kinetic energy stays what it is
    ke = [kinetic_energy(r.model, y) for y in r.y[i:]]
    assert np.ptp(ke) < 1e-9 * spring


def test_the_run_does_not_depend_on_how_it_is_stepped(cfg):
    """advance_to in small pieces lands on the same samples as one call."""
    whole = DeploymentRun(build_model(cfg))
    pieces = DeploymentRun(build_model(cfg))
    for dep in (whole, pieces):
        dep.release("left")
    whole.advance_to(1.0)
    whole.release("right")
    whole.advance_to(3.0)
    for t in np.arange(0.013, 1.0, 0.013):
        pieces.advance_to(float(t))
    pieces.advance_to(1.0)
    pieces.release("right")
    for t in np.arange(1.0, 3.0, 0.0071):
        pieces.advance_to(float(t))
    pieces.advance_to(3.0)
    for a, b in zip(whole.samples(), pieces.samples(), strict=True):
        assert np.array_equal(a, b)
    assert (whole.samples()[3][-1] == L.MODE_RIGID).all()


@pytest.mark.parametrize(
    "over",
    [
        {"deployment.T_SR": 10.0, "simulation.duration_after_last_release_s": 0.5},
        {"hinges.lock.model": "linear_stop"},
        {"hinges.lock.model": "kinematic"},
        {"integrator.latched_wing": "resolved"},
    ],
    ids=["one_wing_still_folded", "linear_stop", "kinematic", "resolved"],
)
def test_never_rigid_by_the_switch(cfg, over):
    """Only latched wings are held rigid, and only once both are latched: a wing still folded,
    the soft linear stop (whose ringing is the wing's flapwise mode and decides the verdict)
    and the kinematic lock (rigid at once) keep their own modes."""
    r = simulate(cfg.replace(**over))
    if over.get("hinges.lock.model") == "kinematic":
        assert (r.mode[-1] == L.MODE_RIGID).all()
        assert all("plastic impact" in e.detail for e in r.events if e.kind == "lock")
        return
    assert not (r.mode == L.MODE_RIGID).any()


def test_a_bad_setting_names_its_key(cfg):
    with pytest.raises(ConfigError, match=r"integrator\.latched_wing"):
        cfg.replace(**{"integrator.latched_wing": "stiff"})
    with pytest.raises(ConfigError, match=r"integrator\.latch_settle_s"):
        cfg.replace(**{"integrator.latch_settle_s": -0.1})
