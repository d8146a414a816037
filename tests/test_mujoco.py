"""Whole deployments against an independent engine (MuJoCo: its own dynamics, RK4).

The same mechanism is built in MJCF from the model's masses, inertias and hinge axes: a free body A
(frame at A's CG, Table 3 inertia) and wings B and C on hinge joints through the hinge points, each
with its Table 3 inertia about its CG. With aerodynamics and gravity off and both wings released
at t = 0, the hinge torques drive both strokes: the constant spring alone (before the absorber
engages), and then the spring, the arrival absorber and the latch, applied to MuJoCo's joints by
its passive-force callback from MuJoCo's own state with the law of ``hinges`` (the torque law is
the model's input; the multibody dynamics and the integration are MuJoCo's). sim_core's ABM run
and MuJoCo's run must give the same deployment angles and the same motion of A.
"""

import numpy as np
import pytest
from conftest import require

from sim_core import layout as L
from sim_core import simulate
from sim_core.model import build_model

mujoco = require("mujoco")


def _vec(v) -> str:
    return " ".join(f"{x:.17g}" for x in v)


def mjcf(model) -> str:
    """MJCF of the mechanism; MuJoCo's hinge angle is theta - pi (0 when deployed)."""

    def full(I):  # MuJoCo's fullinertia order: ixx iyy izz ixy ixz iyz
        return _vec((I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))

    wings = []
    for j, name in enumerate("BC"):
        point_A, axis = model.hinge(j)
        o = L.P_HINGE + L.HINGE_STRIDE * j
        point_W = model.P[o + L.H_POINT_W : o + L.H_POINT_W + 3]
        cg = point_A - point_W  # the wing's CG in A's frame when deployed
        wings.append(f"""
      <body name="{name}">
        <joint name="hinge_{name}" type="hinge" pos="{_vec(point_A)}" axis="{_vec(axis)}"/>
        <inertial pos="{_vec(cg)}" mass="{model.masses[1 + j]:.17g}"
                  fullinertia="{full(model.inertia(1 + j))}"/>
      </body>""")
    return f"""
<mujoco>
  <option timestep="1e-4" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="A">
      <freejoint/>
      <inertial pos="0 0 0" mass="{model.masses[0]:.17g}" fullinertia="{full(model.inertia(0))}"/>
      {"".join(wings)}
    </body>
  </worldbody>
</mujoco>"""


def _hinge_torques(model, latched):
    """MuJoCo's passive-force callback: spring, absorber and latch from the joint state."""
    c = model.config.hinges

    def torque(theta, rate, j):
        a, la = c.absorber, c.latch
        start = np.pi - np.radians(a.stroke_deg)
        tau = model.T_deploy
        if theta > start:
            x = min(1.0, (theta - start) / (np.pi - start))
            tau -= a.c_max_Nms_per_rad * x**a.exponent * rate
        if latched[j] or theta >= np.pi:
            latched[j] = True
            d = theta - np.pi
            k = la.stiffness_Nm_per_rad
            cl = 2 * la.damping_ratio * np.sqrt(k * model.I_hinge[j])
            s = min(1.0, abs(d) / np.radians(la.damping_ramp_deg))
            tau -= k * d + cl * s * s * (3 - 2 * s) * rate
        return tau

    def cb(m, d):
        for j in range(2):
            d.qfrc_passive[6 + j] += torque(d.qpos[7 + j] + np.pi, d.qvel[6 + j], j)

    return cb


