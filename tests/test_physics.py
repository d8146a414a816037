"""Physics checked by physics: conservation, symmetry, limits, convergence, independent solver."""

import numpy as np
import pytest
from conftest import kinetic_energy, momenta

from sim_core import layout as L
from sim_core import simulate
from sim_core.model import build_model
from sim_core.reference import simulate_reference

VACUUM = {"aero.enabled": False, "gravity.enabled": False, "simulation.contact_enabled": False,
          "integrator.rtol": 1e-10, "integrator.atol": 1e-10}  # fmt: skip


@pytest.fixture(scope="module")
def vacuum_run(cfg):
    return simulate(cfg.replace(**VACUUM))


def test_momentum_conserved_without_aero_and_gravity(vacuum_run):
    r = vacuum_run
    lin0, ang0 = momenta(r.model, r.y[0])
    assert np.allclose(ang0, 0.0, atol=1e-12)
    for k in range(0, len(r.t), 25):
        lin, ang = momenta(r.model, r.y[k])
        # the stop impacts (tens of N m) and the wing swings must not create momentum
        assert np.allclose(lin, lin0, rtol=0, atol=1e-6 * np.linalg.norm(lin0))
        assert np.allclose(ang, ang0, atol=1e-8)


def test_kinetic_energy_equals_spring_work_until_first_lock(vacuum_run):
    r = vacuum_run
    t_lock = min(v for v in r.evaluation.lock_time.values() if v is not None)
    ke0 = kinetic_energy(r.model, r.y[0])
    Td = r.model.T_deploy
    checked = 0
    for k in range(len(r.t)):
        if r.t[k] >= t_lock:
            break
        work = Td * (r.y[k, L.Y_THETA_B] + r.y[k, L.Y_THETA_C])
        assert kinetic_energy(r.model, r.y[k]) - ke0 == pytest.approx(
            work, rel=1e-7, abs=1e-9 * ke0
        )
        checked += 1
    assert checked > 20
    # both wings swept 180 deg by then: the whole spring work went into relative motion
    assert work > 0.9 * Td * np.pi


def test_recovered_hinge_moment_equals_applied_torque(cfg):
    """The reaction recovered from each wing's Newton-Euler equations, projected on the hinge
    axis, is the spring + stop torque that Kane's equations used (independent computations)."""
    r = simulate(cfg)
    for j, (col_m, col_tau, sign) in enumerate(
        [(L.A_M_HINGE_B, L.A_TAU_B, -1.0), (L.A_M_HINGE_C, L.A_TAU_C, 1.0)]
    ):
        moving = r.mode[:, j] != L.MODE_HELD
        assert moving.sum() > 100
        assert np.allclose(r.aux[moving, col_m], sign * r.aux[moving, col_tau], atol=1e-8)


def test_free_fall_accelerometer_reads_zero(cfg):
    r = simulate(cfg.replace(**{"aero.enabled": False, "deployment.T_SL": 5.0, "deployment.T_SR": 5.0,
                                "simulation.duration_after_last_release_s": 0.01}))  # fmt: skip
    held = (r.mode[:, 0] == L.MODE_HELD) & (r.mode[:, 1] == L.MODE_HELD)
    assert held.sum() > 50
    assert np.allclose(r.aux[held, L.A_LOAD_FACTOR], 0.0, atol=1e-9)
    # and the drop accelerates at g(h)
    t, vx = r.t[held], r.y[held, L.Y_VEL]
    g = r.aux[held, L.A_G]
    assert np.allclose(np.gradient(vx, t)[5:-5], g[5:-5], rtol=1e-4)


def test_mirror_symmetry_of_a_symmetric_deployment(cfg):
    sym = cfg.replace(**{"gust.speed_mps": 0.0, "deployment.T_SR": 0.0,
                         "hinges.right_z_m": -0.08, "simulation.contact_enabled": False})  # fmt: skip
    r = simulate(sym)
    both = r.mode[:, 0] == r.mode[:, 1]  # (at t = 0 the left wing is released a moment first)
    y, aux = r.y[both], r.aux[both]
    assert np.allclose(y[:, L.Y_THETA_B], y[:, L.Y_THETA_C], atol=1e-9)
    assert np.allclose(aux[:, L.A_M_HINGE_B], -aux[:, L.A_M_HINGE_C], atol=1e-7)
    # no lateral motion: V, P, R and the lateral position stay zero
    for k in (L.Y_POS + 1, L.Y_VEL + 1, L.Y_OMEGA, L.Y_OMEGA + 2):
        assert np.max(np.abs(y[:, k])) < 1e-9
    assert r.evaluation.lock_time["right"] == pytest.approx(
        r.evaluation.lock_time["left"], abs=1e-9
    )


def test_margins_converge_under_step_refinement(cfg):
    def margins(tol):
        ev = simulate(cfg.replace(**{"integrator.rtol": tol, "integrator.atol": tol})).evaluation
        return np.array([ev.margins[k] for k in ("load_factor", "hinge_moment", "wing_bending")])

    m6, m8, m9 = margins(1e-6), margins(1e-8), margins(1e-9)
    assert np.all(np.abs(m6 - m9) < 1e-3)  # the default tolerance
    assert np.all(np.abs(m8 - m9) < 1e-4)
    assert np.all(np.abs(m8 - m9) <= np.abs(m6 - m9) + 1e-6)


def test_abm_agrees_with_dop853_reference(cfg):
    tight = cfg.replace(**{"integrator.rtol": 1e-9, "integrator.atol": 1e-9})
    a = simulate(tight)
    b = simulate_reference(build_model(tight), rtol=1e-10, atol=1e-10)
    assert a.evaluation.status == b.evaluation.status
    for k, v in a.evaluation.margins.items():
        assert v == pytest.approx(b.evaluation.margins[k], abs=1e-3), k
    for w in ("right", "left"):
        assert a.evaluation.lock_time[w] == pytest.approx(b.evaluation.lock_time[w], abs=1e-6)
    # trajectories at common times: deployment angles and A's attitude and position
    ta, ya, _ = a.resample(0.01)
    tb, yb, _ = b.resample(0.01)
    n = min(len(ta), len(tb))
    assert np.allclose(ya[:n, L.Y_THETA_B : L.Y_THETA_C + 1], yb[:n, L.Y_THETA_B : L.Y_THETA_C + 1],
                       atol=1e-5)  # fmt: skip
    assert np.allclose(ya[:n, :3], yb[:n, :3], atol=1e-3)  # m, after a 200 m fall
    assert np.allclose(ya[:n, 3:7], yb[:n, 3:7], atol=1e-5)


def test_nominal_run_events_and_timing(cfg):
    r = simulate(cfg)
    kinds = [(e.kind, e.wing) for e in r.events]
    assert kinds[:2] == [("release", "left"), ("lock", "left")]
    assert ("release", "right") in kinds and ("lock", "right") in kinds
    assert r.t[-1] == pytest.approx(3.0)
    release_right = next(e.t for e in r.events if e.kind == "release" and e.wing == "right")
    assert release_right == 1.0
    # the left wing swings 180 deg in roughly 0.3 s (model-notes), the right after its delay
    assert 0.15 < r.evaluation.lock_time["left"] < 0.5
    assert r.evaluation.lock_time["right"] > 1.0
    # after locking each wing stays within a few degrees of deployed (soft stop: the spring
    # preload alone holds it T_deploy / k = 4.8 deg past 180)
    after = r.t > r.evaluation.lock_time["right"] + 0.5
    assert np.all(np.abs(np.degrees(r.y[after, L.Y_THETA_B]) - 180) < 20)
