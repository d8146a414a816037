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

import numpy as np
from numba import njit

from . import fpmath, vec
from . import layout as L
from .aero import plate_force
from .environment import atmosphere, gravity, wind_at

_PI = math.pi
WORK_SIZE = L.N_WORK  # scratch floats used by rhs() (layout.W_*)
W_MASS = L.W_MASS  # work[W_MASS : W_MASS + 64]: the 8 x 8 generalized mass matrix after rhs()


@njit(cache=True, inline="always")
def _body_inertia(P, i):
    o = L.P_BODY + L.BODY_STRIDE * i
    return P[o], (
        P[o + 1],
        P[o + 2],
        P[o + 3],
        P[o + 4],
        P[o + 5],
        P[o + 6],
        P[o + 7],
        P[o + 8],
        P[o + 9],
    )


@njit(cache=True, inline="always")
def _hvec(P, j, k):
    o = L.P_HINGE + L.HINGE_STRIDE * j + k
    return (P[o], P[o + 1], P[o + 2])


# Indices into rhs's work array (layout.W_*): blocks of per-body 3-vectors or 3x3 matrices, the
# partial velocities, and the N_SPEEDS x N_SPEEDS matrices. The steps of rhs index the one flat
# array rather than reshaped views of it: each array handed to a compiled function is reference
# counted, which would cost more than the arithmetic in a kernel called every step.
@njit(cache=True, inline="always")
def _v3(block, i):
    """Index of body (or hinge) i's 3-vector in a block of 3-vectors."""
    return block + 3 * i


@njit(cache=True, inline="always")
def _m9(block, i):
    """Index of body i's row-major 3x3 matrix in a block of matrices."""
    return block + 9 * i


@njit(cache=True, inline="always")
def _vp(i, k, a):
    """Index of V_i[k, a] (layout.W_VP): body i's CG partial velocity, component k, speed a."""
    return L.W_VP + (3 * i + k) * L.N_SPEEDS + a


@njit(cache=True, inline="always")
def _wp(i, k, a):
    """Index of W_i[k, a] (layout.W_WP): body i's partial angular velocity."""
    return L.W_WP + (3 * i + k) * L.N_SPEEDS + a


@njit(cache=True, inline="always")
def _nn(block, a, b):
    """Index of element [a, b] of an N_SPEEDS x N_SPEEDS block (layout.W_MASS, W_FACTOR)."""
    return block + L.N_SPEEDS * a + b


@njit(cache=True, inline="always")
def _get3(work, o):
    return (work[o], work[o + 1], work[o + 2])


@njit(cache=True, inline="always")
def _get9(work, o):
    return (
        work[o],
        work[o + 1],
        work[o + 2],
        work[o + 3],
        work[o + 4],
        work[o + 5],
        work[o + 6],
        work[o + 7],
        work[o + 8],
    )


@njit(cache=True, inline="always")
def _put3(work, o, x):
    work[o] = x[0]
    work[o + 1] = x[1]
    work[o + 2] = x[2]


@njit(cache=True, inline="always")
def _held_or_rigid(mode):
    """True when a hinge in this mode fixes its wing to A (held folded, or locked rigid): its
    acceleration is prescribed to zero and its torque is the reaction that holds it."""
    return mode == L.MODE_HELD or mode == L.MODE_RIGID


@njit(cache=True, inline="always")
def wing_pose(y, P, j):
    """Wing j's (0 = B, 1 = C) rotation to A's frame and CG offset from A's CG (A's frame, m)."""
    theta = y[L.Y_THETA_B + j]
    u = _hvec(P, j, L.H_AXIS)
    R = vec.rot_axis(u, theta - _PI)  # identity when deployed
    rs = vec.mv(R, _hvec(P, j, L.H_POINT_W))
    d = vec.sub(_hvec(P, j, L.H_POINT_A), rs)
    return R, d


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def stop_torque(delta, delta_dot, k, c, ramp):
    """Compliant stop: spring k [N m/rad] and damper c [N m s/rad] with the damping ramped in over
    the first ``ramp`` rad of penetration (smoothstep), so the torque is continuous at first contact. delta > 0
    is penetration; returns the restoring torque (opposing delta)."""
    if ramp > 0:
        x = min(1.0, abs(delta) / ramp)
        c *= x * x * (3.0 - 2.0 * x)  # smoothstep: the torque stays C1 in delta
    return -(k * delta + c * delta_dot)


