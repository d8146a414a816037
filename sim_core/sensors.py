"""The flight software's sensors, computed from the simulation's state (docs/fsil.md, "Sensors").

:class:`SensorModel` turns one state (``y``, ``aux``, hinge modes) at sim time ``t`` into a
:class:`~sim_core.interface.sensors.SensorFrame`: an IMU on body A (specific force and angular
rate, with white noise, a random initial bias, a bias random walk and saturation), an absolute
encoder on each hinge (noise, then quantization), a latch switch on each hinge (closed within
``latch_switch.travel_deg`` of aligned) and static and dynamic pressure (the atmosphere model at
A's height; 0.5 rho V^2 of A's airspeed). The configured sensor fault is applied last. The noise
comes from one seeded numpy Generator that draws the same numbers per sample whatever the state
or the faults, so the same seed and the same sample times give the same samples offline and in
the graph.

The specific force is A's inertial acceleration less gravity, i.e. the non-gravitational force on
A (aerodynamics and the hinge reactions) over m_A: the acceleration comes from the equations of
motion (``dynamics.rhs``: dv/dt + omega x v, in A's axes), so a folded aircraft in free fall with
the aerodynamics off reads 0.
"""

from __future__ import annotations

import math

import numpy as np

from . import layout as L
from .config import Config
from .dynamics import WORK_SIZE, rhs
from .environment import atmosphere
from .interface.sensors import SensorFrame
from .model import Model, build_model

G_UNIT = 9.80665  # m/s^2: the "g" of accelerometer specifications (mg, ug, ranges)
N_DRAWS = 16  # normals per sample: accel 3, gyro 3, accel walk 3, gyro walk 3, encoders 2, p 2


def sensor_rng(seed: int, stream: int) -> np.random.Generator:
    """The Generator of one stream (0: sensors, 1: actuators) of a seed."""
    return np.random.default_rng([int(seed), stream])


