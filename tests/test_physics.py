"""Physics checked by physics: conservation, symmetry, limits, convergence, independent solver."""

import numpy as np
import pytest
from conftest import VACUUM as _VACUUM
from conftest import kinetic_energy, momenta

from sim_core import layout as L
from sim_core import simulate

# the latched oscillation integrated to the end
VACUUM = {**_VACUUM, "integrator.latched_wing": "resolved"}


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


def test_kinetic_energy_balance_through_stroke_absorber_and_latch(vacuum_run):
    """With aerodynamics and gravity off, the kinetic energy changes by the work of the hinge
    torques alone, KE(t) - KE(0) = integral of sum_j tau_j thetadot_j dt: the spring's work, less
    what the absorber and the latch damping dissipate, less the latch's elastic energy. Checked
    through both strokes, both arrivals and the latched oscillation, to 2e-5 of the spring work
    (the trapezoid rule on the dense output every 0.1 ms, at rtol 1e-10)."""
    r = vacuum_run
    assert r.evaluation.lock_time["right"] and r.evaluation.lock_time["left"]
    t, y, aux = r.resample(1e-4)  # the dense output: the latch's 27 Hz ringing well sampled
    power = aux[:, L.A_TAU_B] * y[:, L.Y_THETADOT_B] + aux[:, L.A_TAU_C] * y[:, L.Y_THETADOT_C]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    ke0 = kinetic_energy(r.model, y[0])
    ke = np.array([kinetic_energy(r.model, yk) for yk in y])
    spring = r.model.T_deploy * np.pi * 2
    assert np.max(np.abs(ke - ke0 - work)) < 2e-5 * spring
    # the absorber and the latch took nearly all the spring's work: the wings end almost at rest
    # relative to A and, the angular momentum being zero, so does the aircraft
    assert abs(ke[-1] - ke0) < 5e-4 * spring


@pytest.mark.parametrize("method", ["abm", "dop853"])
def test_kinematic_lock_is_a_plastic_impact(cfg, method):
    """The kinematic lock stops the hinge by an impulse: momentum is kept, the kinetic energy
    drops by exactly the energy the lock event reports, and the wing then stays aligned. The
    event loop is the same for both steppers, so the lock works the same under DOP853."""
    c = cfg.replace(
        **{
            **VACUUM,
            "hinges.lock.model": "kinematic",
            "hinges.absorber.law": "none",
            "integrator.method": method,
        }
    )
    r = simulate(c)
    locks = [e for e in r.events if e.kind == "lock"]
    assert len(locks) == 2 and all("plastic impact" in e.detail for e in locks)
    lin0, ang0 = momenta(r.model, r.y[0])
    for k in range(len(r.t)):
        lin, ang = momenta(r.model, r.y[k])
        assert np.allclose(lin, lin0, rtol=0, atol=1e-6 * np.linalg.norm(lin0))
        assert np.allclose(ang, ang0, atol=1e-8)
    e = locks[0]
    i = int(np.flatnonzero(r.t == e.t)[0])  # the samples just before and after the impact
    lost = kinetic_energy(r.model, r.y[i]) - kinetic_energy(r.model, r.y[i + 1])
    assert lost == pytest.approx(absorbed(e), abs=1e-3)
    assert lost > 0.1
    after = r.mode[:, 1 if e.wing == "left" else 0] == L.MODE_RIGID
    assert np.all(r.y[after, L.Y_THETA_C if e.wing == "left" else L.Y_THETA_B] == np.pi)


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
    r = simulate(
        cfg.replace(
            **{
                "aero.enabled": False,
                "deployment.T_SL": 5.0,
                "deployment.T_SR": 5.0,
                "simulation.duration_after_last_release_s": 0.01,
            }
        )
    )
    held = (r.mode[:, 0] == L.MODE_HELD) & (r.mode[:, 1] == L.MODE_HELD)
    assert held.sum() > 50
    assert np.allclose(r.aux[held, L.A_LOAD_FACTOR_ACCEL], 0.0, atol=1e-9)
    # and the drop accelerates at g(h)
    t, vx = r.t[held], r.y[held, L.Y_VEL]
    g = r.aux[held, L.A_G]
    assert np.allclose(np.gradient(vx, t)[5:-5], g[5:-5], rtol=1e-4)


