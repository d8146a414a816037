"""Equations of motion of the three-body aircraft by the velocity transformation method.

Generalized speeds u = (U, V, W, P, Q, R, thetadot_B, thetadot_C): A's CG velocity and angular
velocity in A's frame and the two hinge rates. Every body's CG velocity and angular velocity is
linear in u, ``v_i = V_i u``, ``w_i = W_i u`` (3x8 partial-velocity matrices, A's frame), so
premultiplying the bodies' Newton-Euler equations by the transposed velocity transformation
removes the joint reactions (Kane's equations; Nikravesh's velocity transformation):

    sum_i V_i^T m_i V_i + W_i^T I_i W_i) udot = sum_i V_i^T (F_i - m_i a0_i)
                                              + W_i^T (T_i - I_i alpha0_i - w_i x I_i w_i) + tau

with a0, alpha0 the velocity-dependent accelerations and tau the hinge torques on the hinge rows.
A held hinge has its acceleration prescribed to zero; its holding torque, and the whole hinge
reaction wrench of each wing, are recovered afterwards from the wing's own Newton-Euler equations.

All functions here are pure functions of (state, mode, model arrays), compiled with numba.
"""

from __future__ import annotations

import math

from numba import njit

from . import layout as L
from . import vec
from .aero import plate_force
from .environment import atmosphere, gravity, wind_at

_PI = math.pi
WORK_SIZE = 415  # scratch floats used by rhs()
W_MASS = 263  # work[W_MASS : W_MASS + 64]: the 8 x 8 generalized mass matrix after rhs()


@njit(cache=True, inline="always")
def _body_inertia(P, i):
    o = L.P_BODY + L.BODY_STRIDE * i
    return P[o], (P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5], P[o + 6], P[o + 7], P[o + 8],
                  P[o + 9])  # fmt: skip


@njit(cache=True, inline="always")
def _hvec(P, j, k):
    o = L.P_HINGE + L.HINGE_STRIDE * j + k
    return (P[o], P[o + 1], P[o + 2])


@njit(cache=True)
def wing_pose(y, P, j):
    """Wing j's (0 = B, 1 = C) rotation to A's frame and CG offset from A's CG (A's frame, m)."""
    theta = y[L.Y_THETA_B + j]
    u = _hvec(P, j, L.H_AXIS)
    R = vec.rot_axis(u, theta - _PI)  # identity when deployed
    rs = vec.mv(R, _hvec(P, j, L.H_POINT_W))
    d = vec.sub(_hvec(P, j, L.H_POINT_A), rs)
    return R, d


@njit(cache=True)
def contact_gap(y, P):
    """Distance from the right wing's tip line to the left wing's mid-plane, minus the clearance, m.

    Both hinge axes are parallel to X_A and the wings turn only about them, so the test is exact in
    A's Y-Z plane: the tip chord line of B is a point there and wing C a segment.
    """
    RB, dB = wing_pose(y, P, 0)
    RC, dC = wing_pose(y, P, 1)
    tip = vec.add(dB, vec.mv(RB, _hvec(P, 0, L.H_TIP_W)))
    c_root = vec.add(dC, vec.mv(RC, vec.sub((0.0, 0.0, 0.0), _hvec(P, 1, L.H_TIP_W))))
    c_tip = vec.add(dC, vec.mv(RC, _hvec(P, 1, L.H_TIP_W)))
    sy = c_tip[1] - c_root[1]
    sz = c_tip[2] - c_root[2]
    py = tip[1] - c_root[1]
    pz = tip[2] - c_root[2]
    s2 = sy * sy + sz * sz
    lam = (py * sy + pz * sz) / s2 if s2 > 0 else 0.0
    lam = min(1.0, max(0.0, lam))
    dy = py - lam * sy
    dz = pz - lam * sz
    return math.sqrt(dy * dy + dz * dz) - P[L.P_CLEARANCE]


@njit(cache=True)
def stop_torque(delta, delta_dot, k, c, ramp):
    """Compliant stop: spring k [N m/rad] and damper c [N m s/rad] with the damping ramped in over
    the first ``ramp`` rad of penetration (smoothstep), so the torque is continuous at first contact. delta > 0
    is penetration; returns the restoring torque (opposing delta)."""
    if ramp > 0:
        x = min(1.0, abs(delta) / ramp)
        c *= x * x * (3.0 - 2.0 * x)  # smoothstep: the torque stays C1 in delta
    return -(k * delta + c * delta_dot)