@njit(cache=True, inline="always")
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
    return -c_max * fpmath.pow(x, P[o + L.H_ABS_EXP]) * theta_dot


@njit(cache=True, inline="always")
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
            latch = stop_torque(
                theta - _PI,
                theta_dot,
                P[o + L.H_K_LATCH],
                P[o + L.H_C_LATCH],
                P[o + L.H_LATCH_RAMP],
            )
            return P[o + L.H_T_DEPLOY] + latch + absorber_torque(theta, theta_dot, P, o)
        return P[o + L.H_T_DEPLOY] + stop_torque(
            theta - _PI, theta_dot, P[o + L.H_K_STOP], P[o + L.H_C_STOP], ramp
        )
    return 0.0


@njit(cache=True, inline="always")
def _apply_force(work, i, f, t):
    """Add force f and moment t (about the CG) to body i's external load."""
    for k in range(3):
        work[_v3(L.W_FORCE, i) + k] += f[k]
        work[_v3(L.W_TORQUE, i) + k] += t[k]


@njit(cache=True, inline="always")
def _kinematics(y, P, v, w, work):
    """Every body's partial velocities V_i, W_i (W_VP, W_WP), velocity-dependent accelerations
    (W_A0, W_ALPHA0), CG and angular velocities (W_VEL, W_OMEGA), inertia and rotation in A's
    frame (W_INERTIA, W_ROT), mass (W_BODY_MASS), and each wing's hinge-to-CG offset (W_RHO_H).
    v, w: A's CG velocity and angular velocity (A's frame)."""
    for k in range(3):
        work[_vp(0, k, k)] = 1.0
        work[_wp(0, k, 3 + k)] = 1.0
    _put3(work, _v3(L.W_VEL, 0), v)
    _put3(work, _v3(L.W_OMEGA, 0), w)
    wxv = vec.cross(w, v)
    _put3(work, _v3(L.W_A0, 0), wxv)
    mA, IA = _body_inertia(P, 0)
    work[L.W_BODY_MASS] = mA
    for k in range(9):
        work[_m9(L.W_INERTIA, 0) + k] = IA[k]
    for k in (0, 4, 8):
        work[_m9(L.W_ROT, 0) + k] = 1.0
    for j in range(2):
        i = j + 1
        R, d = wing_pose(y, P, j)
        u = _hvec(P, j, L.H_AXIS)
        thd = y[L.Y_THETADOT_B + j]
        rh = vec.sub(d, _hvec(P, j, L.H_POINT_A))
        e = vec.cross(u, rh)
        # V_i = [I, -[d x], e (hinge column), 0];  W_i = [0, I, u (hinge column), 0]
        for k in range(3):
            work[_vp(i, k, k)] = 1.0
            work[_wp(i, k, 3 + k)] = 1.0
            work[_vp(i, k, 6 + j)] = e[k]
            work[_wp(i, k, 6 + j)] = u[k]
        # -[d x] as the omega block
        work[_vp(i, 0, 4)] = d[2]
        work[_vp(i, 0, 5)] = -d[1]
        work[_vp(i, 1, 3)] = -d[2]
        work[_vp(i, 1, 5)] = d[0]
        work[_vp(i, 2, 3)] = d[1]
        work[_vp(i, 2, 4)] = -d[0]
        wi = vec.add(w, vec.scale(u, thd))
        vi = vec.add(vec.add(v, vec.cross(w, d)), vec.scale(e, thd))
        acc = vec.add(wxv, vec.cross(w, vec.cross(w, d)))
        acc = vec.add(acc, vec.scale(vec.cross(w, e), 2.0 * thd))
        acc = vec.add(acc, vec.scale(vec.cross(u, e), thd * thd))
        alb = vec.scale(vec.cross(w, u), thd)
        mi, Ii = _body_inertia(P, i)
        IiA = vec.mmt(vec.mm(R, Ii), R)
        work[L.W_BODY_MASS + i] = mi
        _put3(work, _v3(L.W_A0, i), acc)
        _put3(work, _v3(L.W_ALPHA0, i), alb)
        _put3(work, _v3(L.W_VEL, i), vi)
        _put3(work, _v3(L.W_OMEGA, i), wi)
        _put3(work, _v3(L.W_RHO_H, j), rh)
        for k in range(9):
            work[_m9(L.W_INERTIA, i) + k] = IiA[k]
            work[_m9(L.W_ROT, i) + k] = R[k]


