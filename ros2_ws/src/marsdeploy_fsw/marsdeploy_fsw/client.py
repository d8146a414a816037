"""The rclpy side of an external flight software: one node that speaks the suite protocol, so the
user's class is its decision logic alone.

Subclass :class:`FlightSoftware` and call :func:`run` with an instance::

    class Gate(FlightSoftware):
        sensors = ("encoders",)

        def step(self, t, samples):
            left = samples["encoders"].position[1]  # rad, 0 folded, pi deployed
            return ["left"] if t >= self.scenario.T_SL else []

    run(Gate())

Per scenario the node reads ``/deployment/scenario``, calls :meth:`FlightSoftware.start`, answers
"ready" on ``/deployment/node_config`` once its sensor subscriptions have matched the simulator;
then on each ``/clock`` of the scenario it waits for the samples of every sensor it reads that
are stamped at that clock's time (:mod:`marsdeploy_fsw.pairing`), calls
:meth:`FlightSoftware.step`, publishes each release (``std_msgs/Header`` stamped with the time
commanded) and then the lockstep grant (stamp = :meth:`FlightSoftware.next_action`), every answer
marked with the scenario's index. An exception in the user's code ends the process with its
traceback (the suite reports ``node_died`` with it).
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import contract as C
from .pairing import ClockPairing

LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")  # DDS on 127.0.0.1 only
PROFILE_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


@dataclass(frozen=True)
class Scenario:
    """One scenario of the suite, as /deployment/scenario gives it (times in s of sim time)."""

    id: str  # the scenario's name
    index: int  # its place in the job: the mark of every answer
    run: str  # the run's id (copied into the ready answer)
    T_SL: float  # s, the configured left release time (deployment.T_SL)
    T_SR: float  # s, the configured right release time (deployment.T_SR)
    config_hash: str  # the configuration's hash (copied into the ready answer)
    config_file: str  # the scenario's resolved configuration, YAML
    timeout: float | None  # s of wall time the scenario may take
    data: dict = field(repr=False)  # the whole message

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        d = json.loads(text)
        return cls(
            id=str(d["id"]),
            index=int(d["index"]),
            run=str(d.get("run", "")),
            T_SL=float(d["T_SL"]),
            T_SR=float(d["T_SR"]),
            config_hash=str(d.get("config_hash", "")),
            config_file=str(d.get("config_file", "")),
            timeout=None if d.get("timeout") is None else float(d["timeout"]),
            data=d,
        )


class FlightSoftware:
    """The decision logic of a flight software: what to release at each sample time.

    ``sensors``: the names of :data:`marsdeploy_fsw.contract.SENSORS` it reads; each
    :meth:`step` gets exactly the samples of those stamped at its time. ``scenario`` is the
    current :class:`Scenario`, ``released`` the wings released so far, ``log`` the node's logger
    (set before :meth:`start`)."""

    sensors: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.scenario: Scenario | None = None
        self.released: set[str] = set()
        self.log: Any = None

    def start(self, scenario: Scenario) -> None:
        """A new scenario begins (t = 0 comes next). Reset your state here."""

    def step(self, t: float, samples: dict[str, Any]) -> Iterable[str | tuple[str, float]]:
        """At the sample time ``t`` (s), with ``samples[name]`` the message of each sensor read:
        the wings to release, each a name ("left", "right") released at ``t`` or (name, time) for
        a later time. A wing is released once."""
        raise NotImplementedError

    def next_action(self, t: float) -> float:
        """The earliest sim time (s) after ``t`` at which :meth:`step` may release a wing: the
        simulator runs freely up to it. The default, the next clock, is always right; a later
        time (e.g. a fixed release time) lets the run go faster."""
        return t + C.JUST_AFTER_S


def seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def nanoseconds(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(t: float) -> Any:
    """builtin_interfaces/Time of ``t`` s (capped to its range)."""
    from builtin_interfaces.msg import Time

    t = min(max(t, 0.0), C.FAR_S)
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(int(round((t - sec) * 1e9)), 999_999_999))


def qos(name: str) -> Any:
    """The rclpy QoSProfile of a contract profile name."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    s = C.QOS[name]
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if s["history"] == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=s["depth"],
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def message_class(type_name: str) -> Any:
    """The rclpy class of "pkg/msg/Type"."""
    import importlib

    pkg, _, cls = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), cls)


