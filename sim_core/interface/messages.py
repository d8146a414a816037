"""One published instant as plain data, and the ROS 2 message contents built from it.

:class:`Sample` is what the simulator node and the offline MCAP writer publish for one state
(:func:`sim_core.sampling.sample` fills it from the simulation's arrays); the functions below give
the message contents as dicts in the layout of their ROS 2 types, for the CDR encoder
(:mod:`.cdr`). The rclpy nodes fill their messages from the same :class:`Sample`, so a recording
made offline and one made through the graph carry the same numbers. Frames: positions in the
inertial frame ``contract.FRAME_INERTIAL`` (X0 down, Y0 east, Z0 south), velocities in each
body's frame (REP 103 twist convention), quaternions (w, x, y, z) body to inertial. The aircraft's shape (:class:`PlateBox`, :class:`HingeLine`, filled by
:mod:`sim_core.geometry`) is a ``visualization_msgs/MarkerArray`` in the body frames, placed by
the transforms of :func:`tf_bodies` and :func:`tf_static` (frame tree in ``contract``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import contract as C
from .sensors import SensorFrame


@dataclass
class Sample:
    """One published instant: per body (A, B, C) position (m, inertial), quaternion (w, x, y, z,
    body to inertial), linear and angular velocity in the body frame (m/s, rad/s); hinge angles
    (rad), rates (rad/s) and moments (N m); the named loads of ``contract.LOAD_NAMES``."""

    position: list[tuple[float, float, float]]
    orientation: list[tuple[float, float, float, float]]
    linear: list[tuple[float, float, float]]
    angular: list[tuple[float, float, float]]
    hinge_position: list[float]
    hinge_velocity: list[float]
    hinge_effort: list[float]
    loads: list[float]


@dataclass(frozen=True)
class PlateBox:
    """One flat plate drawn as a box in its body's frame (``body`` = "A", "B" or "C"): centre
    (m, relative to the body's CG, body axes FRD), size (chord, span, thickness; m, along the
    plate's chordwise, spanwise and normal axes), orientation (w, x, y, z): plate axes to body
    axes."""

    name: str
    body: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class HingeLine:
    """A hinge axis in A's frame: a point on it (m, relative to A's CG) and its unit direction."""

    point: tuple[float, float, float]
    axis: tuple[float, float, float]


def rotate_to_body(q, v) -> tuple[float, float, float]:
    """R(q)^T v for a body-to-inertial unit quaternion q = (w, x, y, z) (plain floats)."""
    w, x, y, z = q
    a, b, c = v
    return (
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c,
        2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c,
        2 * (x * z + w * y) * a + 2 * (y * z - w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3), body to inertial, of unit quaternions q (N, 4) = (w, x, y, z)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
    )
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = (
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
    )
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = (
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )
    return R


def stamp_pair(t: float) -> tuple[int, int]:
    """(sec, nanosec) of a sim time t (s): the whole nanosecond nearest it."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def seconds_of(sec: int, nanosec: int) -> float:
    """The sim time (s) of a stamp: the double nearest it, so a whole-nanosecond time such as
    every k / rate_hz sample time comes back exactly (sec + nanosec * 1e-9 may miss it by an
    ulp: 0.3 s would read 0.30000000000000004)."""
    return (sec * 1_000_000_000 + nanosec) / 1e9


def stamped_time(t: float) -> float:
    """The sim time (s) a stamp of ``t`` carries: ``t`` to the whole nanosecond. A release
    command's time goes on the wire as a stamp; the offline loop takes it the same way
    (sequencers.check_command), so both run the same release instant to the last bit."""
    return seconds_of(*stamp_pair(t))


def stamp(t: float) -> dict:
    """builtin_interfaces/Time of a sim time t (s)."""
    sec, nanosec = stamp_pair(t)
    return {"sec": sec, "nanosec": nanosec}


def header(t: float, frame: str = "") -> dict:
    """std_msgs/Header at sim time t (s)."""
    return {"stamp": stamp(t), "frame_id": frame}


def scenario_frame(frame_id: str, index: int | None) -> str:
    """The frame_id of a heartbeat or release command in a suite: its content, then
    ``contract.SCENARIO_MARK`` and the index of the scenario it answers (None: a single run,
    unmarked)."""
    return frame_id if index is None else f"{frame_id}{C.SCENARIO_MARK}{index}"