@njit(cache=True, inline="always")
def _weights(g_A, work):
    """Each body's weight (g_A: gravity in A's frame) as the first of its external forces."""
    for i in range(3):
        for k in range(3):
            work[_v3(L.W_FORCE, i) + k] = work[L.W_BODY_MASS + i] * g_A[k]


@njit(cache=True, inline="always")
def _plate_load(plates, p, R, vi, wi, wind_A, rho, P, table):
    """Plate p's aerodynamic force and its moment about its body's CG, and the plate's normal, all
    in A's frame. R, vi, wi: the body's rotation to A's frame, CG velocity and angular velocity."""
    r = (plates[p, L.PL_REF], plates[p, L.PL_REF + 1], plates[p, L.PL_REF + 2])
    xp = (plates[p, L.PL_X], plates[p, L.PL_X + 1], plates[p, L.PL_X + 2])
    yp = (plates[p, L.PL_Y], plates[p, L.PL_Y + 1], plates[p, L.PL_Y + 2])
    zp = (plates[p, L.PL_Z], plates[p, L.PL_Z + 1], plates[p, L.PL_Z + 2])
    if plates[p, L.PL_BODY] != 0.0:  # a wing's plate; A's frame is its own (R = I)
        r, xp, yp, zp = vec.mv(R, r), vec.mv(R, xp), vec.mv(R, yp), vec.mv(R, zp)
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
    return f, vec.add(m, vec.cross(r, f)), zp


@njit(cache=True, inline="always")
def _aerodynamics(v, wind_A, rho, P, plates, table, work):
    """Add every plate's load and the fuselage drag to the bodies' external loads (W_FORCE,
    W_TORQUE). Returns the aerodynamic force on A, the total aerodynamic force, and F_ZAw of
    Eq. (15) (the centre wing's upward normal force), A's frame."""
    F_aero_A = (0.0, 0.0, 0.0)
    F_aero_total = (0.0, 0.0, 0.0)
    F_zaw = 0.0
    for p in range(plates.shape[0]):
        i = int(plates[p, L.PL_BODY])
        R = _get9(work, _m9(L.W_ROT, i))
        vi = _get3(work, _v3(L.W_VEL, i))
        wi = _get3(work, _v3(L.W_OMEGA, i))
        f, t, zp = _plate_load(plates, p, R, vi, wi, wind_A, rho, P, table)
        _apply_force(work, i, f, t)
        F_aero_total = vec.add(F_aero_total, f)
        if i == 0:
            F_aero_A = vec.add(F_aero_A, f)
        if plates[p, L.PL_IS_CENTRE_WING] > 0.5:
            F_zaw = -vec.dot(f, zp)
    # fuselage drag at A's CG
    va = vec.sub(v, wind_A)
    fd = vec.scale(va, -0.5 * rho * P[L.P_FUS_CDA] * vec.norm(va))
    _apply_force(work, 0, fd, (0.0, 0.0, 0.0))
    F_aero_A = vec.add(F_aero_A, fd)
    F_aero_total = vec.add(F_aero_total, fd)
    return F_aero_A, F_aero_total, F_zaw


@njit(cache=True, inline="always")
def _hinge_torques(y, mode, P, work):
    """Each hinge's spring and stop torque on its wing (W_TAU; 0 for a held or rigid wing)."""
    for j in range(2):
        work[L.W_TAU + j] = hinge_torque(y[L.Y_THETA_B + j], y[L.Y_THETADOT_B + j], mode[j], P, j)