@njit(cache=True)
def absorber_torque(theta, theta_dot, P, o):
    """Arrival absorber: a rotary damper engaged over the end of the stroke, N m on the wing.

    Its coefficient grows progressively with the engagement x = (theta - theta_start) /
    (pi - theta_start) in [0, 1]: c = c_max x^p, so the entry is smooth and the damping grows as
    the wing slows (a metering-pin dashpot's near-constant force). It resists motion both ways.
    """
    c_max = P[o + L.H_ABS_C]
    start = P[o + L.H_ABS_START]
    if c_max <= 0.0 or theta <= start:
        return 0.0
    x = min(1.0, (theta - start) / (_PI - start))
    return -c_max * x ** P[o + L.H_ABS_EXP] * theta_dot


@njit(cache=True)
def hinge_torque(theta, theta_dot, mode, P, j):
    """Torque of hinge j on its wing about the hinge axis (positive deploys), N m: the moment the
    hinge carries (spring, absorber, latch or stop; held and rigid wings: a constraint, 0 here).

    Free: the constant spring torque T_deploy, the arrival absorber over the end of the stroke,
    and the folded seat pushing back if the wing is pressed beyond folded (theta < 0). Locked:
    the spring, plus either the latch (structural stiffness about 180 deg, with the absorber at
    full engagement) or the linear stop (a two-sided compliant spring-damper about 180 deg).
    """
    o = L.P_HINGE + L.HINGE_STRIDE * j
    ramp = P[o + L.H_RAMP]
    if mode == L.MODE_FREE:
        tau = P[o + L.H_T_DEPLOY] + absorber_torque(theta, theta_dot, P, o)
        if theta < 0.0:
            # the seat pushes towards +theta and cannot pull
            tau += max(
                0.0, -stop_torque(-theta, -theta_dot, P[o + L.H_K_SEAT], P[o + L.H_C_SEAT], ramp)
            )
        return tau
    if mode == L.MODE_LOCKED:
        if int(P[o + L.H_LOCK_MODEL]) == L.LOCK_LATCH:
            latch = stop_torque(theta - _PI, theta_dot, P[o + L.H_K_LATCH], P[o + L.H_C_LATCH],
                                P[o + L.H_LATCH_RAMP])  # fmt: skip
            return P[o + L.H_T_DEPLOY] + latch + absorber_torque(theta, theta_dot, P, o)
        return P[o + L.H_T_DEPLOY] + stop_torque(
            theta - _PI, theta_dot, P[o + L.H_K_STOP], P[o + L.H_C_STOP], ramp
        )
    return 0.0


@njit(cache=True)
def _apply_force(Fs, Ts, i, f, t):
    for k in range(3):
        Fs[i, k] += f[k]
        Ts[i, k] += t[k]


