"""The client for flight software in its own process (ros2_ws/src/marsdeploy_fsw): its contract
is the simulator's, it needs nothing of marsdeploy, and each /clock gets the samples stamped at its
time whatever the order in which DDS delivers them. The runs through `fsil --sequencer-cmd` are
in tests/test_fsil.py (the example) and tests/test_reliability.py (an encoder trigger, repeated).
"""

from __future__ import annotations

import ast
import random
import subprocess
import sys
from pathlib import Path

import pytest
from marsdeploy_fsw import contract as X  # installed beside the nodes by make (editable)
from marsdeploy_fsw.pairing import ClockPairing, ContractError

from sim_core.interface import contract as C
from sim_core.interface.dds import LOOPBACK_PROFILE

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "ros2_ws" / "src" / "marsdeploy_fsw"


# ---- the contract is the simulator's ------------------------------------------------------------
def test_its_names_are_the_simulators():
    assert X.NODE_NAME == C.EXTERNAL_NODE
    assert X.WINGS == C.WINGS
    assert (X.SCENARIO, X.CLOCK) == C.EXTERNAL_SUBSCRIBES
    assert (X.NODE_CONFIG, *X.RELEASE.values(), X.FSW_HEARTBEAT) == C.EXTERNAL_PUBLISHES
    assert X.RELEASE == C.RELEASE
    assert X.SCENARIO_MARK == C.SCENARIO_MARK


def test_its_sensors_types_and_qos_are_the_simulators():
    topics = {topic for topic, _ in X.SENSORS.values()}
    assert topics | set(X.UNPAIRED_SENSORS) == set(C.EXTERNAL_MAY_SUBSCRIBE)
    assert set(X.UNPAIRED_SENSORS) == set(C.LATCH.values())  # the unstamped ones
    for topic, type_name in X.SENSORS.values():
        assert C.TOPIC_TYPES[topic] == type_name
    assert X.QOS == C.QOS_SPEC
    qos_of = {**C.TOPIC_QOS, **{name: q for name, _, q in C.SUITE_TOPIC_SPECS}}
    for topic, profile in X.TOPIC_QOS.items():
        assert qos_of[topic] == profile, topic


def test_its_loopback_profile_is_the_simulators():
    assert (PKG / "marsdeploy_fsw" / "fastdds_loopback.xml").read_bytes() == (
        LOOPBACK_PROFILE.read_bytes()
    )


ALLOWED = {"rclpy", "builtin_interfaces", "std_msgs", "sensor_msgs", "rosgraph_msgs"}


def test_it_imports_nothing_of_marsdeploy():
    """Every import of the package is the standard library, rclpy or a message package (read
    from its source); and it imports with sim_core and marsdeploy_ros unimportable."""
    for path in (PKG / "marsdeploy_fsw").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names or top in ALLOWED, f"{path.name}: {name}"
    code = (
        "import sys; sys.modules['sim_core'] = None; sys.modules['marsdeploy_ros'] = None\n"
        f"sys.path.insert(0, {str(PKG)!r})\n"
        "import marsdeploy_fsw, marsdeploy_fsw.client\n"
        "from marsdeploy_fsw.client import make_node, qos, message_class\n"
        "assert message_class('sensor_msgs/msg/JointState').__name__ == 'JointState'\n"
        "assert qos('STREAM').depth == 0\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


# ---- each /clock with the samples stamped at its time --------------------------------------------
NS = 5_000_000  # 5 ms sample period in ns
TOPICS = ("/aircraft/encoders", "/aircraft/imu")


def _streams(n: int, stale: dict) -> dict:
    """The messages each stream delivers after a scenario starts: the previous scenario's still
    queued (stale stamps > 0), then this one's from t = 0, each stream in its own order."""
    out = {}
    for s in (None, *TOPICS):
        old = [(k * NS, ("old", s, k)) for k in range(stale[s], stale[s] + 3)] if stale[s] else []
        out[s] = old + [(k * NS, ("new", s, k)) for k in range(n)]
    return out


def _feed(pairing: ClockPairing, streams: dict, order: list) -> list:
    """Deliver the streams' messages in ``order`` (a stream name per message); every clock given
    out, with its samples, in the order they came."""
    pos = {s: 0 for s in streams}
    got = []
    for s in order:
        stamp, msg = streams[s][pos[s]]
        pos[s] += 1
        if s is None:
            pairing.clock(stamp)
        else:
            pairing.sample(s, stamp, msg)
        got += pairing.due()
    return got


CASES = 400  # random scenarios and delivery orders, seeded: the same cases on every run


@pytest.mark.parametrize("seed", range(4))
def test_every_delivery_order_gives_each_clock_its_own_samples(seed):
    """DDS keeps each topic's order and none across topics: in any interleaving, and with any
    stream still delivering the previous scenario's messages, each clock of this scenario comes
    out once, in order, with the samples stamped at its time."""
    rng = random.Random(seed)
    for _ in range(CASES // 4):
        n = rng.randint(1, 12)
        stale = {s: rng.choice([0, rng.randint(1, 40)]) for s in (None, *TOPICS)}
        streams = _streams(n, stale)
        order = [s for s, v in streams.items() for _ in v]
        rng.shuffle(order)  # each stream's own messages still go in their order (_feed)
        p = ClockPairing(TOPICS)
        p.reset()  # the scenario message came before any of these
        got = _feed(p, streams, order)
        assert got == [(k * NS, {s: ("new", s, k) for s in TOPICS}) for k in range(n)], (
            n,
            stale,
            order,
        )


def test_a_clock_waits_for_every_sample_of_its_time():
    p = ClockPairing(TOPICS)
    p.clock(0)
    p.clock(NS)
    p.sample(TOPICS[0], 0, "e0")
    p.sample(TOPICS[0], NS, "e1")
    assert p.due() == []  # no IMU sample yet: both clocks wait
    p.sample(TOPICS[1], 0, "i0")
    assert p.due() == [(0, {TOPICS[0]: "e0", TOPICS[1]: "i0"})]
    p.sample(TOPICS[1], NS, "i1")
    assert p.due() == [(NS, {TOPICS[0]: "e1", TOPICS[1]: "i1"})]
    assert p.due() == []  # given out once


def test_no_sensors_means_every_clock_at_once():
    p = ClockPairing(())
    for k in range(3):
        p.clock(k * NS)
    p.clock(2 * NS)  # the same time again: nothing new
    assert [t for t, _ in p.due()] == [0, NS, 2 * NS]


def test_a_stamp_going_back_within_a_scenario_is_another_simulator():
    p = ClockPairing(TOPICS)
    p.clock(0)
    p.clock(2 * NS)
    with pytest.raises(ContractError, match=r"back .*another simulator"):
        p.clock(NS)