@njit(cache=True, inline="always")
def _mass_matrix_and_bias(work):
    """Add every body's share to the generalized mass matrix M = sum V^T m V + W^T I W (W_MASS)
    and to the generalized forces less the bias terms, Q = sum V^T (F - m a0) + W^T (T - I alpha0
    - w x I w) (W_BIAS). Both must be zero on entry.

    Only the nonzero columns of each body's V and W enter: A's are [I 0 0 0] and [0 I 0 0], so
    its share is m_A on the velocity block and I_A on the rate block; a wing's other hinge column
    is zero. Leaving out the terms that are zero gives the same sums bit for bit."""
    n = L.N_SPEEDS
    for i in range(3):
        mi = work[L.W_BODY_MASS + i]
        wi = _get3(work, _v3(L.W_OMEGA, i))
        Ii = _get9(work, _m9(L.W_INERTIA, i))
        al = _get3(work, _v3(L.W_ALPHA0, i))
        a0 = _get3(work, _v3(L.W_A0, i))
        F = _get3(work, _v3(L.W_FORCE, i))
        T = _get3(work, _v3(L.W_TORQUE, i))
        gyro = vec.add(vec.mv(Ii, al), vec.cross(wi, vec.mv(Ii, wi)))
        fres = (F[0] - mi * a0[0], F[1] - mi * a0[1], F[2] - mi * a0[2])
        tres = (T[0] - gyro[0], T[1] - gyro[1], T[2] - gyro[2])
        if i == 0:
            for k in range(3):
                work[L.W_BIAS + k] += fres[k]
                work[L.W_BIAS + 3 + k] += tres[k]
                work[_nn(L.W_MASS, k, k)] += mi
                for c in range(k, 3):
                    work[_nn(L.W_MASS, 3 + k, 3 + c)] += Ii[3 * c + k]
            continue
        other = 6 + (2 - i)  # the other wing's hinge column: zero in V_i and W_i
        for a in range(n):
            if a == other:
                continue
            Va = (work[_vp(i, 0, a)], work[_vp(i, 1, a)], work[_vp(i, 2, a)])
            Wa = (work[_wp(i, 0, a)], work[_wp(i, 1, a)], work[_wp(i, 2, a)])
            work[L.W_BIAS + a] += (
                Va[0] * fres[0]
                + Va[1] * fres[1]
                + Va[2] * fres[2]
                + Wa[0] * tres[0]
                + Wa[1] * tres[1]
                + Wa[2] * tres[2]
            )
            IW0 = Ii[0] * Wa[0] + Ii[1] * Wa[1] + Ii[2] * Wa[2]
            IW1 = Ii[3] * Wa[0] + Ii[4] * Wa[1] + Ii[5] * Wa[2]
            IW2 = Ii[6] * Wa[0] + Ii[7] * Wa[1] + Ii[8] * Wa[2]
            for b in range(a, n):
                if b == other:
                    continue
                Vb = (work[_vp(i, 0, b)], work[_vp(i, 1, b)], work[_vp(i, 2, b)])
                val = mi * (Va[0] * Vb[0] + Va[1] * Vb[1] + Va[2] * Vb[2])
                val += (
                    IW0 * work[_wp(i, 0, b)] + IW1 * work[_wp(i, 1, b)] + IW2 * work[_wp(i, 2, b)]
                )
                work[_nn(L.W_MASS, a, b)] += val
    for a in range(n):
        for b in range(a):
            work[_nn(L.W_MASS, a, b)] = work[_nn(L.W_MASS, b, a)]


@njit(cache=True, inline="always")
def _row(p, first_free):
    """Row of the p-th unknown of a system whose first six rows are A's speeds and whose hinge
    rows from ``first_free`` on are free (6: both or only B's, 7: only C's)."""
    return p if p < 6 else first_free + (p - 6)


@njit(cache=True, inline="always")
def _cholesky_solve(work, A, F, x, m, first_free):
    """Solve A z = x (x becomes z) over the ``m`` unknowns numbered by :func:`_row` (all
    N_SPEEDS: m = N_SPEEDS, first_free = 6) by the Cholesky factorization A = L L^T, L written
    into F's lower triangle (F = A: in place; only A's lower triangle is read, each entry before
    F's is written). A, F, x: offsets of N_SPEEDS x N_SPEEDS blocks and an N_SPEEDS block of the
    work array. Returns 0, or 1 if A is not positive definite."""
    for pc in range(m):
        c = _row(pc, first_free)
        s = work[_nn(A, c, c)]
        for pk in range(pc):
            k = _row(pk, first_free)
            s -= work[_nn(F, c, k)] * work[_nn(F, c, k)]
        if not s > 0.0:
            return 1
        d = math.sqrt(s)
        work[_nn(F, c, c)] = d
        for pr in range(pc + 1, m):
            r = _row(pr, first_free)
            s = work[_nn(A, r, c)]
            for pk in range(pc):
                k = _row(pk, first_free)
                s -= work[_nn(F, r, k)] * work[_nn(F, c, k)]
            work[_nn(F, r, c)] = s / d
    for pr in range(m):
        r = _row(pr, first_free)
        s = work[x + r]
        for pk in range(pr):
            k = _row(pk, first_free)
            s -= work[_nn(F, r, k)] * work[x + k]
        work[x + r] = s / work[_nn(F, r, r)]
    for pr in range(m - 1, -1, -1):
        r = _row(pr, first_free)
        s = work[x + r]
        for pk in range(pr + 1, m):
            k = _row(pk, first_free)
            s -= work[_nn(F, k, r)] * work[x + k]
        work[x + r] = s / work[_nn(F, r, r)]
    return 0