@njit(cache=True)
def rhs(y, mode, P, plates, table, ydot, aux, work):
    """Time derivative of the state and the loads at that state.

    y: state (layout.Y_*); mode: int array of 2 hinge modes (layout.MODE_*); P, plates, table:
    model arrays; ydot (17) and aux (layout.N_AUX) are written; work: float scratch of shape
    (>= WORK_SIZE,) reused between calls. Returns 0, or 1 if the mass matrix is not positive definite.
    """
    n = L.N_SPEEDS
    # --- A's attitude, environment -------------------------------------------------------------
    qr = (y[3], y[4], y[5], y[6])
    qn = math.sqrt(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] + qr[3] * qr[3])
    q = (qr[0] / qn, qr[1] / qn, qr[2] / qn, qr[3] / qn)
    Rna = vec.quat_to_mat(q)
    v = (y[L.Y_VEL], y[L.Y_VEL + 1], y[L.Y_VEL + 2])
    w = (y[L.Y_OMEGA], y[L.Y_OMEGA + 1], y[L.Y_OMEGA + 2])
    h = -y[L.Y_POS]
    _, _, rho = atmosphere(h, P)
    g = gravity(h, P)
    g_A = vec.mtv(Rna, (g * P[L.P_GRAV_ON], 0.0, 0.0))
    wind_A, wind_N = wind_at(h, Rna, P)
    aero_on = P[L.P_AERO_ON] > 0.5

    # --- kinematics of every body: partial velocities Vp (3 bodies, 3, 8), Wp, biases ----------
    for k in range(WORK_SIZE):
        work[k] = 0.0
    Vp = work[0:72].reshape((3, 3, n))
    Wp = work[72:144].reshape((3, 3, n))
    a0 = work[144:153].reshape((3, 3))
    al0 = work[153:162].reshape((3, 3))
    vb = work[162:171].reshape((3, 3))
    wb = work[171:180].reshape((3, 3))
    Ib = work[180:207].reshape((3, 9))
    Rb = work[207:234].reshape((3, 9))
    rho_h = work[234:240].reshape((2, 3))  # hinge point -> wing CG, A's frame
    mass = work[240:243]
    Fs = work[243:252].reshape((3, 3))
    Ts = work[252:261].reshape((3, 3))
    tau = work[261:263]
    M = work[263:327].reshape((n, n))
    Q = work[327:335]
    A = work[335:399].reshape((n, n))
    rhs_v = work[399:407]
    M_h = work[407:409]
    acc_w = work[409:412]
    alp_w = work[412:415]
    for k in range(3):
        Vp[0, k, k] = 1.0
        Wp[0, k, 3 + k] = 1.0
        vb[0, k] = v[k]
        wb[0, k] = w[k]
    wxv = vec.cross(w, v)
    for k in range(3):
        a0[0, k] = wxv[k]
    mA, IA = _body_inertia(P, 0)
    mass[0] = mA
    for k in range(9):
        Ib[0, k] = IA[k]
    for j in range(2):
        i = j + 1
        R, d = wing_pose(y, P, j)
        u = _hvec(P, j, L.H_AXIS)
        thd = y[L.Y_THETADOT_B + j]
        rh = vec.sub(d, _hvec(P, j, L.H_POINT_A))
        e = vec.cross(u, rh)
        # V_i = [I, -[d x], e (hinge column), 0];  W_i = [0, I, u (hinge column), 0]
        for k in range(3):
            Vp[i, k, k] = 1.0
            Wp[i, k, 3 + k] = 1.0
            Vp[i, k, 6 + j] = e[k]
            Wp[i, k, 6 + j] = u[k]
        # -[d x] as the omega block
        Vp[i, 0, 4] = d[2]
        Vp[i, 0, 5] = -d[1]
        Vp[i, 1, 3] = -d[2]
        Vp[i, 1, 5] = d[0]
        Vp[i, 2, 3] = d[1]
        Vp[i, 2, 4] = -d[0]
        wi = vec.add(w, vec.scale(u, thd))
        vi = vec.add(vec.add(v, vec.cross(w, d)), vec.scale(e, thd))
        acc = vec.add(wxv, vec.cross(w, vec.cross(w, d)))
        acc = vec.add(acc, vec.scale(vec.cross(w, e), 2.0 * thd))
        acc = vec.add(acc, vec.scale(vec.cross(u, e), thd * thd))
        alb = vec.scale(vec.cross(w, u), thd)
        mi, Ii = _body_inertia(P, i)
        IiA = vec.mmt(vec.mm(R, Ii), R)
        mass[i] = mi
        for k in range(3):
            a0[i, k] = acc[k]
            al0[i, k] = alb[k]
            vb[i, k] = vi[k]
            wb[i, k] = wi[k]
            rho_h[j, k] = rh[k]
        for k in range(9):
            Ib[i, k] = IiA[k]
            Rb[i, k] = R[k]

    # --- external forces on each body about its CG (A's frame) ----------------------------------
    Rb[0, 0] = 1.0
    Rb[0, 4] = 1.0
    Rb[0, 8] = 1.0
    for i in range(3):
        for k in range(3):
            Fs[i, k] = mass[i] * g_A[k]
    F_aero_A = (0.0, 0.0, 0.0)
    F_aero_total = (0.0, 0.0, 0.0)
    F_zaw = 0.0
    if aero_on:
        for p in range(plates.shape[0]):
            i = int(plates[p, L.PL_BODY])
            R = (Rb[i, 0], Rb[i, 1], Rb[i, 2], Rb[i, 3], Rb[i, 4], Rb[i, 5], Rb[i, 6], Rb[i, 7],
                 Rb[i, 8])  # fmt: skip
            r = vec.mv(R, (plates[p, L.PL_REF], plates[p, L.PL_REF + 1], plates[p, L.PL_REF + 2]))
            xp = vec.mv(R, (plates[p, L.PL_X], plates[p, L.PL_X + 1], plates[p, L.PL_X + 2]))
            yp = vec.mv(R, (plates[p, L.PL_Y], plates[p, L.PL_Y + 1], plates[p, L.PL_Y + 2]))
            zp = vec.mv(R, (plates[p, L.PL_Z], plates[p, L.PL_Z + 1], plates[p, L.PL_Z + 2]))
            wi = (wb[i, 0], wb[i, 1], wb[i, 2])
            vi = (vb[i, 0], vb[i, 1], vb[i, 2])
            vrel = vec.sub(vec.add(vi, vec.cross(wi, r)), wind_A)
            f, m, _ = plate_force(
                vrel,
                xp,
                yp,
                zp,
                plates[p, L.PL_AREA],
                plates[p, L.PL_CHORD],
                rho,
                P[L.P_CF_SPAN],
                int(P[L.P_SIDESLIP]),
                table,
                P[L.P_TABLE_A0],
                P[L.P_TABLE_DA],
            )
            _apply_force(Fs, Ts, i, f, vec.add(m, vec.cross(r, f)))
            F_aero_total = vec.add(F_aero_total, f)
            if i == 0:
                F_aero_A = vec.add(F_aero_A, f)
            if plates[p, L.PL_IS_CENTRE_WING] > 0.5:
                F_zaw = -vec.dot(f, zp)
        # fuselage drag at A's CG
        va = vec.sub(v, wind_A)
        fd = vec.scale(va, -0.5 * rho * P[L.P_FUS_CDA] * vec.norm(va))
        _apply_force(Fs, Ts, 0, fd, (0.0, 0.0, 0.0))
        F_aero_A = vec.add(F_aero_A, fd)
        F_aero_total = vec.add(F_aero_total, fd)

    # --- hinge torques ---------------------------------------------------------------------------
    for j in range(2):
        tau[j] = hinge_torque(y[L.Y_THETA_B + j], y[L.Y_THETADOT_B + j], mode[j], P, j)

    # --- generalized mass matrix and forces ------------------------------------------------------
    for i in range(3):
        wi = (wb[i, 0], wb[i, 1], wb[i, 2])
        Ii = (Ib[i, 0], Ib[i, 1], Ib[i, 2], Ib[i, 3], Ib[i, 4], Ib[i, 5], Ib[i, 6], Ib[i, 7],
              Ib[i, 8])  # fmt: skip
        al = (al0[i, 0], al0[i, 1], al0[i, 2])
        gyro = vec.add(vec.mv(Ii, al), vec.cross(wi, vec.mv(Ii, wi)))
        fres = (Fs[i, 0] - mass[i] * a0[i, 0], Fs[i, 1] - mass[i] * a0[i, 1],
                Fs[i, 2] - mass[i] * a0[i, 2])  # fmt: skip
        tres = (Ts[i, 0] - gyro[0], Ts[i, 1] - gyro[1], Ts[i, 2] - gyro[2])
        for a in range(n):
            Q[a] += (Vp[i, 0, a] * fres[0] + Vp[i, 1, a] * fres[1] + Vp[i, 2, a] * fres[2]
                     + Wp[i, 0, a] * tres[0] + Wp[i, 1, a] * tres[1] + Wp[i, 2, a] * tres[2])  # fmt: skip
            IW0 = Ii[0] * Wp[i, 0, a] + Ii[1] * Wp[i, 1, a] + Ii[2] * Wp[i, 2, a]
            IW1 = Ii[3] * Wp[i, 0, a] + Ii[4] * Wp[i, 1, a] + Ii[5] * Wp[i, 2, a]
            IW2 = Ii[6] * Wp[i, 0, a] + Ii[7] * Wp[i, 1, a] + Ii[8] * Wp[i, 2, a]
            for b in range(a, n):
                val = mass[i] * (Vp[i, 0, a] * Vp[i, 0, b] + Vp[i, 1, a] * Vp[i, 1, b]
                                 + Vp[i, 2, a] * Vp[i, 2, b])  # fmt: skip
                val += IW0 * Wp[i, 0, b] + IW1 * Wp[i, 1, b] + IW2 * Wp[i, 2, b]
                M[a, b] += val
    for a in range(n):
        for b in range(a):
            M[a, b] = M[b, a]

    # --- solve, with held hinges' accelerations prescribed to zero ------------------------------
    for a in range(n):
        rhs_v[a] = Q[a]
        for b in range(n):
            A[a, b] = M[a, b]
    for j in range(2):
        r = 6 + j
        if mode[j] == L.MODE_HELD or mode[j] == L.MODE_RIGID:
            for k in range(n):
                A[r, k] = 0.0
                A[k, r] = 0.0
            A[r, r] = 1.0
            rhs_v[r] = 0.0
        else:
            rhs_v[r] += tau[j]
    # Cholesky factorization A = L L^T (in place, lower triangle)
    for c in range(n):
        s = A[c, c]
        for k in range(c):
            s -= A[c, k] * A[c, k]
        if not s > 0.0:
            return 1
        A[c, c] = math.sqrt(s)
        for r in range(c + 1, n):
            s = A[r, c]
            for k in range(c):
                s -= A[r, k] * A[c, k]
            A[r, c] = s / A[c, c]
    ud = rhs_v
    for r in range(n):
        s = ud[r]
        for k in range(r):
            s -= A[r, k] * ud[k]
        ud[r] = s / A[r, r]
    for r in range(n - 1, -1, -1):
        s = ud[r]
        for k in range(r + 1, n):
            s -= A[k, r] * ud[k]
        ud[r] = s / A[r, r]
    for j in range(2):
        if mode[j] == L.MODE_HELD or mode[j] == L.MODE_RIGID:
            r = 6 + j
            s = -Q[r]
            for k in range(n):
                s += M[r, k] * ud[k]
            tau[j] = s  # the holding torque that keeps thetaddot = 0

    # --- state derivative ------------------------------------------------------------------------
    rdot = vec.mv(Rna, v)
    qd = vec.quat_mul(qr, (0.0, w[0], w[1], w[2]))
    for k in range(3):
        ydot[L.Y_POS + k] = rdot[k]
    for k in range(4):
        ydot[L.Y_QUAT + k] = 0.5 * qd[k]
    for j in range(2):
        held = mode[j] == L.MODE_HELD or mode[j] == L.MODE_RIGID
        ydot[L.Y_THETA_B + j] = 0.0 if held else y[L.Y_THETADOT_B + j]
    for k in range(n):
        ydot[L.Y_VEL + k] = ud[k]

    # --- loads: hinge reactions from each wing's Newton-Euler equations --------------------------
    f_on_A = F_aero_A
    for j in range(2):
        i = j + 1
        for k in range(3):
            s1 = a0[i, k]
            s2 = al0[i, k]
            for a in range(n):
                s1 += Vp[i, k, a] * ud[a]
                s2 += Wp[i, k, a] * ud[a]
            acc_w[k] = s1
            alp_w[k] = s2
        Ii = (Ib[i, 0], Ib[i, 1], Ib[i, 2], Ib[i, 3], Ib[i, 4], Ib[i, 5], Ib[i, 6], Ib[i, 7],
              Ib[i, 8])  # fmt: skip
        wi = (wb[i, 0], wb[i, 1], wb[i, 2])
        fh = (mass[i] * acc_w[0] - Fs[i, 0], mass[i] * acc_w[1] - Fs[i, 1],
              mass[i] * acc_w[2] - Fs[i, 2])  # fmt: skip
        alv = (alp_w[0], alp_w[1], alp_w[2])
        th_cg = vec.sub(vec.add(vec.mv(Ii, alv), vec.cross(wi, vec.mv(Ii, wi))),
                        (Ts[i, 0], Ts[i, 1], Ts[i, 2]))  # fmt: skip
        th_h = vec.add(th_cg, vec.cross((rho_h[j, 0], rho_h[j, 1], rho_h[j, 2]), fh))
        f_on_A = vec.sub(f_on_A, fh)
        M_h[j] = th_h[0]
        base = L.A_FH_B if j == 0 else L.A_FH_C
        tbase = L.A_TH_B if j == 0 else L.A_TH_C
        for k in range(3):
            aux[base + k] = fh[k]
            aux[tbase + k] = th_h[k]
    m_total = mass[0] + mass[1] + mass[2]
    aux[L.A_LOAD_FACTOR_ACCEL] = -f_on_A[2] / (mass[0] * g)
    aux[L.A_M_HINGE_B] = M_h[0]
    aux[L.A_M_HINGE_C] = M_h[1]
    bend = F_zaw * P[L.P_B_A] / 8.0
    if M_h[0] * M_h[1] < 0.0:
        bend += math.copysign(min(abs(M_h[0]), abs(M_h[1])), M_h[0])
    aux[L.A_M_BENDING] = bend
    aux[L.A_F_ZAW] = F_zaw
    aux[L.A_LOAD_FACTOR_AERO] = -F_aero_total[2] / (m_total * g)
    aux[L.A_HEIGHT] = h
    va = vec.sub(v, wind_A)
    vm = vec.norm(va)
    alpha_A = math.atan2(va[2], va[0])
    # lift: the aerodynamic force normal to A's airflow in A's plane of symmetry (stability axes)
    lift = F_aero_total[0] * math.sin(alpha_A) - F_aero_total[2] * math.cos(alpha_A)
    aux[L.A_LOAD_FACTOR_LIFT] = lift / (m_total * g)
    for k in range(3):
        aux[L.A_WIND + k] = wind_N[k]
    aux[L.A_ALPHA] = math.degrees(alpha_A)
    aux[L.A_BETA] = math.degrees(math.asin(va[1] / vm)) if vm > 0 else 0.0
    aux[L.A_AIRSPEED] = vm
    aux[L.A_QBAR] = 0.5 * rho * vm * vm
    aux[L.A_TAU_B] = tau[0]
    aux[L.A_TAU_C] = tau[1]
    aux[L.A_RHO] = rho
    aux[L.A_G] = g
    return 0


