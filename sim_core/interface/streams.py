"""The CDR bytes of the graph's every-sample messages: /clock, the truth odometry and hinges, the
loads and the sensor topics, as the simulator node publishes them (rclpy's publish of serialized
bytes).

Each is a :class:`~sim_core.interface.cdr.FixedLayout` of its topic, made once: the strings
(frame ids, joint names) and sequence lengths are the contract's and never change, so only the
numbers are rewritten per sample. The bytes are those :func:`~sim_core.interface.cdr.encoder`
gives for the dicts of :mod:`sim_core.interface.messages` (the offline writer's messages), and
rclpy reads them as the messages it would fill from those dicts (tests/test_streams.py), at a
few microseconds a message instead of the tens that filling and converting an rclpy message
costs.
"""

from __future__ import annotations

import struct

from . import contract as C
from . import messages as M
from .cdr import FixedLayout
from .sensors import SensorFrame

STAMP = "header.stamp"
COV9 = [0.0] * 9  # a 3 x 3 covariance: its shape in the templates (the numbers are packed)


def _xyzw(q) -> tuple[float, float, float, float]:
    """A quaternion (w, x, y, z) in geometry_msgs/Quaternion's field order (x, y, z, w)."""
    return (q[1], q[2], q[3], q[0])


class StreamEncoder:
    """The every-sample messages of one run, serialized (fields and frames as in
    :mod:`sim_core.interface.messages`)."""

    def __init__(self) -> None:
        joint = "sensor_msgs/msg/JointState"
        n_h, n_l = len(C.HINGE_NAMES), len(C.LOAD_NAMES)
        self.clock = FixedLayout("rosgraph_msgs/msg/Clock", {}, ["clock"])
        self.odom = [
            FixedLayout(
                "nav_msgs/msg/Odometry",
                {"header": M.header(0.0, C.FRAME_INERTIAL), "child_frame_id": b},
                [
                    STAMP,
                    "pose.pose.position",
                    "pose.pose.orientation",
                    "twist.twist.linear",
                    "twist.twist.angular",
                ],
            )
            for b in C.BODY_FRAMES
        ]
        self.hinge_truth = FixedLayout(
            joint,
            {
                "name": list(C.HINGE_NAMES),
                **{k: [0.0] * n_h for k in ("position", "velocity", "effort")},
            },
            [STAMP, "position", "velocity", "effort"],
        )
        self.load_values = FixedLayout(
            joint, {"name": list(C.LOAD_NAMES), "position": [0.0] * n_l}, [STAMP, "position"]
        )
        self.imu = FixedLayout(
            "sensor_msgs/msg/Imu",
            {
                "header": M.header(0.0, C.FRAME_BASE_LINK),
                "orientation": {"w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,  # no orientation estimate
                "angular_velocity_covariance": COV9,
                "linear_acceleration_covariance": COV9,
            },
            [
                STAMP,
                "angular_velocity",
                "angular_velocity_covariance",
                "linear_acceleration",
                "linear_acceleration_covariance",
            ],
        )
        self.encoders = FixedLayout(
            joint, {"name": list(C.HINGE_NAMES), "position": [0.0] * n_h}, [STAMP, "position"]
        )
        self.latch = FixedLayout("std_msgs/msg/Bool", {}, ["data"])
        self.pressure = FixedLayout(
            "sensor_msgs/msg/FluidPressure",
            {"header": M.header(0.0, C.FRAME_BASE_LINK)},
            [STAMP, "fluid_pressure"],
        )
        self._tf: dict[tuple, FixedLayout] = {}  # (parent, child) of each transform -> layout

    def clock_message(self, t: float) -> bytes:
        """rosgraph_msgs/Clock of sim time ``t`` (s)."""
        return self.clock.pack(M.stamp_pair(t))

    def odometry(self, s: M.Sample, i: int, t: float) -> bytes:
        """nav_msgs/Odometry of body ``i`` (:func:`messages.odometry`)."""
        return self.odom[i].pack(
            M.stamp_pair(t), s.position[i], _xyzw(s.orientation[i]), s.linear[i], s.angular[i]
        )

    def hinges(self, s: M.Sample, t: float) -> bytes:
        """sensor_msgs/JointState of the hinge truth (:func:`messages.hinges`)."""
        return self.hinge_truth.pack(
            M.stamp_pair(t), s.hinge_position, s.hinge_velocity, s.hinge_effort
        )

    def loads(self, s: M.Sample, t: float) -> bytes:
        """sensor_msgs/JointState of the named loads (:func:`messages.loads`)."""
        return self.load_values.pack(M.stamp_pair(t), s.loads)

    def sensor_messages(self, f: SensorFrame) -> list[tuple[str, bytes]]:
        """(topic, bytes) of every sensor topic a frame fills, in the order and with the
        contents of :func:`messages.sensor_messages` (variances 0, as there)."""
        st = M.stamp_pair(f.t)
        cov = M.cov(0.0, f.imu_valid)
        out = [
            (
                C.IMU,
                self.imu.pack(st, M.flu(f.imu_angular_rate), cov, M.flu(f.imu_specific_force), cov),
            ),
            (C.ENCODERS, self.encoders.pack(st, M.encoder_angles(f))),
        ]
        out += [
            (C.LATCH[w], self.latch.pack((bool(f.latch_closed[j]),)))
            for j, w in enumerate(C.WINGS)
            if f.latch_valid[j]
        ]
        out += [
            (topic, self.pressure.pack(st, (M.pressure_Pa(f, which),)))
            for topic, which in ((C.PRESSURE_STATIC, "static"), (C.PRESSURE_DYNAMIC, "dynamic"))
        ]
        return out

    def tf_message(self, poses: list[tuple[str, str, tuple, tuple]], t_ns: int) -> bytes:
        """tf2_msgs/TFMessage of ``poses`` (parent, child, translation m, rotation (w, x, y, z)),
        every transform stamped ``t_ns`` (ns): :func:`messages.transform` of each."""
        frames = tuple((parent, child) for parent, child, _, _ in poses)
        layout = self._tf.get(frames)
        if layout is None:
            template = {
                "transforms": [M.transform(p, c, 0.0, (0, 0, 0), (1, 0, 0, 0)) for p, c in frames]
            }
            fields = [
                f"transforms.{k}.{f}"
                for k in range(len(frames))
                for f in (STAMP, "transform.translation", "transform.rotation")
            ]
            layout = self._tf[frames] = FixedLayout("tf2_msgs/msg/TFMessage", template, fields)
        st = divmod(t_ns, 1_000_000_000)
        values = []
        for _, _, translation, rotation in poses:
            values += [st, translation, _xyzw(rotation)]
        return layout.pack(*values)


def _header(data: bytes) -> tuple[int, int, str, int]:
    """(sec, nanosec, frame_id, offset after them) of a serialized message that starts with a
    std_msgs/Header (offsets count from the end of the 4-byte encapsulation header);
    ValueError unless it is little-endian CDR."""
    if data[:2] != b"\x00\x01":
        raise ValueError(f"not little-endian CDR: encapsulation {data[:2].hex()}")
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    return sec, nanosec, data[16 : 15 + n].decode(), 12 + n


def _string(data: bytes, pos: int) -> tuple[str, int]:
    """The string at ``pos`` (aligned to 4 first) and the offset after it."""
    pos += -pos % 4
    (m,) = _U32.unpack_from(data, 4 + pos)
    return data[8 + pos : 7 + pos + m].decode(), pos + 4 + m


def odometry_pose(data: bytes) -> tuple[tuple[int, int], str, str, tuple, tuple]:
    """(stamp (sec, nanosec), frame_id, child_frame_id, position, orientation (w, x, y, z)) of a
    serialized nav_msgs/Odometry (CDR, little endian: what rmw_fastrtps writes here), read at
    the offsets its two strings give. ValueError for another encapsulation or a message cut
    short."""
    try:
        sec, nanosec, frame, pos = _header(data)
        child, pos = _string(data, pos)
        pos += -pos % 8
        px, py, pz, ox, oy, oz, ow = _POSE.unpack_from(data, 4 + pos)
    except struct.error as exc:
        raise ValueError(f"an Odometry cut short: {exc}") from None
    return (sec, nanosec), frame, child, (px, py, pz), (ow, ox, oy, oz)


_HEAD = struct.Struct("<iII")  # stamp, then the frame_id's length
_U32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")  # position x y z, orientation x y z w


def joint_state(data: bytes) -> tuple[tuple[int, int], list[str], list[float]]:
    """(stamp (sec, nanosec), names, positions) of a serialized sensor_msgs/JointState (CDR,
    little endian), read without deserializing (the monitor's every-sample loads); ValueError
    for another encapsulation or a message cut short."""
    try:
        sec, nanosec, _, pos = _header(data)
        pos += -pos % 4
        (count,) = _U32.unpack_from(data, 4 + pos)
        pos += 4
        names = []
        for _ in range(count):
            name, pos = _string(data, pos)
            names.append(name)
        pos += -pos % 4
        (k,) = _U32.unpack_from(data, 4 + pos)
        pos += 4
        pos += -pos % 8
        positions = list(struct.unpack_from(f"<{k}d", data, 4 + pos))
    except struct.error as exc:
        raise ValueError(f"a JointState cut short: {exc}") from None
    return (sec, nanosec), names, positions