@njit(cache=True)
def plastic_impact(work, rows, u, u_new):
    """A plastic impact that stops the hinges ``rows`` (indices into the generalized speeds):
    u_new = u - M^-1 J^T lambda with J u_new = 0, J the rows of those speeds, M the mass matrix
    at W_MASS of ``work`` (kept). Momentum is kept, kinetic energy lost. Every sum in a fixed
    order (no BLAS, whose kernels round by CPU). Returns the energy lost (J), or NaN if M is not
    positive definite."""
    n = L.N_SPEEDS
    m = rows.shape[0]
    X = np.empty((m, n))  # the columns M^-1 J^T
    scratch = np.empty(n * n + n)
    for i in range(m):
        for a in range(n):
            for b in range(n):
                scratch[a * n + b] = work[_nn(L.W_MASS, a, b)]
            scratch[n * n + a] = 0.0
        scratch[n * n + rows[i]] = 1.0
        if _cholesky_solve(scratch, 0, 0, n * n, n, 6) != 0:
            return math.nan
        for a in range(n):
            X[i, a] = scratch[n * n + a]
    # lambda from (J M^-1 J^T) lambda = J u: one or two unknowns
    if m == 1:
        lam0 = u[rows[0]] / X[0, rows[0]]
        lam1 = 0.0
    else:
        s00, s01 = X[0, rows[0]], X[1, rows[0]]
        s10, s11 = X[0, rows[1]], X[1, rows[1]]
        det = s00 * s11 - s01 * s10
        lam0 = (u[rows[0]] * s11 - s01 * u[rows[1]]) / det
        lam1 = (s00 * u[rows[1]] - s10 * u[rows[0]]) / det
    for a in range(n):
        u_new[a] = u[a] - X[0, a] * lam0
        if m == 2:
            u_new[a] -= X[1, a] * lam1
    for i in range(m):
        u_new[rows[i]] = 0.0  # J u_new = 0 exactly, not to rounding
    e0 = 0.0
    e1 = 0.0
    for a in range(n):
        for b in range(n):
            Mab = work[_nn(L.W_MASS, a, b)]
            e0 += u[a] * Mab * u[b]
            e1 += u_new[a] * Mab * u_new[b]
    return 0.5 * (e0 - e1)


@njit(cache=True, inline="always")
def _solve(mode, work):
    """The generalized accelerations udot (W_UDOT) from M udot = Q + tau, the held or rigid
    hinges' rows replaced by a prescribed zero acceleration; then those hinges' holding torques
    into W_TAU. Returns 0, or 1 if M is not positive definite.

    The Cholesky factorization (:func:`_cholesky_solve`, into W_FACTOR's lower triangle) and the
    two substitutions run over the unknowns alone: A's six speeds and the free hinges' rates. A
    prescribed row of the full system (a unit row and column) factors to a unit row that every
    sum meets as a zero term, so leaving it out gives the same numbers bit for bit."""
    free_b = not _held_or_rigid(mode[0])
    free_c = not _held_or_rigid(mode[1])
    m = 6 + int(free_b) + int(free_c)
    first = 6 if free_b else 7
    for j in range(2):
        r = 6 + j
        if _held_or_rigid(mode[j]):
            work[L.W_UDOT + r] = 0.0
        else:
            work[L.W_UDOT + r] = work[L.W_BIAS + r] + work[L.W_TAU + j]
    for p in range(6):
        work[L.W_UDOT + p] = work[L.W_BIAS + p]
    if _cholesky_solve(work, L.W_MASS, L.W_FACTOR, L.W_UDOT, m, first) != 0:
        return 1
    for j in range(2):
        if _held_or_rigid(mode[j]):
            r = 6 + j
            s = -work[L.W_BIAS + r]
            for k in range(L.N_SPEEDS):
                s += work[_nn(L.W_MASS, r, k)] * work[L.W_UDOT + k]
            work[L.W_TAU + j] = s  # the holding torque that keeps thetaddot = 0
    return 0