def split_scenario_frame(frame_id: str) -> tuple[str, int | None]:
    """(content, scenario index or None) of a heartbeat's or release command's frame_id; a mark
    that is not an index gives index -1 (belongs to no scenario)."""
    body, mark, index = frame_id.rpartition(C.SCENARIO_MARK)
    if not mark:
        return frame_id, None
    return body, int(index) if index.isdigit() else -1


def odometry(s: Sample, i: int, t: float) -> dict:
    """nav_msgs/Odometry of body ``i`` (0 = A, 1 = B, 2 = C)."""
    p, o, v, w = s.position[i], s.orientation[i], s.linear[i], s.angular[i]
    return {
        "header": header(t, C.FRAME_INERTIAL),
        "child_frame_id": C.BODY_FRAMES[i],
        "pose": {
            "pose": {
                "position": dict(zip("xyz", p, strict=True)),
                "orientation": dict(zip("wxyz", o, strict=True)),
            },
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {
                "linear": dict(zip("xyz", v, strict=True)),
                "angular": dict(zip("xyz", w, strict=True)),
            },
            "covariance": [0.0] * 36,
        },
    }


def hinges(s: Sample, t: float) -> dict:
    """sensor_msgs/JointState of the hinges (truth): angle rad, rate rad/s, moment N m."""
    return {
        "header": header(t),
        "name": list(C.HINGE_NAMES),
        "position": s.hinge_position,
        "velocity": s.hinge_velocity,
        "effort": s.hinge_effort,
    }


def loads(s: Sample, t: float) -> dict:
    """sensor_msgs/JointState of the named loads (``contract.LOAD_NAMES`` -> position)."""
    return {"header": header(t), "name": list(C.LOAD_NAMES), "position": s.loads}


# ---- sensor messages (contract.SENSOR_TOPICS) from a SensorFrame ------------------------------------
def flu(v_frd) -> tuple[float, float, float]:
    """A vector in body A's axes (FRD) in base_link's (FLU)."""
    x, y, z = (float(c) * s for c, s in zip(v_frd, C.FRD_TO_FLU, strict=True))
    return (x, y, z)


def _flu_vector(v_frd) -> dict:
    """A vector in body A's axes (FRD) as a geometry_msgs/Vector3 in base_link (FLU)."""
    return dict(zip("xyz", flu(v_frd), strict=True))


def _frd_vector(v_flu: dict) -> tuple[float, float, float]:
    """The inverse of _flu_vector: a Vector3 in base_link back in A's axes."""
    x, y, z = (float(v_flu[k]) * s for k, s in zip("xyz", C.FRD_TO_FLU, strict=True))
    return (x, y, z)


def cov(variance: float, valid: bool) -> list[float]:
    """A diagonal 3x3 covariance; element 0 = -1 when there is no data (sensor_msgs' rule)."""
    if not valid:
        return [-1.0] + [0.0] * 8
    return [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance]


def imu(f: SensorFrame, accel_variance: float = 0.0, gyro_variance: float = 0.0) -> dict:
    """sensor_msgs/Imu in base_link (FLU, REP 103): specific force and angular rate; no
    orientation. The frame's vectors are in A's axes (FRD): converted here."""
    return {
        "header": header(f.t, C.FRAME_BASE_LINK),
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        "orientation_covariance": [-1.0] + [0.0] * 8,
        "angular_velocity": _flu_vector(f.imu_angular_rate),
        "angular_velocity_covariance": cov(gyro_variance, f.imu_valid),
        "linear_acceleration": _flu_vector(f.imu_specific_force),
        "linear_acceleration_covariance": cov(accel_variance, f.imu_valid),
    }


def encoders(f: SensorFrame) -> dict:
    """sensor_msgs/JointState of the hinge encoders: position only, rad (NaN when invalid)."""
    return {"header": header(f.t), "name": list(C.HINGE_NAMES), "position": encoder_angles(f)}


