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

from . import fpmath
from . import layout as L
from .config import FAULT_CONDITION_SIGNALS, Config
from .dynamics import WORK_SIZE, rhs
from .environment import atmosphere
from .interface.sensors import SensorFrame
from .model import Model, build_model

G_UNIT = 9.80665  # m/s^2: the "g" of accelerometer specifications (mg, ug, ranges)
N_DRAWS = 16  # normals per sample: accel 3, gyro 3, accel walk 3, gyro walk 3, encoders 2, p 2


FAULT_STREAM = 2  # the stream of a fault's own draws (0: sensors, 1: actuators)
# s added to a sample's time before it is compared with a fault's window: the offline loop
# (k / rate) and the graph (its own sums) give a sample time that may differ in the last bits,
# and a window's edge computed as event + delay + duration lands on a sample time; far below
# a sample period (5 ms), far above the rounding (1e-16 s)
EDGE_S = 1e-9


def sensor_rng(seed: int, stream: int) -> np.random.Generator:
    """The Generator of one stream (0: sensors, 1: actuators, 2: faults) of a seed."""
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
        b0 = fpmath.standard_normal(self.rng, 6)
        self.accel_bias = b0[:3] * imu.accel_bias_mg * 1e-3 * G_UNIT
        self.gyro_bias = b0[3:] * math.radians(imu.gyro_bias_dps)
        self.enc_res = math.radians(s.encoder.resolution_deg)
        self.enc_noise = math.radians(s.encoder.noise_deg)
        self.latch_from = math.pi - math.radians(s.latch_switch.travel_deg)
        self._t_prev: float | None = None
        self.fault_rng = sensor_rng(self.seed, FAULT_STREAM)  # kind intermittent's draws
        self.event_times: dict[str, float] = {}  # "release_command.left" -> first sim time, s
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
        v0, v1, v2 = y[L.Y_VEL : L.Y_VEL + 3].tolist()
        w0, w1, w2 = y[L.Y_OMEGA : L.Y_OMEGA + 3].tolist()
        # omega x v written out: np.cross's products and differences, in its order (the same
        # bits), without its axis handling (most of a sample's cost)
        w_x_v = np.array((w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0))
        acc = self._f[L.Y_VEL : L.Y_VEL + 3] + w_x_v
        qw, qx, qy, qz = y[L.Y_QUAT : L.Y_QUAT + 4].tolist()
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / qn, qx / qn, qy / qn, qz / qn
        # gravity along X0 (down) in A's axes: the first row of R(q) (body to inertial)
        g_vec = np.array(
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)]
        )
        g = self._aux[L.A_G] * m.P[L.P_GRAV_ON]
        return acc - g * g_vec

    # ---- what a conditional fault waits for ------------------------------------------------
    def note_command(self, wing: str, t: float) -> None:
        """The flight software commanded ``wing``'s release for sim time t (s): both flight
        loops tell the sensors, as the actuator is told (an event trigger of a fault)."""
        self.event_times.setdefault(f"release_command.{wing}", float(t))

    def note_events(self, events) -> None:
        """The run's events so far (``DeploymentRun.events``: releases, locks), each at its own
        time, however late the loop looks at them."""
        for e in events:
            if e.kind in ("release", "lock") and e.wing is not None:
                self.event_times.setdefault(f"{e.kind}.{e.wing}", float(e.t))

    def fault_active(self, t: float, y: np.ndarray) -> bool:
        """Whether the configured fault acts on the sample at sim time t (s) of state y."""
        f = self.fault
        t = t + EDGE_S  # a sample on a window's edge falls inside it however t was computed
        if f.trigger == "time":
            return f.t_start_s <= t < f.t_end_s
        if f.trigger == "condition":
            axis = FAULT_CONDITION_SIGNALS.index(f.condition_signal)
            rate = abs(float(y[L.Y_OMEGA + axis]))
            return rate > math.radians(f.condition_above_dps)
        t_ev = self.event_times.get(f.trigger)
        return t_ev is not None and t_ev + f.delay_s <= t < t_ev + f.delay_s + f.duration_s

    # ---- one sample -------------------------------------------------------------------------
    def sample(
        self, t: float, y: np.ndarray, aux: np.ndarray, mode: np.ndarray, events=()
    ) -> SensorFrame:
        """The sensors at sim time t (s) of the state y, loads aux and hinge modes; ``events``:
        the run's events so far (for a fault that starts on one)."""
        self.note_events(events)
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        z = fpmath.standard_normal(self.rng, N_DRAWS)
        self.accel_bias = self.accel_bias + self.accel_walk * math.sqrt(dt) * z[6:9]
        self.gyro_bias = self.gyro_bias + self.gyro_walk * math.sqrt(dt) * z[9:12]
        sf = self.specific_force(y, mode) + self.accel_bias + self.accel_sigma * z[0:3]
        om = y[L.Y_OMEGA : L.Y_OMEGA + 3] + self.gyro_bias + self.gyro_sigma * z[3:6]
        # np.clip's values (a NaN stays NaN) without its wrappers
        sf = np.minimum(np.maximum(sf, -self.accel_max), self.accel_max)
        om = np.minimum(np.maximum(om, -self.gyro_max), self.gyro_max)
        theta = y[L.Y_THETA_B : L.Y_THETA_B + 2]
        enc = np.round((theta + self.enc_noise * z[12:14]) / self.enc_res) * self.enc_res
        latch = theta >= self.latch_from
        _, p_static, _ = atmosphere(float(aux[L.A_HEIGHT]), self.model.P)
        q_dyn = 0.5 * aux[L.A_RHO] * aux[L.A_AIRSPEED] * aux[L.A_AIRSPEED]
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
        self._apply_fault(t, y, ch, valid)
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

    def _apply_fault(self, t: float, y: np.ndarray, ch: dict, valid: dict) -> None:
        f = self.fault
        if f.kind == "none":
            return
        c = f.channel
        # one draw per sample whatever the fault does, so the intermittent dropouts depend on
        # the seed and the sample's index alone
        drop = self.fault_rng.random() < f.probability if f.kind == "intermittent" else False
        if not self.fault_active(t, y):
            self._last[c] = ch[c]
            self._held.pop(c, None)  # a fault that comes back holds the value before it again
            return
        if f.kind == "dropout" or (f.kind == "intermittent" and drop):
            valid[c] = False
            ch[c] = tuple(False if isinstance(v, bool) else math.nan for v in ch[c])
        elif f.kind == "stuck":
            ch[c] = self._held.setdefault(c, self._last.get(c, ch[c]))
        elif f.kind == "bias_step":
            ch[c] = tuple(v + f.bias for v in ch[c])
        elif f.kind == "saturate":  # the imu: its gyro axes (the last three) clipped
            lim = math.radians(f.limit_dps)
            ch[c] = (*ch[c][:3], *(min(max(v, -lim), lim) for v in ch[c][3:]))