@njit(cache=True, inline="always")
def _state_derivative(y, mode, qr, Rna, v, w, work, ydot):
    """ydot from the generalized accelerations (W_UDOT); qr: A's quaternion as stored."""
    rdot = vec.mv(Rna, v)
    qd = vec.quat_mul(qr, (0.0, w[0], w[1], w[2]))
    for k in range(3):
        ydot[L.Y_POS + k] = rdot[k]
    for k in range(4):
        ydot[L.Y_QUAT + k] = 0.5 * qd[k]
    for j in range(2):
        ydot[L.Y_THETA_B + j] = 0.0 if _held_or_rigid(mode[j]) else y[L.Y_THETADOT_B + j]
    for k in range(L.N_SPEEDS):
        ydot[L.Y_VEL + k] = work[L.W_UDOT + k]


@njit(cache=True, inline="always")
def _reactions(F_aero_A, work, aux):
    """Each wing's hinge reaction from its own Newton-Euler equations: the force on the wing and
    the moment about the hinge point (A's frame) into aux, the moment's X_A-component into
    W_M_HINGE. Returns the force on A of the air and both hinges."""
    n = L.N_SPEEDS
    f_on_A = F_aero_A
    for j in range(2):
        i = j + 1
        for k in range(3):
            s1 = work[_v3(L.W_A0, i) + k]
            s2 = work[_v3(L.W_ALPHA0, i) + k]
            for a in range(n):
                s1 += work[_vp(i, k, a)] * work[L.W_UDOT + a]
                s2 += work[_wp(i, k, a)] * work[L.W_UDOT + a]
            work[L.W_ACC_WING + k] = s1
            work[L.W_ALPHA_WING + k] = s2
        mi = work[L.W_BODY_MASS + i]
        Ii = _get9(work, _m9(L.W_INERTIA, i))
        wi = _get3(work, _v3(L.W_OMEGA, i))
        acc_w = _get3(work, L.W_ACC_WING)
        F = _get3(work, _v3(L.W_FORCE, i))
        fh = (mi * acc_w[0] - F[0], mi * acc_w[1] - F[1], mi * acc_w[2] - F[2])
        alv = _get3(work, L.W_ALPHA_WING)
        T = _get3(work, _v3(L.W_TORQUE, i))
        th_cg = vec.sub(vec.add(vec.mv(Ii, alv), vec.cross(wi, vec.mv(Ii, wi))), T)
        th_h = vec.add(th_cg, vec.cross(_get3(work, _v3(L.W_RHO_H, j)), fh))
        f_on_A = vec.sub(f_on_A, fh)
        work[L.W_M_HINGE + j] = th_h[0]
        base = L.A_FH_B if j == 0 else L.A_FH_C
        tbase = L.A_TH_B if j == 0 else L.A_TH_C
        for k in range(3):
            aux[base + k] = fh[k]
            aux[tbase + k] = th_h[k]
    return f_on_A


@njit(cache=True, inline="always")
def _loads(v, h, rho, g, wind_A, wind_N, f_on_A, F_aero_total, F_zaw, P, work, aux):
    """The load factors, hinge and bending moments, air data and environment into aux."""
    mass = _get3(work, L.W_BODY_MASS)
    M_h = (work[L.W_M_HINGE], work[L.W_M_HINGE + 1])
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
    alpha_A = fpmath.atan2(va[2], va[0])
    # lift: the aerodynamic force normal to A's airflow in A's plane of symmetry (stability axes)
    lift = F_aero_total[0] * fpmath.sin(alpha_A) - F_aero_total[2] * fpmath.cos(alpha_A)
    aux[L.A_LOAD_FACTOR_LIFT] = lift / (m_total * g)
    for k in range(3):
        aux[L.A_WIND + k] = wind_N[k]
    aux[L.A_ALPHA] = math.degrees(alpha_A)
    # the sideslip asin(v / |v|), as an angle whose sine and cosine are v and the rest of |v|
    aux[L.A_BETA] = math.degrees(fpmath.atan2(va[1], math.sqrt(va[0] * va[0] + va[2] * va[2])))
    aux[L.A_AIRSPEED] = vm
    aux[L.A_QBAR] = 0.5 * rho * vm * vm
    aux[L.A_TAU_B] = work[L.W_TAU]
    aux[L.A_TAU_C] = work[L.W_TAU + 1]
    aux[L.A_RHO] = rho
    aux[L.A_G] = g