def make_node(fsw: FlightSoftware) -> Any:
    """The node that runs ``fsw`` (rclpy initialised by the caller)."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Header, String

    unknown = [s for s in fsw.sensors if s not in C.SENSORS]
    if unknown:
        raise ValueError(
            f"{type(fsw).__name__}.sensors: unknown {unknown} (known: {', '.join(C.SENSORS)}; "
            "the latch switches carry no stamp: read the encoders)"
        )

    class ExternalFlightSoftware(Node):
        def __init__(self) -> None:
            super().__init__(C.NODE_NAME)  # the name the simulator waits for
            fsw.log = self.get_logger()
            self.pub_release = {
                w: self.create_publisher(Header, C.RELEASE[w], qos(C.TOPIC_QOS[C.RELEASE[w]]))
                for w in C.WINGS
            }
            self.pub_grant = self.create_publisher(Header, C.FSW_HEARTBEAT, qos("STREAM"))
            self.pub_ready = self.create_publisher(String, C.NODE_CONFIG, qos("EVENT_LOG"))
            self.pairing = ClockPairing(fsw.sensors)
            self.sensor_subs = [
                self.create_subscription(
                    message_class(type_name),
                    topic,
                    lambda msg, name=name: self.on_sample(name, msg),
                    qos("STREAM"),
                )
                for name, (topic, type_name) in C.SENSORS.items()
                if name in fsw.sensors
            ]
            self.create_subscription(String, C.SCENARIO, self.on_scenario, qos("LATCHED"))
            self.create_subscription(Clock, C.CLOCK, self.on_clock, qos("STREAM"))
            self.unanswered: Scenario | None = None
            self.mark = ""
            self.last_grant: tuple[float, str] | None = None
            self.create_timer(0.02, self.answer_when_matched)

        # ---- the suite protocol ----------------------------------------------------------------
        def on_scenario(self, msg: String) -> None:
            sc = Scenario.from_json(msg.data)
            self.pairing.reset()
            self.mark = f"{C.SCENARIO_MARK}{sc.index}"
            self.last_grant = None
            fsw.scenario, fsw.released = sc, set()
            fsw.start(sc)
            self.unanswered = sc
            self.answer_when_matched()

        def answer_when_matched(self) -> None:
            """The ready answer, once every sensor subscription sees the simulator (no sample of
            the scenario can then be missed)."""
            if self.unanswered is None:
                return
            if any(sub.get_publisher_count() < 1 for sub in self.sensor_subs):
                return  # the timer tries again
            sc, self.unanswered = self.unanswered, None
            ready = {
                "node": self.get_name(),
                "scenario": sc.id,
                "run": sc.run,
                "config_hash": sc.config_hash,
                "F": None,
                "T_SL": sc.T_SL,
                "T_SR": sc.T_SR,
            }
            self.pub_ready.publish(String(data=json.dumps(ready)))

        def on_clock(self, msg: Clock) -> None:
            if fsw.scenario is not None:
                self.pairing.clock(nanoseconds(msg.clock))
                self.act()

        def on_sample(self, name: str, msg: Any) -> None:
            if fsw.scenario is not None:
                self.pairing.sample(name, nanoseconds(msg.header.stamp), msg)
                self.act()

        def act(self) -> None:
            for t_ns, samples in self.pairing.due():
                t = t_ns * 1e-9
                for wing, t_cmd in self.releases(t, fsw.step(t, samples)):
                    fsw.released.add(wing)
                    frame = wing + self.mark
                    self.pub_release[wing].publish(Header(stamp=time_msg(t_cmd), frame_id=frame))
                    self.get_logger().info(f"released the {wing} wing at t = {t_cmd:.3f} s")
                done = all(w in fsw.released for w in C.WINGS)
                grant = (C.FAR_S if done else fsw.next_action(t), ",".join(sorted(fsw.released)))
                if grant != self.last_grant:  # the simulator runs freely up to the grant
                    self.pub_grant.publish(
                        Header(stamp=time_msg(grant[0]), frame_id=grant[1] + self.mark)
                    )
                    self.last_grant = grant

        @staticmethod
        def releases(t: float, out: Iterable[str | tuple[str, float]]) -> list[tuple[str, float]]:
            """The releases ``step`` returned, each (wing, time), checked."""
            got = []
            for item in out or ():
                wing, t_cmd = (item, t) if isinstance(item, str) else (item[0], float(item[1]))
                if wing not in C.WINGS:
                    raise ValueError(f"step at t = {t:.3f} s: unknown wing {wing!r}")
                if wing in fsw.released or wing in (w for w, _ in got):
                    raise ValueError(f"step at t = {t:.3f} s: the {wing} wing was released already")
                if not t_cmd >= t - 1e-9:
                    raise ValueError(
                        f"step at t = {t:.3f} s: the {wing} wing's release at {t_cmd} s is in the past"
                    )
                got.append((wing, max(t_cmd, t)))
            return got

    return ExternalFlightSoftware()


def use_loopback() -> None:
    """Keep DDS on 127.0.0.1: a profile named in the environment (mars-deploy fsil sets it), else
    the package's loopback profile."""
    if any(os.environ.get(v) for v in PROFILE_ENV):
        return
    if not LOOPBACK_PROFILE.is_file():
        sys.exit(f"marsdeploy_fsw: no Fast DDS profile: set {PROFILE_ENV[0]}")
    os.environ[PROFILE_ENV[0]] = str(LOOPBACK_PROFILE)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")


def run(fsw: FlightSoftware) -> None:
    """Run ``fsw`` as the graph's flight software until the process is stopped."""
    use_loopback()
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = make_node(fsw)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
