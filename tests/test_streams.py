"""The serialized every-sample messages the simulator node publishes (sim_core.interface.streams)
are byte for byte the offline writer's messages (sim_core.interface.messages through the generic
CDR encoder) and read by rclpy as the messages it would fill, over whole runs, through every sensor
channel's dropout; and cdr.FixedLayout keeps the bytes of the generic encoder for any values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import require

from sim_core.config import SENSOR_CHANNELS, load_config
from sim_core.interface import contract as C
from sim_core.interface import messages as M
from sim_core.interface.cdr import FixedLayout, encoder
from sim_core.interface.streams import StreamEncoder, joint_state, odometry_pose
from sim_core.sampling import sample
from sim_core.simulation import simulate

STREAMS = StreamEncoder()


def run(channel: str | None):
    over = {"flight_software.sequencer": "closed_loop", "output.dt_s": 0.005}
    if channel is not None:  # the channel lost over the deployment's busiest second
        over.update({"faults.sensor.kind": "dropout", "faults.sensor.channel": channel,
                     "faults.sensor.t_start_s": 0.2, "faults.sensor.t_end_s": 1.2})  # fmt: skip
    return simulate(load_config(None, over), record_sensors=True)


def samples(result):
    """(t, Sample) at every output sample of a run, as the simulator node forms them."""
    t, y, aux = result.resample(result.config.output.dt_s)
    bs = np.empty((3, 13))
    lf = result.config.evaluation.load_factor
    return [(float(t[k]), sample(result.model.P, y[k], aux[k], bs, lf)) for k in range(len(t))]


def test_the_truth_loads_and_clock_are_the_offline_writer_s_bytes():
    r = run(None)
    odom, joints = encoder("nav_msgs/msg/Odometry"), encoder("sensor_msgs/msg/JointState")
    got = samples(r)
    assert len(got) > 500
    for t, s in got:
        assert STREAMS.clock_message(t) == encoder("rosgraph_msgs/msg/Clock")({"clock": M.stamp(t)})
        for i in range(len(C.BODY_FRAMES)):
            assert STREAMS.odometry(s, i, t) == odom(M.odometry(s, i, t)), (t, i)
        assert STREAMS.hinges(s, t) == joints(M.hinges(s, t)), t
        assert STREAMS.loads(s, t) == joints(M.loads(s, t)), t


@pytest.mark.parametrize("channel", [None, *SENSOR_CHANNELS])
def test_the_sensor_topics_are_the_offline_writer_s_bytes(channel):
    frames = run(channel).flight.frames
    invalid = 0
    for f in frames:
        want = [(topic, encoder(C.TOPIC_TYPES[topic])(d)) for topic, d in M.sensor_messages(f)]
        assert STREAMS.sensor_messages(f) == want, f.t
        invalid += (
            len(want) < len(C.SENSOR_TOPICS)
            or any(math.isnan(v) for v in (*f.encoder_angle, f.static_pressure_Pa))
            or not f.imu_valid
        )
    assert (invalid > 100) == (channel is not None)  # the fault's second is covered


def test_rclpy_serializes_the_same_messages_to_the_same_bytes():
    require("rclpy")
    from marsdeploy_ros.common import SENSOR_TYPES, fill
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    r = run("imu")
    t, s = samples(r)[300]
    pairs = [
        (Clock, {"clock": M.stamp(t)}, STREAMS.clock_message(t)),
        (Odometry, M.odometry(s, 1, t), STREAMS.odometry(s, 1, t)),
        (JointState, M.hinges(s, t), STREAMS.hinges(s, t)),
        (JointState, M.loads(s, t), STREAMS.loads(s, t)),
    ]
    for f in (r.flight.frames[0], r.flight.frames[100]):  # before and inside the dropout
        sent = dict(STREAMS.sensor_messages(f))
        pairs += [(SENSOR_TYPES[k], d, sent[k]) for k, d in M.sensor_messages(f)]
    for cls, d, data in pairs:
        # rclpy leaves its alignment padding unwritten: the messages compare, not its bytes
        # (repr: a NaN of a dropout reads as itself)
        assert repr(deserialize_message(data, cls)) == repr(fill(cls(), d)), cls
        back = deserialize_message(serialize_message(fill(cls(), d)), cls)
        assert repr(back) == repr(deserialize_message(data, cls))


def test_a_fixed_layout_writes_what_the_encoder_writes():
    """Fields of every alignment (a bool before doubles, strings of each length mod 4, a
    sequence of messages) land where the generic encoder puts them, for random values."""
    rng = np.random.default_rng(7)
    kinds = "sensor_msgs/msg/JointState"
    for names in (["a"], ["ab", "abc"], ["abcd", "e", "fg"]):
        n = len(names)
        lay = FixedLayout(kinds, {"header": {"frame_id": "x" * n}, "name": names,
                                  "position": [0.0] * n, "effort": [0.0] * n},
                          ["header.stamp", "position", "effort"])  # fmt: skip
        for _ in range(20):
            p, e = rng.normal(size=n).tolist(), rng.normal(size=n).tolist()
            st = (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9)))
            d = {"header": {"stamp": dict(zip(("sec", "nanosec"), st, strict=True)), "frame_id": "x" * n},
                 "name": names, "position": p, "effort": e}  # fmt: skip
            assert lay.pack(st, p, e) == encoder(kinds)(d)
    markers = "visualization_msgs/msg/MarkerArray"
    template = {"markers": [{"ns": "ab", "text": "c"}, {"ns": "abc"}]}
    lay = FixedLayout(markers, template, ["markers.1.pose.position", "markers.0.frame_locked"])
    d = {"markers": [{"ns": "ab", "text": "c", "frame_locked": True},
                     {"ns": "abc", "pose": {"position": {"x": 1.5, "y": -2.0, "z": 3.0}}}]}  # fmt: skip
    assert lay.pack((1.5, -2.0, 3.0), (True,)) == encoder(markers)(d)
    with pytest.raises(KeyError, match=r"no numeric field 'markers\.2'"):
        FixedLayout(markers, template, ["markers.2"])


def test_the_recorder_s_transforms_come_from_the_odometry_bytes():
    """The recorder reads each odometry's pose from its bytes and writes the sample's /tf in
    place: the pose as sent, and the bytes of messages.tf_bodies stamped at the log time."""
    t_ns = 1_700_000_000_123_456_789
    log_stamp = {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}
    for t, s in samples(run(None))[::40]:
        poses = []
        for i, b in enumerate(C.BODY_FRAMES):
            st, parent, child, p, q = odometry_pose(STREAMS.odometry(s, i, t))
            assert (st, parent, child) == (M.stamp_pair(t), C.FRAME_INERTIAL, b)
            assert (p, q) == (s.position[i], s.orientation[i])
            poses.append((parent, child, p, q))
        want = M.tf_bodies(s, 0.0)
        for tr in want["transforms"]:
            tr["header"]["stamp"] = log_stamp
        assert STREAMS.tf_message(poses, t_ns) == encoder(C.TOPIC_TYPES[C.TF])(want)
    with pytest.raises(ValueError, match="not little-endian CDR"):
        odometry_pose(b"\x00\x00" + STREAMS.odometry(s, 0, t)[2:])


def test_the_monitor_reads_the_loads_from_their_bytes():
    for t, s in samples(run(None))[::25]:
        data = STREAMS.loads(s, t)
        assert joint_state(data) == (M.stamp_pair(t), list(C.LOAD_NAMES), list(s.loads))
    names = ["a", "bcde", "fg"]  # strings of each length mod 4, a frame id, no positions
    d = {"header": {"frame_id": "xyz"}, "name": names, "velocity": [1.0]}
    assert joint_state(encoder("sensor_msgs/msg/JointState")(d)) == ((0, 0), names, [])
    with pytest.raises(ValueError, match="cut short"):
        joint_state(data[:-12])  # the last position (velocity and effort: two empty counts)


def test_a_layout_field_must_be_one_run_of_numbers():
    """A field with a string or a sequence length inside (a whole transform: its frame ids
    between its stamp and its pose) would be overwritten with zeros: refused."""
    tf = "tf2_msgs/msg/TFMessage"
    template = {"transforms": [M.transform("a", "b", 0.0, (0, 0, 0), (1, 0, 0, 0))]}
    with pytest.raises(ValueError, match=r"'transforms\.0' is not one run of numbers"):
        FixedLayout(tf, template, ["transforms.0"])
    FixedLayout(tf, template, ["transforms.0.transform"])  # translation, rotation: one run


def test_cut_short_messages_are_value_errors():
    t, s = samples(run(None))[0]
    data = STREAMS.odometry(s, 0, t)
    for n in (10, 30, 60):  # inside the stamp, the frame ids, the pose
        with pytest.raises(ValueError, match="cut short"):
            odometry_pose(data[:n])