@njit(cache=True, inline="always")
def _clear(work):
    """Zero what the steps of an evaluation add into or write only in part: the partial
    velocities (sparse), A's alpha0 and rotation (its zeros), the external moments, the mass
    matrix and the generalized forces. Every other entry is written before it is read."""
    for k in range(L.W_A0):  # W_VP, W_WP
        work[k] = 0.0
    for k in range(3):
        work[_v3(L.W_ALPHA0, 0) + k] = 0.0
    for k in range(9):
        work[_m9(L.W_ROT, 0) + k] = 0.0
        work[L.W_TORQUE + k] = 0.0
    for k in range(L.W_MASS, L.W_FACTOR):  # W_MASS, W_BIAS
        work[k] = 0.0


@njit(cache=True)
def _derivative(y, mode, P, plates, table, ydot, work):
    """The state derivative into ydot (:func:`rhs` without the loads), and what the load
    recovery needs of it: (status, v, h, rho, g, wind_A, wind_N, F_aero_A, F_aero_total, F_zaw),
    status 1 if the mass matrix is not positive definite."""
    _clear(work)
    # A's attitude, environment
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

    _kinematics(y, P, v, w, work)
    _weights(g_A, work)
    F_aero_A = (0.0, 0.0, 0.0)
    F_aero_total = (0.0, 0.0, 0.0)
    F_zaw = 0.0
    if P[L.P_AERO_ON] > 0.5:
        F_aero_A, F_aero_total, F_zaw = _aerodynamics(v, wind_A, rho, P, plates, table, work)
    _hinge_torques(y, mode, P, work)
    _mass_matrix_and_bias(work)
    status = _solve(mode, work)
    if status == 0:
        _state_derivative(y, mode, qr, Rna, v, w, work, ydot)
    return status, v, h, rho, g, wind_A, wind_N, F_aero_A, F_aero_total, F_zaw


@njit(cache=True)
def rhs(y, mode, P, plates, table, ydot, aux, work):
    """Time derivative of the state and the loads at that state.

    y: state (layout.Y_*); mode: int array of 2 hinge modes (layout.MODE_*); P, plates, table:
    model arrays; ydot (17) and aux (layout.N_AUX) are written; work: float scratch of shape
    (>= WORK_SIZE,) reused between calls, laid out as layout.W_*. Returns 0, or 1 if the mass
    matrix is not positive definite.
    """
    status, v, h, rho, g, wind_A, wind_N, F_aero_A, F_aero_total, F_zaw = _derivative(
        y, mode, P, plates, table, ydot, work
    )
    if status != 0:
        return 1
    f_on_A = _reactions(F_aero_A, work, aux)
    _loads(v, h, rho, g, wind_A, wind_N, f_on_A, F_aero_total, F_zaw, P, work, aux)
    return 0


@njit(cache=True)
def derivative(y, mode, P, plates, table, ydot, work):
    """The time derivative of the state alone (:func:`rhs` without the load recovery, the same
    ydot to the bit): for the evaluations whose loads nobody reads (the predictor of a PECE
    step, the stages of an RK4 step). Returns 0, or 1 if the mass matrix is not positive
    definite."""
    return 1 if _derivative(y, mode, P, plates, table, ydot, work)[0] != 0 else 0


@njit(cache=True)
def body_states(y, P, out):
    """Each body's inertial state: out[i] = (p_N (3), v_N (3), q body->N (4), w body frame (3)).

    Positions and velocities are of the body's CG in the inertial frame N (m, m/s).
    """
    qr = (y[3], y[4], y[5], y[6])
    qn = math.sqrt(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] + qr[3] * qr[3])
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