def test_mirror_symmetry_of_a_symmetric_deployment(cfg):
    """No gust, both wings released together, equal hinge depths: the deployment is a mirror
    image. At a tight tolerance (rtol = atol = 1e-10): the integrator's own left-right asymmetry
    scales with its tolerance (about 3e-7 rad at the default 1e-6 once the stiff latch rings)."""
    sym = cfg.replace(
        **{
            "gust.speed_mps": 0.0,
            "deployment.T_SR": 0.0,
            "hinges.right_z_m": -0.08,
            "simulation.contact_enabled": False,
            "integrator.rtol": 1e-10,
            "integrator.atol": 1e-10,
        }
    )
    r = simulate(sym)
    both = r.mode[:, 0] == r.mode[:, 1]  # (at t = 0 the left wing is released a moment first)
    y, aux = r.y[both], r.aux[both]
    assert np.allclose(y[:, L.Y_THETA_B], y[:, L.Y_THETA_C], atol=1e-11)
    assert np.allclose(aux[:, L.A_M_HINGE_B], -aux[:, L.A_M_HINGE_C], atol=1e-8)
    # no lateral motion: V, P, R and the lateral position stay zero
    for k in (L.Y_POS + 1, L.Y_VEL + 1, L.Y_OMEGA, L.Y_OMEGA + 2):
        assert np.max(np.abs(y[:, k])) < 1e-9  # an order above the integration tolerance
    assert r.evaluation.lock_time["right"] == pytest.approx(
        r.evaluation.lock_time["left"], abs=1e-9
    )


def test_margins_converge_under_step_refinement(cfg):
    def margins(tol, **steps):
        c = cfg.replace(**{"integrator.rtol": tol, "integrator.atol": tol, **steps})
        ev = simulate(c).evaluation
        return np.array([ev.margins[k] for k in ("load_factor", "hinge_moment", "wing_bending")])

    m6, m9 = margins(1e-6), margins(1e-9)
    assert np.all(np.abs(m6 - m9) < 1e-3)  # the default tolerance and steps
    # the hinge moment's peak, at the latch's engagement, is read at the steps (peak-refined):
    # below about 1e-4 N m that reading, not the integration, moves with the step pattern, so the
    # finer runs sample it at 10 kHz (integrator.h_max_s 0.1 ms), and the reading's own scatter
    # is measured here, the same tolerance with another step pattern (0.08 ms)
    fine = {"integrator.h_max_s": 1e-4, "integrator.h_init_s": 1e-4}
    m6, m8, m9 = margins(1e-6, **fine), margins(1e-8, **fine), margins(1e-9, **fine)
    other = margins(1e-9, **{"integrator.h_max_s": 8e-5, "integrator.h_init_s": 8e-5})
    scatter = np.abs(other - m9)  # measured: 1.4e-5 N m for the hinge moment, 2e-9 the others
    assert np.all(scatter < 1e-4)
    assert np.all(np.abs(m8 - m9) < 1e-4)
    # closer with the tighter tolerance, to within the reading's scatter
    assert np.all(np.abs(m8 - m9) <= np.abs(m6 - m9) + scatter)


def dop853(c, tol=1e-11):
    """The config run by the DOP853 stepper at rtol = atol = tol."""
    return c.replace(
        **{"integrator.method": "dop853", "integrator.rtol": tol, "integrator.atol": tol}
    )


# Each stepper is run at a setting and at its refinement (the tolerance a decade tighter, the
# largest step halved). The change under the refinement estimates the coarser run's error
# (Richardson), of the integration and of the peaks read at the steps alike; the two steppers'
# refined runs must then agree within SAFETY times the sum of their estimates. The factor covers
# what one refinement does not show: the lock times are located on each method's own interpolant
# and land within about 2 ns of each other at every setting (measured: 1.7 ns at the finest
# pair, 1.0 ns summed estimate). FLOOR: the rounding of the quantities themselves.
STEPPER_SETTINGS = {"abm": ((1e-9, 1e-4), (1e-10, 5e-5)), "dop853": ((1e-10, 1e-4), (1e-11, 5e-5))}
SAFETY = 4.0
FLOOR = 1e-12


def refined_pair(base, method):
    """(coarse, fine) runs of ``base`` under ``method`` at its STEPPER_SETTINGS."""
    runs = []
    for tol, h_max in STEPPER_SETTINGS[method]:
        runs.append(
            simulate(
                base.replace(
                    **{
                        "integrator.method": method,
                        "integrator.rtol": tol,
                        "integrator.atol": tol,
                        "integrator.h_max_s": h_max,
                        "integrator.h_init_s": h_max,
                    }
                )
            )
        )
    return runs