class SensorModel:
    """The sensors of one run: ``sample(t, y, aux, mode)`` at increasing times."""

    def __init__(self, model_or_cfg: Model | Config, seed: int | None = None):
        model = model_or_cfg if isinstance(model_or_cfg, Model) else build_model(model_or_cfg)
        self.model = model
        cfg = model.config
        s = cfg.sensors
        self.cfg = s
        self.fault = cfg.faults.sensor
        self.seed = s.seed if seed is None else int(seed)
        self.rng = sensor_rng(self.seed, 0)
        imu = s.imu
        rate = s.rate_hz
        self.accel_sigma = imu.accel_noise_density_ug_per_rtHz * 1e-6 * G_UNIT * math.sqrt(rate)
        self.gyro_sigma = math.radians(imu.gyro_noise_density_dps_per_rtHz) * math.sqrt(rate)
        self.accel_walk = imu.accel_bias_walk_ug_per_s_rtHz * 1e-6 * G_UNIT  # per sqrt(s)
        self.gyro_walk = math.radians(imu.gyro_bias_walk_dps_per_s_rtHz)
        self.accel_max = imu.accel_range_g * G_UNIT
        self.gyro_max = math.radians(imu.gyro_range_dps)
        b0 = self.rng.standard_normal(6)
        self.accel_bias = b0[:3] * imu.accel_bias_mg * 1e-3 * G_UNIT
        self.gyro_bias = b0[3:] * math.radians(imu.gyro_bias_dps)
        self.enc_res = math.radians(s.encoder.resolution_deg)
        self.enc_noise = math.radians(s.encoder.noise_deg)
        self.latch_from = math.pi - math.radians(s.latch_switch.travel_deg)
        self._t_prev: float | None = None
        self._held: dict[str, tuple] = {}  # the stuck fault's frozen values
        self._last: dict[str, tuple] = {}  # each channel's last value before the fault
        self._work = np.empty(WORK_SIZE)
        self._f = np.empty(L.N_STATE)
        self._aux = np.empty(L.N_AUX)

    # ---- truth ----------------------------------------------------------------------------
    def specific_force(self, y: np.ndarray, mode: np.ndarray) -> np.ndarray:
        """Non-gravitational force on A / m_A in A's axes, m/s^2, without sensor errors."""
        m = self.model
        mode = np.asarray(mode, dtype=np.int64)
        rhs(y, mode, m.P, m.plates, m.table, self._f, self._aux, self._work)
        v = y[L.Y_VEL : L.Y_VEL + 3]
        w = y[L.Y_OMEGA : L.Y_OMEGA + 3]
        acc = self._f[L.Y_VEL : L.Y_VEL + 3] + np.cross(w, v)
        q = y[L.Y_QUAT : L.Y_QUAT + 4] / np.linalg.norm(y[L.Y_QUAT : L.Y_QUAT + 4])
        qw, qx, qy, qz = q
        # gravity along X0 (down) in A's axes: the first row of R(q) (body to inertial)
        g_vec = np.array(
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)]
        )
        g = self._aux[L.A_G] * m.P[L.P_GRAV_ON]
        return acc - g * g_vec

    # ---- one sample -------------------------------------------------------------------------
    def sample(self, t: float, y: np.ndarray, aux: np.ndarray, mode: np.ndarray) -> SensorFrame:
        """The sensors at sim time t (s) of the state y, loads aux and hinge modes."""
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        z = self.rng.standard_normal(N_DRAWS)
        self.accel_bias = self.accel_bias + self.accel_walk * math.sqrt(dt) * z[6:9]
        self.gyro_bias = self.gyro_bias + self.gyro_walk * math.sqrt(dt) * z[9:12]
        sf = self.specific_force(y, mode) + self.accel_bias + self.accel_sigma * z[0:3]
        om = y[L.Y_OMEGA : L.Y_OMEGA + 3] + self.gyro_bias + self.gyro_sigma * z[3:6]
        sf = np.clip(sf, -self.accel_max, self.accel_max)
        om = np.clip(om, -self.gyro_max, self.gyro_max)
        theta = y[L.Y_THETA_B : L.Y_THETA_B + 2]
        enc = np.round((theta + self.enc_noise * z[12:14]) / self.enc_res) * self.enc_res
        latch = theta >= self.latch_from
        _, p_static, _ = atmosphere(float(aux[L.A_HEIGHT]), self.model.P)
        q_dyn = 0.5 * aux[L.A_RHO] * aux[L.A_AIRSPEED] ** 2
        ps = (
            p_static + self.cfg.pressure.static_noise_Pa * z[14],
            q_dyn + self.cfg.pressure.dynamic_noise_Pa * z[15],
        )
        ch = {
            "imu": (*sf.tolist(), *om.tolist()),
            "encoder_right": (float(enc[0]),),
            "encoder_left": (float(enc[1]),),
            "latch_right": (bool(latch[0]),),
            "latch_left": (bool(latch[1]),),
            "pressure": (float(ps[0]), float(ps[1])),
        }
        valid = dict.fromkeys(ch, True)
        self._apply_fault(t, ch, valid)
        imu = ch["imu"]
        return SensorFrame(
            t=float(t),
            imu_specific_force=imu[:3],
            imu_angular_rate=imu[3:],
            imu_valid=valid["imu"],
            encoder_angle=(ch["encoder_right"][0], ch["encoder_left"][0]),
            encoder_valid=(valid["encoder_right"], valid["encoder_left"]),
            latch_closed=(ch["latch_right"][0], ch["latch_left"][0]),
            latch_valid=(valid["latch_right"], valid["latch_left"]),
            static_pressure_Pa=ch["pressure"][0],
            dynamic_pressure_Pa=ch["pressure"][1],
            pressure_valid=valid["pressure"],
        )

    def _apply_fault(self, t: float, ch: dict, valid: dict) -> None:
        f = self.fault
        if f.kind == "none":
            return
        c = f.channel
        if not f.t_start_s <= t < f.t_end_s:
            self._last[c] = ch[c]
            return
        if f.kind == "dropout":
            valid[c] = False
            ch[c] = tuple(False if isinstance(v, bool) else math.nan for v in ch[c])
        elif f.kind == "stuck":
            ch[c] = self._held.setdefault(c, self._last.get(c, ch[c]))
        else:  # bias_step
            ch[c] = tuple(v + f.bias for v in ch[c])