@njit(cache=True)
def body_states(y, P, out):
    """Each body's inertial state: out[i] = (p_N (3), v_N (3), q body->N (4), w body frame (3)).

    Positions and velocities are of the body's CG in the inertial frame N (m, m/s).
    """
    qr = (y[3], y[4], y[5], y[6])
    qn = math.sqrt(qr[0] ** 2 + qr[1] ** 2 + qr[2] ** 2 + qr[3] ** 2)
    q = (qr[0] / qn, qr[1] / qn, qr[2] / qn, qr[3] / qn)
    Rna = vec.quat_to_mat(q)
    v = (y[L.Y_VEL], y[L.Y_VEL + 1], y[L.Y_VEL + 2])
    w = (y[L.Y_OMEGA], y[L.Y_OMEGA + 1], y[L.Y_OMEGA + 2])
    pA = (y[0], y[1], y[2])
    vN = vec.mv(Rna, v)
    for k in range(3):
        out[0, k] = pA[k]
        out[0, 3 + k] = vN[k]
        out[0, 10 + k] = w[k]
    for k in range(4):
        out[0, 6 + k] = q[k]
    for j in range(2):
        R, d = wing_pose(y, P, j)
        u = _hvec(P, j, L.H_AXIS)
        thd = y[L.Y_THETADOT_B + j]
        e = vec.cross(u, vec.sub(d, _hvec(P, j, L.H_POINT_A)))
        vi = vec.add(vec.add(v, vec.cross(w, d)), vec.scale(e, thd))
        wi = vec.mtv(R, vec.add(w, vec.scale(u, thd)))
        p = vec.add(pA, vec.mv(Rna, d))
        vn = vec.mv(Rna, vi)
        qi = vec.quat_mul(q, vec.quat_axis(u, y[L.Y_THETA_B + j] - _PI))
        for k in range(3):
            out[j + 1, k] = p[k]
            out[j + 1, 3 + k] = vn[k]
            out[j + 1, 10 + k] = wi[k]
        for k in range(4):
            out[j + 1, 6 + k] = qi[k]