def verdict_numbers(r) -> dict[str, float]:
    """The margins and lock times of a run (the numbers a verdict rests on)."""
    out = dict(r.evaluation.margins)
    out.update({f"lock_time.{w}": t for w, t in r.evaluation.lock_time.items()})
    return out


def trajectory(r) -> np.ndarray:
    """Deployment angles, A's position and attitude every 10 ms to the end."""
    _, y, _ = r.resample(0.01)
    return y[:, [L.Y_THETA_B, L.Y_THETA_C, 0, 1, 2, 3, 4, 5, 6]]


def assert_steppers_agree(base):
    """ABM and DOP853 on ``base``: the same events in the same order, and the verdict's numbers
    and the trajectory within the bound their own convergence gives (see STEPPER_SETTINGS).
    Returns the two refined runs."""
    a0, a1 = refined_pair(base, "abm")
    d0, d1 = refined_pair(base, "dop853")
    assert d1.config.integrator.method == "dop853"
    assert a1.evaluation.status == d1.evaluation.status
    assert [(e.kind, e.wing) for e in a1.events] == [(e.kind, e.wing) for e in d1.events]
    va0, va1, vd0, vd1 = (verdict_numbers(r) for r in (a0, a1, d0, d1))
    for k, v in va1.items():
        bound = SAFETY * (abs(va0[k] - v) + abs(vd0[k] - vd1[k])) + FLOOR * max(1.0, abs(v))
        assert abs(v - vd1[k]) <= bound, (k, v, vd1[k], bound)
    ta0, ta1, td0, td1 = (trajectory(r) for r in (a0, a1, d0, d1))
    bound = SAFETY * (np.abs(ta0 - ta1).max(0) + np.abs(td0 - td1).max(0)) + FLOOR * 1e3
    assert np.all(np.abs(ta1 - td1).max(0) <= bound), (np.abs(ta1 - td1).max(0), bound)
    return a1, d1


def test_abm_agrees_with_dop853_reference(cfg):
    assert_steppers_agree(cfg)


def absorbed(lock_event):
    """The energy a kinematic lock event reports absorbed, J."""
    return float(lock_event.detail.split(", ")[1].split(" J")[0])


def test_dop853_kinematic_lock_agrees_with_abm(cfg):
    """The kinematic lock (a plastic impact, then the wing rigid with A) under both steppers:
    the same lock times, absorbed energies, extrema and end state."""
    a, b = assert_steppers_agree(cfg.replace(**{"hinges.lock.model": "kinematic"}))
    assert a.evaluation.failure_reason is b.evaluation.failure_reason is None  # both lock
    la = [e for e in a.events if e.kind == "lock"]
    lb = [e for e in b.events if e.kind == "lock"]
    assert [e.wing for e in la] == [e.wing for e in lb]
    assert all("plastic impact" in e.detail for e in lb)
    for ea, eb in zip(la, lb, strict=True):
        assert absorbed(ea) == pytest.approx(absorbed(eb), abs=1.5e-3)  # J, printed to 1 mJ
    assert np.all(b.y[b.mode[:, 0] == L.MODE_RIGID, L.Y_THETA_B] == np.pi)


def test_nominal_run_events_and_timing(cfg):
    r = simulate(cfg)
    kinds = [(e.kind, e.wing) for e in r.events]
    assert kinds[0] == ("release", "left")
    assert (
        ("release", "right") in kinds and ("lock", "right") in kinds and ("lock", "left") in kinds
    )
    assert r.t[-1] == pytest.approx(3.0)
    release_right = next(e.t for e in r.events if e.kind == "release" and e.wing == "right")
    assert release_right == 1.0
    # the absorber brakes each stroke over its last 118 deg: the left wing latches after about
    # 2.4 s, the right one, released at 1 s, before the run's end at T_SR + 2 s
    assert r.evaluation.lock_time["left"] < r.evaluation.lock_time["right"] < 3.0


def test_latched_wings_stay_aligned_in_flight(cfg):
    """The latch holds both wings aligned: within 1.5 deg from 0.5 s after the second lock to
    the end (structural stiffness: about 0.8 deg at the 18 N m limit). The run is extended to
    T_SR + 4 s so that there is flight after the second lock to look at."""
    r = simulate(cfg.replace(**{"simulation.duration_after_last_release_s": 4.0}))
    after = r.t > max(r.evaluation.lock_time.values()) + 0.5
    assert after.sum() > 50
    for col in (L.Y_THETA_B, L.Y_THETA_C):
        assert np.all(np.abs(np.degrees(r.y[after, col]) - 180) < 1.5)