def test_vacuum_deployment_through_absorber_and_latch_matches_mujoco(cfg):
    """Both strokes, both arrivals through the absorber and the latched ringing, 0.8 s."""
    c = cfg.replace(
        **{
            "aero.enabled": False,
            "gravity.enabled": False,
            "simulation.contact_enabled": False,
            "deployment.T_SR": 0.0,
            "hinges.lock.model": "latch",
            "integrator.latched_wing": "resolved",  # the latched ringing, as MuJoCo's
            "hinges.absorber.c_max_Nms_per_rad": 1.0,
            "hinges.absorber.stroke_deg": 80.0,
            "hinges.absorber.exponent": 2.0,
            "hinges.latch.stiffness_Nm_per_rad": 2000.0,
            "integrator.rtol": 1e-10,
            "integrator.atol": 1e-10,
            "integrator.h_max_s": 1e-3,
        }
    )
    r = simulate(c)
    model = build_model(c)
    mj = mujoco.MjModel.from_xml_string(mjcf(model).replace('timestep="1e-4"', 'timestep="2e-5"'))
    data = mujoco.MjData(mj)
    _start(data, r.y[0])
    latched = [False, False]
    mujoco.set_mjcb_passive(_hinge_torques(model, latched))
    try:
        t, ys, _ = r.resample(0.05)
        for k in range(1, len(t)):
            if t[k] > 0.8:
                break
            mujoco.mj_step(mj, data, nstep=int(round((t[k] - data.time) / mj.opt.timestep)))
            y = ys[k]
            theta = data.qpos[7:9] + np.pi
            assert theta == pytest.approx(y[L.Y_THETA_B : L.Y_THETA_C + 1], abs=2e-6), t[k]
            assert data.qvel[3:6] == pytest.approx(y[L.Y_OMEGA : L.Y_OMEGA + 3], abs=1e-4), t[k]
    finally:
        mujoco.set_mjcb_passive(None)
    assert all(latched) and r.evaluation.lock_time["left"] < 0.8


def _start(data, y0):
    data.qpos[0:3] = y0[L.Y_POS : L.Y_POS + 3]  # world = the inertial frame N
    data.qpos[3:7] = y0[L.Y_QUAT : L.Y_QUAT + 4]  # (w, x, y, z), body to world; identity here
    data.qpos[7:9] = y0[L.Y_THETA_B : L.Y_THETA_C + 1] - np.pi
    data.qvel[0:3] = y0[L.Y_VEL : L.Y_VEL + 3]  # free joint: world-frame velocity (A = N at t 0)
    data.qvel[3:6] = y0[L.Y_OMEGA : L.Y_OMEGA + 3]  # and body-frame angular velocity


def test_vacuum_stroke_matches_mujoco(cfg):
    """The spring alone (no absorber), until the first wing reaches 180 deg."""
    c = cfg.replace(
        **{
            "aero.enabled": False,
            "gravity.enabled": False,
            "simulation.contact_enabled": False,
            "deployment.T_SR": 0.0,
            "hinges.absorber.law": "none",
            "integrator.rtol": 1e-10,
            "integrator.atol": 1e-10,
        }
    )
    r = simulate(c)
    t_lock = min(v for v in r.evaluation.lock_time.values() if v is not None)
    model = build_model(c)
    mj = mujoco.MjModel.from_xml_string(mjcf(model))
    data = mujoco.MjData(mj)
    _start(data, r.y[0])
    data.qfrc_applied[6:8] = model.T_deploy  # the constant spring torque on each hinge
    dt = 0.02
    t, ys, _ = r.resample(dt)  # sim_core's dense output at the same times
    checked = 0
    for k in range(1, len(t)):
        if t[k] > t_lock - 0.005:
            break
        mujoco.mj_step(mj, data, nstep=int(round((t[k] - data.time) / mj.opt.timestep)))
        assert data.time == pytest.approx(t[k], abs=1e-9)
        y = ys[k]
        theta = data.qpos[7:9] + np.pi
        assert theta == pytest.approx(y[L.Y_THETA_B : L.Y_THETA_C + 1], abs=1e-7), t[k]
        assert data.qvel[6:8] == pytest.approx(y[L.Y_THETADOT_B : L.Y_THETADOT_C + 1], abs=1e-6)
        assert data.qvel[3:6] == pytest.approx(y[L.Y_OMEGA : L.Y_OMEGA + 3], abs=1e-6), t[k]
        q_mj = data.qpos[3:7] * np.sign(data.qpos[3])
        q_sc = y[L.Y_QUAT : L.Y_QUAT + 4] / np.linalg.norm(y[L.Y_QUAT : L.Y_QUAT + 4])
        assert q_mj == pytest.approx(q_sc * np.sign(q_sc[0]), abs=1e-7), t[k]
        assert data.qpos[0:3] == pytest.approx(y[L.Y_POS : L.Y_POS + 3], abs=1e-6), t[k]
        checked += 1
    assert checked >= 10
    assert np.all(theta > 2.5)  # the comparison covers nearly the whole 180 deg stroke