def encoder_angles(f: SensorFrame) -> list[float]:
    """The encoders' hinge angles, rad (right, left; NaN when invalid)."""
    return [
        a if ok else float("nan") for a, ok in zip(f.encoder_angle, f.encoder_valid, strict=True)
    ]


def latch(f: SensorFrame, wing: str) -> dict | None:
    """std_msgs/Bool of a wing's latch switch, or None when it gives no data."""
    j = C.WINGS.index(wing)
    return {"data": bool(f.latch_closed[j])} if f.latch_valid[j] else None


def pressure(f: SensorFrame, which: str, variance: float = 0.0) -> dict:
    """sensor_msgs/FluidPressure, ``which`` "static" or "dynamic", Pa (NaN when invalid)."""
    return {
        "header": header(f.t, C.FRAME_BASE_LINK),
        "fluid_pressure": pressure_Pa(f, which),
        "variance": variance,
    }


def pressure_Pa(f: SensorFrame, which: str) -> float:
    """The static or dynamic pressure of a frame, Pa (NaN when invalid)."""
    p = f.static_pressure_Pa if which == "static" else f.dynamic_pressure_Pa
    return float(p) if f.pressure_valid else float("nan")


def sensor_messages(f: SensorFrame) -> list[tuple[str, dict]]:
    """(topic, message) of every sensor topic a frame fills."""
    out = [(C.IMU, imu(f)), (C.ENCODERS, encoders(f))]
    out += [(C.LATCH[w], m) for w in C.WINGS if (m := latch(f, w)) is not None]
    out += [
        (C.PRESSURE_STATIC, pressure(f, "static")),
        (C.PRESSURE_DYNAMIC, pressure(f, "dynamic")),
    ]
    return out


def frame_from_messages(
    t: float,
    imu_msg: dict | None = None,
    encoders_msg: dict | None = None,
    latch_msgs: dict[str, dict | None] | None = None,
    static_msg: dict | None = None,
    dynamic_msg: dict | None = None,
) -> SensorFrame:
    """The SensorFrame of the sensor messages of one sample time (the inverse of the builders:
    what a sequencer node feeds its Sequencer). A missing message is an invalid channel."""
    f = SensorFrame(t)
    if imu_msg is not None and imu_msg["angular_velocity_covariance"][0] != -1.0:
        f.imu_angular_rate = _frd_vector(imu_msg["angular_velocity"])
        f.imu_specific_force = _frd_vector(imu_msg["linear_acceleration"])
        f.imu_valid = True
    if encoders_msg is not None:
        pos = [float(p) for p in encoders_msg["position"]]
        f.encoder_angle = (pos[0], pos[1])
        f.encoder_valid = (not np.isnan(pos[0]), not np.isnan(pos[1]))
    latch_msgs = latch_msgs or {}
    closed = [bool((latch_msgs.get(w) or {}).get("data", False)) for w in C.WINGS]
    f.latch_closed = (closed[0], closed[1])
    f.latch_valid = tuple(latch_msgs.get(w) is not None for w in C.WINGS)
    if static_msg is not None and dynamic_msg is not None:
        f.static_pressure_Pa = float(static_msg["fluid_pressure"])
        f.dynamic_pressure_Pa = float(dynamic_msg["fluid_pressure"])
        f.pressure_valid = not (np.isnan(f.static_pressure_Pa) or np.isnan(f.dynamic_pressure_Pa))
    return f


# ---- the aircraft's geometry and its transforms (contract.GEOMETRY, TF, TF_STATIC) -------------
# visualization_msgs/Marker constants (Marker.msg): types and the action that adds or modifies
MARKER_CUBE, MARKER_LINE_LIST, MARKER_ADD = 1, 5, 0
# display only (no physics): each body's colour, RGBA in 0..1 (the Rerun viewer draws these too)
BODY_COLOURS = {
    "A": (0.63, 0.63, 0.67, 1.0),  # centre body: grey
    "B": (0.90, 0.47, 0.24, 1.0),  # right wing: orange
    "C": (0.27, 0.55, 0.90, 1.0),  # left wing: blue
}
HINGE_COLOUR = (1.0, 0.86, 0.0, 1.0)  # yellow
HINGE_LINE_WIDTH_M = 0.005  # display only: a thin line at the aircraft's scale (1 m chord)
# display only: the drawn hinge line runs from HINGE_DRAWN_M[0] to HINGE_DRAWN_M[1] along the
# axis direction from its point (the viewer's extent: past the hinge's ends on both sides)
HINGE_DRAWN_M = (-0.3, 0.6)
HINGE_NAMESPACE = "hinges"


