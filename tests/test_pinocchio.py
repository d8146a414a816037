"""Forward dynamics against an independent rigid-body library (Pinocchio: free flyer + 2 revolute).

Pinocchio's free-flyer velocity is the body-frame twist of the joint origin, here A's CG, so its
generalized velocity (v_local, w_local, thetadot_B, thetadot_C) is exactly sim_core's, and its
forward-dynamics accelerations must equal sim_core's derivatives of those speeds.
"""

import numpy as np
import pytest
from conftest import require

from sim_core import layout as L
from sim_core.dynamics import WORK_SIZE, rhs
from sim_core.environment import gravity
from sim_core.model import build_model

pin = require("pinocchio")


def pinocchio_model(model):
    pm = pin.Model()
    ff = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "A")
    pm.appendBodyToJoint(
        ff, pin.Inertia(model.masses[0], np.zeros(3), model.inertia(0)), pin.SE3.Identity()
    )
    for j in range(2):
        point_A, axis = model.hinge(j)
        o = L.P_HINGE + L.HINGE_STRIDE * j
        point_W = model.P[o + L.H_POINT_W : o + L.H_POINT_W + 3]
        # joint frame at the hinge point, wing axes; q = theta - pi (0 when deployed)
        jid = pm.addJoint(
            ff, pin.JointModelRevoluteUnaligned(axis), pin.SE3(np.eye(3), point_A), "BC"[j]
        )
        inertia = pin.Inertia(model.masses[1 + j], -point_W, model.inertia(1 + j))
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    return pm


@pytest.mark.parametrize("with_gravity", [False, True])
def test_forward_dynamics_matches_pinocchio(cfg, with_gravity):
    c = cfg.replace(**{"aero.enabled": False, "gravity.enabled": with_gravity})
    model = build_model(c)
    pm = pinocchio_model(model)
    data = pm.createData()
    rng = np.random.default_rng(7)
    mode = np.array([L.MODE_FREE, L.MODE_FREE], dtype=np.int64)
    f = np.empty(L.N_STATE)
    aux = np.empty(L.N_AUX)
    work = np.empty(WORK_SIZE)
    for _ in range(20):
        y = np.zeros(L.N_STATE)
        y[L.Y_POS : L.Y_POS + 3] = [-8000.0 + rng.normal(0, 50), *rng.normal(0, 5, 2)]
        q = rng.normal(size=4)
        y[L.Y_QUAT : L.Y_QUAT + 4] = q / np.linalg.norm(q)
        y[L.Y_THETA_B : L.Y_THETA_C + 1] = rng.uniform(0.1, 3.0, 2)  # free, before the stop
        y[L.Y_VEL : L.Y_VEL + 3] = rng.normal(0, 30, 3)
        y[L.Y_OMEGA : L.Y_OMEGA + 3] = rng.normal(0, 3, 3)
        y[L.Y_THETADOT_B : L.Y_THETADOT_C + 1] = rng.normal(0, 15, 2)
        assert rhs(y, mode, model.P, model.plates, model.table, f, aux, work) == 0

        qw, qx, qy, qz = y[L.Y_QUAT : L.Y_QUAT + 4]
        qpin = np.concatenate([y[0:3], [qx, qy, qz, qw], y[L.Y_THETA_B : L.Y_THETA_C + 1] - np.pi])
        vpin = y[L.Y_VEL :].copy()
        pm.gravity.linear = np.array([gravity(-y[0], model.P) if with_gravity else 0.0, 0, 0])
        pm.gravity.angular = np.zeros(3)
        tau = np.zeros(8)
        tau[6:] = aux[L.A_TAU_B], aux[L.A_TAU_C]  # the hinge torques (spring and absorber)
        assert np.all(np.abs(tau[6:]) > 0)
        acc = pin.aba(pm, data, qpin, vpin, tau)
        assert np.allclose(f[L.Y_VEL :], acc, rtol=1e-9, atol=1e-9)
        # and the mass matrix is what both agree on: M acc = tau - nle
        M = pin.crba(pm, data, qpin)
        M = np.triu(M) + np.triu(M, 1).T
        nle = pin.nonLinearEffects(pm, data, qpin, vpin)
        assert np.allclose(M @ f[L.Y_VEL :], tau - nle, atol=1e-8)
