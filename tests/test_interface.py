"""The vocabulary's CDR encoder against two independent decoders: rclpy's own deserializer (the
bytes a node would receive) and mcap-ros2-support's reader (what every MCAP tool uses)."""

import math

import numpy as np
import pytest
from conftest import require

from sim_core.interface import contract as C
from sim_core.interface import messages as M
from sim_core.interface.cdr import encoder
from sim_core.interface.names import CONTACT, CONTACT_FAILURE, DIVERGED, LOCK, failure_text
from sim_core.interface.sensors import SensorFrame

SAMPLE = M.Sample(
    position=[(1.0, -2.0, 3.5), (0.1, 0.2, 0.3), (-1e3, 2e-9, 7.0)],
    orientation=[(1.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5), (0.0, 1.0, 0.0, 0.0)],
    linear=[(65.0, 0.0, -1.0), (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)],
    angular=[(0.1, -0.2, 0.3), (0.0, 0.0, 0.0), (9.0, 8.0, 7.0)],
    hinge_position=[0.01, -3.1],
    hinge_velocity=[2.5, -2.5],
    hinge_effort=[12.0, -11.0],
    loads=[float(i) + 0.25 for i in range(len(C.LOAD_NAMES))],
)
T = 1.234567891  # s
FRAME = SensorFrame(
    T,
    imu_specific_force=(0.5, -9.25, 3.125),
    imu_angular_rate=(0.25, -0.125, 4.0),
    imu_valid=True,
    encoder_angle=(0.0, 2.5),
    encoder_valid=(True, True),
    latch_closed=(False, True),
    latch_valid=(True, True),
    static_pressure_Pa=331.5,
    dynamic_pressure_Pa=16.25,
    pressure_valid=True,
)


def messages() -> dict[str, dict]:
    """A message of every type of the contract, with every kind of field filled."""
    return {
        "rosgraph_msgs/msg/Clock": {"clock": M.stamp(T)},
        "nav_msgs/msg/Odometry": M.odometry(SAMPLE, 1, T),
        "sensor_msgs/msg/JointState": M.loads(SAMPLE, T),
        "std_msgs/msg/Header": M.header(T, "right"),
        "std_msgs/msg/String": {"data": '{"kind": "lock", "t": 2.5} \u00e9'},
        "sensor_msgs/msg/Imu": M.imu(FRAME, 0.0625, 0.5),
        "std_msgs/msg/Bool": M.latch(FRAME, "left"),
        "sensor_msgs/msg/FluidPressure": M.pressure(FRAME, "static", 0.25),
        "visualization_msgs/msg/MarkerArray": M.geometry_markers(
            [
                M.PlateBox(
                    "centre_wing", "A", (0.1, 0.0, -0.2), (0.5, 0.8, 0.05), (0.5, 0.5, 0.5, 0.5)
                )
            ],
            [M.HingeLine((0.0, 0.4, 0.05), (-1.0, 0.0, 0.0))],
            T,
        ),
        C.TF_TYPE: M.tf_bodies(SAMPLE, T),
        "diagnostic_msgs/msg/DiagnosticArray": {
            "header": M.header(T),
            "status": [
                {
                    "level": b"\x02",
                    "name": "monitor: hinge_moment",
                    "message": "violated",
                    "hardware_id": "",
                    "values": [{"key": "margin", "value": "-1.5"}],
                },
                {
                    "level": b"\x00",
                    "name": "monitor: load_factor",
                    "message": "ok",
                    "hardware_id": "",
                    "values": [],
                },
            ],
        },
    }


def test_every_contract_type_is_covered():
    assert {ty for _, ty, _ in C.RECORDED_TOPIC_SPECS} == set(messages())


# the types a node publishes (their Python message package is installed with the graph); the
# derived ones (tf2_msgs) are only written into recordings, so only the MCAP reader decodes them
PUBLISHED_TYPES = sorted({ty for _, ty, _ in C.TOPIC_SPECS})


def _same(decoded, expected, path=""):
    """Compare a decoded message (attributes) with the dict it was encoded from."""
    if isinstance(expected, dict):
        for k, v in expected.items():
            _same(getattr(decoded, k), v, f"{path}.{k}")
    elif isinstance(expected, (list, tuple)):
        got = list(decoded)
        assert len(got) == len(expected), path
        for i, (a, b) in enumerate(zip(got, expected, strict=True)):
            _same(a, b, f"{path}[{i}]")
    elif isinstance(expected, bytes):
        assert decoded in (expected, expected[0]), path
    elif isinstance(expected, float):
        if ".color" in path:  # std_msgs/ColorRGBA's fields are float32: exactly its float32
            assert decoded == float(np.float32(expected)), path
        else:
            assert decoded == expected, path
    else:
        assert decoded == expected, path


@pytest.mark.parametrize("type_name", sorted(messages()))
def test_mcap_reader_decodes_what_we_encode(type_name):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from sim_core.interface.ros2msg import full_definition

    schema = Schema(
        id=1, name=type_name, encoding="ros2msg", data=full_definition(type_name).encode()
    )
    decode = DecoderFactory().decoder_for("cdr", schema)
    msg = messages()[type_name]
    _same(decode(encoder(type_name)(msg)), msg)


@pytest.mark.parametrize("type_name", PUBLISHED_TYPES)
def test_rclpy_deserializes_what_we_encode(type_name):
    require("rclpy")
    import importlib

    from rclpy.serialization import deserialize_message

    pkg, _, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    msg = messages()[type_name]
    _same(deserialize_message(encoder(type_name)(msg), cls), msg)


def test_missing_fields_are_ros_defaults():
    """A field left out is its type's zero, as in a default-constructed ROS message."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from sim_core.interface.ros2msg import full_definition

    ty = "sensor_msgs/msg/JointState"
    schema = Schema(id=1, name=ty, encoding="ros2msg", data=full_definition(ty).encode())
    m = DecoderFactory().decoder_for("cdr", schema)(encoder(ty)({"name": ["a"]}))
    assert list(m.name) == ["a"] and list(m.position) == [] and m.header.frame_id == ""
    assert m.header.stamp.sec == 0


def test_failure_texts_of_run_ending_events():
    assert failure_text(CONTACT) == CONTACT_FAILURE
    assert failure_text(DIVERGED, "step collapsed") == "step collapsed"
    assert failure_text(DIVERGED) == "numerical divergence"
    assert failure_text(LOCK) is None


def test_quaternion_and_rotation_agree():
    import numpy as np

    q = np.array([[0.5, 0.5, 0.5, 0.5], [math.cos(0.3), 0.0, math.sin(0.3), 0.0]])
    R = M.quat_to_matrix(q)
    for k in range(2):
        assert np.allclose(R[k] @ R[k].T, np.eye(3), atol=1e-15)
        v = np.array([0.3, -1.0, 2.0])
        assert np.allclose(M.rotate_to_body(q[k], R[k] @ v), v, atol=1e-14)
    # a pitch of 0.6 rad about Y: X goes to (cos, 0, -sin)
    assert np.allclose(R[1] @ [1.0, 0, 0], [math.cos(0.6), 0, -math.sin(0.6)], atol=1e-15)