def _xyz(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat(q) -> dict:
    """geometry_msgs/Quaternion of (w, x, y, z)."""
    return {"w": float(q[0]), "x": float(q[1]), "y": float(q[2]), "z": float(q[3])}


def _rgba(c) -> dict:
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def geometry_markers(
    plates: list[PlateBox], hinges: list[HingeLine] | None = None, t: float = 0.0
) -> dict:
    """visualization_msgs/MarkerArray of the aircraft: one CUBE per plate in its body's frame
    (header.frame_id = "A", "B" or "C"; pose = the plate's centre and orientation in that frame;
    scale = chord, span, thickness in m), namespace = the body's name, id = the plate's index
    within its body (stable: the model's plate order), colour per body, ``frame_locked`` so a
    display moves it with its frame's transform at every instant, no lifetime (forever); and,
    with ``hinges``, one LINE_LIST of the hinge axes in A's frame (namespace "hinges")."""
    markers = []
    per_body: dict[str, int] = {}
    for p in plates:
        k = per_body.get(p.body, 0)
        per_body[p.body] = k + 1
        markers.append(
            {
                "header": header(t, p.body),
                "ns": p.body,
                "id": k,
                "type": MARKER_CUBE,
                "action": MARKER_ADD,
                "pose": {"position": _xyz(p.center), "orientation": _quat(p.orientation)},
                "scale": _xyz(p.size),
                "color": _rgba(BODY_COLOURS[p.body]),
                "frame_locked": True,
                "text": p.name,
            }
        )
    if hinges:
        points = []
        for h in hinges:
            for s in HINGE_DRAWN_M:
                points.append(_xyz([h.point[i] + s * h.axis[i] for i in range(3)]))
        markers.append(
            {
                "header": header(t, C.BODY_FRAMES[0]),
                "ns": HINGE_NAMESPACE,
                "id": 0,
                "type": MARKER_LINE_LIST,
                "action": MARKER_ADD,
                "pose": {"orientation": _quat((1.0, 0.0, 0.0, 0.0))},
                "scale": {"x": HINGE_LINE_WIDTH_M, "y": 0.0, "z": 0.0},
                "color": _rgba(HINGE_COLOUR),
                "points": points,
                "frame_locked": True,
            }
        )
    return {"markers": markers}


def transform(parent: str, child: str, t: float, translation, rotation) -> dict:
    """geometry_msgs/TransformStamped: the pose of ``child`` in ``parent`` (translation m,
    rotation (w, x, y, z) child axes to parent axes) at sim time t (s)."""
    return {
        "header": header(t, parent),
        "child_frame_id": child,
        "transform": {"translation": _xyz(translation), "rotation": _quat(rotation)},
    }


def tf_bodies(s: Sample, t: float) -> dict:
    """tf2_msgs/TFMessage of one sample: each body frame (A, B, C) in ``contract.FRAME_INERTIAL``,
    the pose its odometry carries (position of the CG, body-to-inertial quaternion)."""
    return {
        "transforms": [
            transform(C.FRAME_INERTIAL, b, t, s.position[i], s.orientation[i])
            for i, b in enumerate(C.BODY_FRAMES)
        ]
    }


def tf_static(t: float = 0.0) -> dict:
    """tf2_msgs/TFMessage of the fixed transforms: ``contract.FRAME_INERTIAL`` in the world frame
    ``contract.FRAME_WORLD`` (Z up) and ``contract.FRAME_BASE_LINK`` (FLU) in A (FRD)."""
    zero = (0.0, 0.0, 0.0)
    return {
        "transforms": [
            transform(C.FRAME_WORLD, C.FRAME_INERTIAL, t, zero, C.INERTIAL_IN_WORLD),
            transform(C.BODY_FRAMES[0], C.FRAME_BASE_LINK, t, zero, C.BASE_LINK_IN_A),
        ]
    }
