"""simulator: advances sim_core's stepping interface and publishes the deployment at a fixed rate.

It owns sim time (/clock). Each wing stays folded until its release command arrives. In lockstep
(the default) the simulator holds at each /clock until the flight software's grant, so a command
issued on the /clock of time t takes effect at t, exactly as ``sim_core.simulate`` schedules it;
free running, a command takes effect at the first step boundary after it is received. Either way
that sim time is published on /deployment/release_applied/<wing>. With real_time_factor 0 it runs
as fast as it can.

It records the run (``record``) or each scenario of a suite (``record_scenarios``) in its own
process (``recording``): every message it publishes is written as the CDR bytes it sends, and a
stream nobody subscribes to live is written without being published; only the other nodes' few
messages (their reports, the monitor's diagnostics and verdict, the release commands and
heartbeats) reach the file through subscriptions.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from visualization_msgs.msg import MarkerArray

from sim_core import DeploymentRun, build_model
from sim_core.actuators import ReleaseActuator
from sim_core.config import config_hash
from sim_core.fileio import atomic_write_text
from sim_core.flight import run_end
from sim_core.geometry import hinge_lines, plate_boxes
from sim_core.interface import contract as C
from sim_core.interface import names as N
from sim_core.interface.cdr import encoder
from sim_core.interface.mcap_writer import RecordingError
from sim_core.interface.messages import geometry_markers, split_scenario_frame
from sim_core.interface.sensors import ReleaseCommand
from sim_core.interface.streams import StreamEncoder
from sim_core.sampling import sample
from sim_core.sensors import SensorModel
from sim_core.sequencers import reads_sensors, sample_time

from . import qos as Q
from .common import (
    SENSOR_TYPES,
    ParameterError,
    announce_config,
    declare,
    declare_config,
    declare_run,
    extra_publishers,
    log_scenario,
    make_executor,
    of_this_run,
    reload_config,
    run_node,
    seconds,
    signals_held,
    stamp,
    tag,
)
from .processes import SCENARIO_ERROR_EXIT  # the scenario ended as an error (outcome file: why)
from .recording import RECORD, Recording, Taps, classify, others_complete, wire_bytes


class ScenarioError(Exception):
    """The scenario cannot give a verdict: ``error`` (names.run_error) says why."""

    def __init__(self, error: dict):
        super().__init__(error.get("text", ""))
        self.error = error


class Simulator(Node):
    def __init__(self) -> None:
        super().__init__("simulator")
        self.cfg = declare_config(self)
        self.rate = declare(self, "rate_hz", 200.0, "publish rate, Hz of sim time", 1.0, 10000.0)
        self.rtf = declare(
            self, "real_time_factor", 1.0, "1 = real time, 0 = as fast as possible", 0.0, 1000.0
        )
        self.end_time_param = declare(
            self,
            "end_time",
            math.nan,
            "s; end if a wing is still unreleased (NaN = sim_core.flight.run_end)",
            0.0,
            1e6,
        )
        self.wait_for = declare(
            self,
            "wait_for",
            ["release_sequencer", "monitor", "recorder"],
            "nodes whose subscriptions must match before t = 0",
        )
        self.lockstep = declare(
            self, "lockstep", True, "after each /clock, wait for the flight software's heartbeat"
        )
        self.lockstep_timeout = declare(
            self,
            "lockstep_timeout",
            0.0,
            "s of wall time for the flight software's answer to one /clock (0: the scenario's "
            "timeout alone bounds it)",
            0.0,
            3600.0,
        )
        self.suite_file = declare(
            self, "suite_file", "", "JSON list of scenarios to conduct ('' = one run)"
        )
        self.scenario_timeout = declare(
            self,
            "scenario_timeout",
            120.0,
            "s of wall time a scenario may take, start-up included (a suite entry's own "
            "'timeout' first); past it the scenario is an error",
            0.001,
            86400.0,
        )
        self.startup_timeout = declare(
            self,
            "startup_timeout",
            30.0,
            "s to wait at start for the subscriptions of wait_for (within scenario_timeout)",
            0.0,
            3600.0,
        )
        self.outcome_file = declare(
            self, "outcome_file", "", "write the run's outcome (JSON: times, error) here"
        )
        self.publish_all = declare(
            self,
            "publish_unsubscribed",
            False,
            "publish the odometry and hinge truth even when nobody subscribes at t = 0",
        )
        self.sensors_always = declare(
            self,
            "publish_sensors",
            False,
            "publish every sensor topic at every sample from t = 0, whoever subscribes (a "
            "flight software in its own process)",
        )
        self.record = declare(
            self, "record", "", "MCAP file of this single run, written in this process ('' = none)"
        )
        self.record_scenarios = declare(
            self,
            "record_scenarios",
            False,
            "write each suite scenario's MCAP (its 'record' file) in this process (else a "
            "recorder node does, reporting on the recorder status topic)",
        )
        declare_run(self)
        self.t_started = time.monotonic()  # the first scenario's wall time counts from here
        self.lockstep_param = self.lockstep
        self.scenario: str | None = None
        self.scenario_index: int | None = None  # a suite's current scenario (SCENARIO_MARK)
        self.stale: dict[str, int] = {}  # topic -> answers of another scenario dropped
        self.exit_code = 0

        self.pub_clock = self.create_publisher(Clock, C.CLOCK, Q.STREAM)
        self.pub_odom = {
            b: self.create_publisher(Odometry, C.ODOM[b], Q.STREAM) for b in C.BODY_FRAMES
        }
        self.pub_hinges = self.create_publisher(JointState, C.HINGES, Q.STREAM)
        self.pub_loads = self.create_publisher(JointState, C.LOADS, Q.STREAM)
        self.pub_applied = {
            w: self.create_publisher(Header, C.RELEASE_APPLIED[w], Q.LATCHED) for w in C.WINGS
        }
        self.pub_events = self.create_publisher(String, C.EVENTS, Q.EVENT_LOG)
        self.pub_geometry = self.create_publisher(MarkerArray, C.GEOMETRY, Q.LATCHED)
        # the flight software's sensors (sim_core.sensors), published at every step
        self.latch_topics = set(C.LATCH.values())
        self.pub_sensors = {
            t: self.create_publisher(ty, t, Q.STREAM) for t, ty in SENSOR_TYPES.items()
        }
        self.lock = threading.Lock()
        self.commanded_cv = threading.Condition(self.lock)
        self.pending: dict[str, float | None] = {}  # wing -> commanded time (None: not yet)
        self.proto = threading.Condition()  # the suite protocol's replies (below)
        self.ready: dict[str, set[str]] = {}  # scenario id -> nodes that announced it
        self.verdicts: dict[str, dict] = {}  # scenario id -> the monitor's verdict
        self.recorded: dict[str, dict] = {}  # scenario id -> the recorder node's closed file
        self.recording: Recording | None = None  # the file being written in this process
        self._batch: list[tuple[str, bytes]] = []  # this node's messages not yet handed over
        self.taps: Taps | None = None
        if self.record or (self.suite_file and self.record_scenarios):
            # the other nodes' messages, into this process's recording (recording.Taps)
            self.taps = Taps(self, self.on_other_message, own=self._published_topics())
        if self.suite_file or self.record:
            self.create_subscription(String, C.VERDICT, self.on_verdict, Q.LATCHED)
        if self.record and self.suite_file:
            raise ParameterError(
                "parameter 'record': a single run's file; a suite's scenarios name their own "
                "(record_scenarios)"
            )
        if self.record:
            try:
                self.open_recording(self.record)  # before the first message of the run
            except ScenarioError as exc:
                raise ParameterError(f"parameter 'record': {exc}") from None
        if self.suite_file:
            self.pub_config = self.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
            self.pub_scenario = self.create_publisher(String, C.SCENARIO, Q.LATCHED)
            self.create_subscription(
                String, C.RECORDER_STATUS, self.on_recorder_status, Q.EVENT_LOG
            )
        else:
            self.pub_config = announce_config(self, self.cfg)
        # every node's "ready": its configuration report (a suite's, per scenario)
        self.create_subscription(String, C.NODE_CONFIG, self.on_node_config, Q.EVENT_LOG)
        self._stop = threading.Event()
        self._spinner: threading.Thread | None = None
        for w in C.WINGS:
            self.create_subscription(
                Header, C.RELEASE[w], lambda m, w=w: self.on_release(w, m), Q.LATCHED
            )
        self.beat = threading.Condition()
        self.create_subscription(Header, C.FSW_HEARTBEAT, self.on_heartbeat, Q.STREAM)
        self.node_error: dict | None = None  # a node's report that ends the current scenario
        self.create_subscription(String, C.NODE_ERROR, self.on_node_error, Q.EVENT_LOG)
        self.streams = StreamEncoder()  # the every-sample messages, serialized in place
        self.encode_geometry = encoder(C.TOPIC_TYPES[C.GEOMETRY])
        self._bs = np.empty((3, 13))
        self.setup(self.cfg)

    def setup(self, cfg) -> None:
        """A new run of ``cfg`` from t = 0: the model, the stepping, the counters, the grant."""
        self.cfg = cfg
        self.model = build_model(cfg)
        self.dep = DeploymentRun(self.model)
        self.config_hash = config_hash(cfg)
        self.lockstep = self.lockstep_param
        with self.lock:
            self.pending = {}
        self.taken: set[str] = set()  # wings whose command went to the actuator
        self.actuations: list[tuple[float, str]] = []  # (effective release time, wing)
        self.fsw_times: list[float] = []  # command and release times (the run's end rule)
        self.actuator = ReleaseActuator(cfg)
        self.sensors = SensorModel(self.model)
        # whether the configured flight software reads the sensors (then they are published
        # from t = 0 even without another subscriber); the flight software's code is not run here
        self.fsw_needs_sensors = reads_sensors(cfg.flight_software.sequencer)
        with self.beat:
            self.node_error = None
        self.grant = 0.0  # the flight software's next possible action time (lockstep)
        self.counts = {t: 0 for t, _, _ in Q.topic_table() if t in self._published_topics()}
        self._events_sent = 0
        self._t_published = -1.0  # sim time of the last published sample

    @staticmethod
    def _published_topics() -> list[str]:
        return [
            C.CLOCK,
            *C.ODOM.values(),
            C.HINGES,
            C.LOADS,
            *C.RELEASE_APPLIED.values(),
            C.EVENTS,
            C.GEOMETRY,
            *C.SENSOR_TOPICS,
        ]

    # ---- callbacks ---------------------------------------------------------------------------
    def of_this_scenario(self, frame_id: str, topic: str) -> str | None:
        """The content of a heartbeat's or release command's frame_id if it answers the current
        scenario (contract.SCENARIO_MARK; a single run's are unmarked), else None (counted)."""
        body, index = split_scenario_frame(frame_id)
        if index == self.scenario_index:
            return body
        with self.lock:
            self.stale[topic] = self.stale.get(topic, 0) + 1
        return None

    def on_release(self, wing: str, msg: Header) -> None:
        if self.of_this_scenario(msg.frame_id, C.RELEASE[wing]) is None:
            return
        with self.lock:
            self.pending[wing] = seconds(msg.stamp)
            self.commanded_cv.notify_all()

    def on_heartbeat(self, msg: Header) -> None:
        wings = self.of_this_scenario(msg.frame_id, C.FSW_HEARTBEAT)
        if wings is None:
            return
        with self.lock:
            for w in wings.split(","):
                if w in C.WINGS:
                    self.pending.setdefault(w, None)
        with self.beat:
            self.grant = max(self.grant, seconds(msg.stamp))
            self.beat.notify_all()

    def on_node_error(self, msg: String) -> None:
        d = json.loads(msg.data)
        if not of_this_run(self, d, C.NODE_ERROR) or d.get("scenario") != self.scenario:
            return
        with self.beat:
            self.node_error = d
            self.beat.notify_all()
        with self.proto:
            self.proto.notify_all()

    def on_node_config(self, msg: String) -> None:
        d = json.loads(msg.data)
        if not of_this_run(self, d, C.NODE_CONFIG):
            return
        with self.proto:  # a single run's reports are filed under None
            self.ready.setdefault(d.get("scenario"), set()).add(d.get("node", "?"))
            self.proto.notify_all()

    def on_verdict(self, msg: String) -> None:
        d = json.loads(msg.data)
        if not of_this_run(self, d, C.VERDICT):
            return
        with self.proto:  # a single run's is filed under None
            self.verdicts[d.get("scenario")] = d
            self.proto.notify_all()

    def on_other_message(self, topic: str, data: bytes, now: int) -> None:
        """Another node's message (recording.Taps): into the recording if it is this run's (this
        scenario's); another run's is reported by this node's own subscriptions, not here."""
        rec = self.recording
        if rec is None:
            return
        where = classify(
            topic,
            data,
            lambda d, t: not self.run_id or d.get(C.RUN_KEY, "") == self.run_id,
            bool(self.suite_file),
            self.scenario,
            self.scenario_index,
        )
        if where == RECORD:  # logged when handed over, in order with this node's messages
            self.taps.write(rec, topic, data, None)
            with self.proto:
                self.proto.notify_all()

    def on_recorder_status(self, msg: String) -> None:
        d = json.loads(msg.data)
        if not of_this_run(self, d, C.RECORDER_STATUS):
            return
        with self.proto:
            if d.get("state") == "open":
                self.ready.setdefault(d["scenario"], set()).add("recorder")
            elif d.get("state") == "closed":
                self.recorded[d["scenario"]] = d
            self.proto.notify_all()

    # ---- recording in this process --------------------------------------------------------------
    def open_recording(self, path: str) -> None:
        """Start writing ``path`` (recording.Recording); an unwritable file ends the scenario."""
        self.close_recording()  # an earlier one still open (not expected): closed, not lost
        self._batch = []
        try:
            self.recording = Recording(path, writer_name=self.get_name(), deferred=True)
        except RecordingError as exc:
            raise ScenarioError(
                N.run_error(N.RECORDING, f"cannot record the scenario: {exc}", node="simulator")
            ) from None

    def recording_complete(self) -> bool:
        """The other nodes' part of the run is in the file (recording.others_complete; the
        simulator's own part was written as it was published)."""
        self.flush_recording()  # what waits, written (a failed file ends the scenario)
        with self.proto:
            verdict = self.verdicts.get(self.scenario)
        return others_complete(self.recording.counts(), verdict, self.taken)

    def missing_from_recording(self) -> str:
        have = {} if self.recording is None else self.recording.counts()
        return f"complete recording (it has {json.dumps(have)})"

    def hand_over(self) -> None:
        """This node's messages since the last hand-over go to the recording together, logged
        now, each channel with the QoS the graph lists for this node's publisher (a memory
        append: the recording is deferred)."""
        if self.recording is not None and self._batch:
            self.recording.write_batch(self._batch, self.taps.offered)
            self._batch = []

    def flush_recording(self) -> None:
        """Hand over and write what waits, a stop signal held until it is done; a file that
        cannot take it ends the scenario (names.RECORDING)."""
        if self.recording is None:
            return
        with signals_held():
            try:
                self.hand_over()
                self.recording.flush()
            except RecordingError as exc:
                self.recording = None  # given up as it is (its complete chunks stay readable)
                raise ScenarioError(
                    N.run_error(N.RECORDING, f"the recording failed: {exc}", node="simulator")
                ) from None

    def close_recording(self) -> None:
        """Write what waits and close the file (its summary); a failure is logged (the scenario
        already has its outcome)."""
        if self.recording is None:
            return
        rec = self.recording
        with signals_held():
            try:
                self.hand_over()
                rec.close(self.get_logger())
            except RecordingError as exc:
                self.get_logger().error(f"the recording {rec.path} is incomplete: {exc}")
            finally:
                self.recording = None

    def remaining(self) -> float:
        """s of wall time left to the current scenario."""
        return self.deadline - time.monotonic()

    def raise_node_error(self) -> None:
        if self.node_error is not None:
            d = dict(self.node_error)
            d.pop(C.RUN_KEY, None)
            raise ScenarioError(d)

    def wait_for_reply(self, what, name) -> None:
        """Wait (within the scenario's time) until ``what()``; ScenarioError otherwise, saying
        ``name`` (a text, or a function giving it when the time is up: what is still missing
        then, not what was missing when the wait began)."""
        with self.proto:
            ok = self.proto.wait_for(
                lambda: what() or self.node_error is not None, max(0.0, self.remaining())
            )
            text = name() if callable(name) and not ok else name  # read under the lock
        self.raise_node_error()
        if not ok:
            raise ScenarioError(
                N.run_error(
                    N.TIMEOUT,
                    f"no {text} within the scenario's {self.timeout:g} s",
                    node="simulator",
                )
            )

    def wait_heartbeat(self, t: float) -> None:
        """Lockstep: a /clock at or beyond the grant is published; wait for a newer grant, within
        ``lockstep_timeout`` (when set) and the scenario's time. No answer is an error, never a
        run that goes on without its flight software."""
        self.flush_recording()  # while the flight software answers this /clock
        limit = max(0.0, self.remaining())
        if self.lockstep_timeout > 0:
            limit = min(limit, self.lockstep_timeout)
        with self.beat:
            ok = self.beat.wait_for(
                lambda: self.grant > t + 1e-12 or self.node_error is not None, limit
            )
        self.raise_node_error()
        if not ok:
            dropped = self.stale.get(C.FSW_HEARTBEAT, 0)
            raise ScenarioError(
                N.run_error(
                    N.NO_ANSWER,
                    f"the flight software gave no answer to the /clock of t = {t:.3f} s "
                    f"within {limit:.3g} s"
                    + (
                        f" ({dropped} heartbeat(s) not marked with this scenario's index "
                        f"{C.SCENARIO_MARK}{self.scenario_index} were dropped)"
                        if dropped
                        else ""
                    ),
                    node=C.EXTERNAL_NODE,
                    t=t,
                )
            )

    # ---- publishing ----------------------------------------------------------------------------
    def _pub(self, pub, topic: str, msg, live: bool = True) -> None:
        """One message of the run on ``topic``: published (when ``live``), written to the
        recording as the bytes sent, and counted (the finished event's ``published``)."""
        self._record(topic, msg)
        if topic == C.CLOCK:
            self.hand_over()  # logged before it goes out: before any answer to it
        if live:
            pub.publish(msg)
        self.counts[topic] += 1

    def _record(self, topic: str, msg) -> None:
        """Keep one of this node's messages for the recording as a subscriber would receive it
        (recording.wire_bytes); they are handed over together (hand_over)."""
        if self.recording is not None:
            data = msg if isinstance(msg, bytes) else serialize_message(msg)
            self._batch.append((topic, wire_bytes(data)))

    def publish_state(self, y: np.ndarray, aux: np.ndarray) -> None:
        """/clock, the truth and the loads of the state (y, aux) at the current time, serialized
        by sim_core (interface.streams: the offline writer's bytes)."""
        t = self.dep.t
        self._pub(self.pub_clock, C.CLOCK, self.streams.clock_message(t))
        between = self.dep.loads_between(self._t_published, t)  # peak hold
        self._t_published = t
        smp = sample(self.model.P, y, aux, self._bs, self.cfg.evaluation.load_factor, between)
        # odometry and hinges published only for a subscriber at the start (the monitor needs
        # the loads alone; a viewer subscribes to all), recorded whenever there is a recording
        rec = self.recording is not None
        for i, b in enumerate(C.BODY_FRAMES):
            live = self.live[C.ODOM[b]]
            if live or rec:
                data = self.streams.odometry(smp, i, t)
                self._pub(self.pub_odom[b], C.ODOM[b], data, live)
        if self.live[C.HINGES] or rec:
            self._pub(self.pub_hinges, C.HINGES, self.streams.hinges(smp, t), self.live[C.HINGES])
        self._pub(self.pub_loads, C.LOADS, self.streams.loads(smp, t))

    def publish_geometry(self) -> None:
        """The aircraft's shape of this run's model, once at t = 0 (latched), encoded by
        sim_core (interface.cdr: zero padding, so a recording of it has the same bytes each
        time; rclpy's serializer leaves its alignment gaps as they were in memory)."""
        d = geometry_markers(plate_boxes(self.model), hinge_lines(self.model), self.dep.t)
        self._pub(self.pub_geometry, C.GEOMETRY, self.encode_geometry(d))

    def publish_event(self, kind: str, t: float, **extra) -> None:
        msg = tag(self, {"t": t, "kind": kind, **extra})
        self._pub(self.pub_events, C.EVENTS, msg)

    def flush_events(self) -> None:
        for e in self.dep.events[self._events_sent :]:
            if e.kind != N.RELEASE:  # releases are announced when applied
                self.publish_event(e.kind, e.t, wing=e.wing, detail=e.detail)
        self._events_sent = len(self.dep.events)

    def take_commands(self) -> None:
        """Pass the commands received so far through the release actuator (sim_core.actuators:
        latency, jitter, faults). A wing named in a heartbeat before its command message
        arrived is waited for briefly, so its commanded time is the one it was sent with."""
        with self.lock:
            new = [w for w in self.pending if w not in self.taken]
            if any(self.pending[w] is None for w in new):
                self.commanded_cv.wait_for(
                    lambda: all(self.pending[w] is not None for w in new), 2.0
                )
            cmds = [(w, self.pending[w]) for w in new]
        for w, t_cmd in cmds:
            self.taken.add(w)
            t = self.dep.t if t_cmd is None else max(t_cmd, self.dep.t)
            self.fsw_times.append(t)
            if self.sensing:  # a sensor fault may start on the command (as offline)
                self.sensors.note_command(w, t)
            for wing, t_eff in self.actuator.command(ReleaseCommand(w, t)):
                self.actuations.append((t_eff, wing))
                self.fsw_times.append(t_eff)
        self.actuations.sort()

    def apply_due(self, t_until: float) -> None:
        """Free every wing whose effective release time is <= t_until, each at its time."""
        while self.actuations and self.actuations[0][0] <= t_until + 1e-12:
            t_eff, w = self.actuations.pop(0)
            if self.dep.terminated:
                return
            if t_eff > self.dep.t:
                self.dep.advance_to(t_eff)
            if self.dep.release_time[w] is None:
                t = self.dep.release(w)
                self._pub(
                    self.pub_applied[w], C.RELEASE_APPLIED[w], Header(stamp=stamp(t), frame_id=w)
                )
                self.publish_event(N.RELEASE, t, wing=w)

    def publish_sensors(self, y: np.ndarray, aux: np.ndarray) -> None:
        """The sensor samples of this step, before its /clock (the same samples as the offline
        loop's for the same seed and sample times). The latch switches (std_msgs/Bool, no stamp)
        go first; a sequencer acts on a /clock once the stamped samples of that time are in."""
        if not self.sensing:
            return
        frame = self.sensors.sample(self.dep.t, y, aux, self.dep.mode, self.dep.events)
        msgs = self.streams.sensor_messages(frame)
        msgs.sort(key=lambda m: m[0] not in self.latch_topics)
        for topic, data in msgs:
            self._pub(self.pub_sensors[topic], topic, data, self.sensors_live)

    # ---- main loop -------------------------------------------------------------------------------
    def wait_for_graph(self) -> None:
        """Block until every expected node's subscriptions have matched our publishers (within
        ``startup_timeout``; then it starts anyway and the nodes' readiness decides). A sequencer
        that reads the sensors says it is ready only once its sensor subscriptions have matched
        (its configuration report); one in its own process subscribes to what it likes."""
        need: dict[str, int] = {}
        subscribers: dict[str, list[str]] = {}  # topic -> the expected nodes that read it
        for node in self.wait_for:
            for topic in C.SUBSCRIBES.get(node, []):
                if topic in self.counts:
                    need[topic] = need.get(topic, 0) + 1
                    subscribers.setdefault(topic, []).append(node)
        pubs = {
            C.CLOCK: self.pub_clock,
            C.HINGES: self.pub_hinges,
            C.LOADS: self.pub_loads,
            C.EVENTS: self.pub_events,
            C.GEOMETRY: self.pub_geometry,
            **{C.ODOM[b]: self.pub_odom[b] for b in C.BODY_FRAMES},
            **{C.RELEASE_APPLIED[w]: self.pub_applied[w] for w in C.WINGS},
            **self.pub_sensors,
        }
        deadline = time.monotonic() + min(self.startup_timeout, max(0.0, self.remaining()))
        self.unjoined: set[str] = set()
        while True:
            missing = {t: n for t, n in need.items() if pubs[t].get_subscription_count() < n}
            if not missing:
                return
            if time.monotonic() > deadline:
                self.get_logger().warn(f"starting without all subscribers: {missing}")
                # the expected readers with no subscription of their node on a topic still
                # short of its readers: they never joined the graph
                for t in missing:
                    have = {i.node_name for i in self.get_subscriptions_info_by_topic(t)}
                    self.unjoined |= {n for n in subscribers[t] if n not in have}
                return
            time.sleep(0.02)

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context is shutting down
                return

    def close(self) -> None:
        self._stop.set()
        if self._spinner is not None:
            self._spinner.join(timeout=2.0)
        self.close_recording()  # a stop signal before or between scenarios: the file is closed

    def end_time_now(self) -> float:
        """sim_core.flight.run_end over the commands and releases so far (the offline loop's
        rule); an ``end_time`` parameter bounds a run whose wings are not all released."""
        rel = self.dep.release_time
        if not math.isnan(self.end_time_param) and any(v is None for v in rel.values()):
            return self.end_time_param
        done = len(self.taken) >= len(C.WINGS)
        return run_end(self.cfg, self.fsw_times, done, self.dep.terminated)

    def run(self) -> None:
        # callbacks (release commands) run on their own thread; the step loop never blocks on them
        self._executor = make_executor("simulator")
        self._executor.add_node(self)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        if not self.suite_file:
            self.timeout, self.deadline = (
                self.scenario_timeout,
                self.t_started + self.scenario_timeout,
            )
            self.wait_for_graph()
            self.attempt(None, self.run_single, self.outcome_file)
            return
        with open(self.suite_file) as fh:
            scenarios = json.load(fh)["scenarios"]
        configs = {sc["id"]: reload_config(self, sc["config_file"]) for sc in scenarios}
        first = scenarios[0] if scenarios else {}
        self.timeout = float(first.get("timeout") or self.scenario_timeout)
        self.deadline = self.t_started + self.timeout  # the first one's time includes start-up
        self.wait_for_graph()
        for i, sc in enumerate(scenarios):
            if i:
                self.timeout = float(sc.get("timeout") or self.scenario_timeout)
                self.deadline = time.monotonic() + self.timeout
            ok = self.attempt(
                sc["id"],
                lambda i=i, sc=sc: self.conduct(i, sc, configs[sc["id"]]),
                sc.get("outcome_file", ""),
            )
            if not ok:
                return  # the graph is restarted for the scenarios after this one

    def attempt(self, scenario: str | None, body, outcome_file: str) -> bool:
        """Run one scenario (``body``); write its outcome (wall times, sim end time, and the
        error if it ended as one). An error ends the conducting: exit code 3."""
        self.scenario = scenario
        started = time.time()
        error = None
        try:
            body()
        except ScenarioError as exc:
            error = exc.error
            self.get_logger().error(f"scenario {scenario}: {error.get('text')}")
            self.exit_code = SCENARIO_ERROR_EXIT
            if hasattr(self, "dep"):
                self.publish_event_finished(0.0, error)
        finally:
            self.close_recording()  # what was recorded stays, an error's too
        if outcome_file:
            out = {
                "scenario": scenario,
                C.RUN_KEY: self.run_id,
                "started_wall": started,
                "ended_wall": time.time(),
                "t_end": getattr(self, "dep", None) and self.dep.t,
                "error": error,
            }
            atomic_write_text(outcome_file, json.dumps(out) + "\n")
        return error is None

    def run_single(self) -> None:
        """A single run: from t = 0 once the release sequencer has reported ready (its
        configuration, after its sensor subscriptions matched), within the run's time; a
        recorded one ends when the other nodes' part is in the file."""
        if "release_sequencer" in self.wait_for:
            self.wait_for_reply(
                lambda: "release_sequencer" in self.ready.get(None, set()),
                "ready from release_sequencer",
            )
        self.run_scenario()
        if self.recording is not None:
            self.wait_for_reply(self.recording_complete, self.missing_from_recording)

    def check_isolation(self) -> None:
        """ScenarioError when a stream this node reads or writes has more publishers than this
        run's: another run on the same domain (names.INTERFERENCE)."""
        extra = extra_publishers(
            self,
            {C.CLOCK: 1, C.LOADS: 1, C.FSW_HEARTBEAT: 1, **{C.RELEASE[w]: 1 for w in C.WINGS}},
        )
        foreign = getattr(self, "foreign", {})
        if extra or foreign:
            text = "; ".join(
                extra + [f"{n} message(s) of another run on {t}" for t, n in foreign.items()]
            )
            raise ScenarioError(
                N.run_error(
                    N.INTERFERENCE,
                    f"another run shares this ROS domain: {text}",
                    node="simulator",
                )
            )

    def conduct(self, index: int, sc: dict, cfg) -> None:
        """One scenario of a suite: announce it, reset, wait for every node's ready, run, wait
        for the verdict (and the closed recording), all within the scenario's time."""
        sid = sc["id"]
        log_scenario(self, sid)
        with self.lock:
            self.scenario_index = index  # from now on, answers to earlier scenarios are dropped
            self.stale = {}
        self.setup(cfg)
        d = cfg.deployment
        body = {
            "id": sid,
            "index": index,
            "config_file": sc["config_file"],
            "config_hash": self.config_hash,
            "T_SL": d.T_SL,
            "T_SR": d.T_SR,
            "timeout": self.timeout,
            "record": sc.get("record", ""),
            "verdict_file": sc.get("verdict_file", ""),
        }
        if self.record_scenarios and sc.get("record"):
            self.open_recording(sc["record"])  # before the scenario's first message
        self.pub_scenario.publish(tag(self, body))
        announce_config(self, cfg, sid, self.pub_config)
        need = set(self.wait_for)
        self.wait_for_reply(
            lambda: need <= self.ready.get(sid, set()),
            lambda: self.not_ready_text(need, sid),
        )
        self.run_scenario()
        self.wait_for_reply(lambda: sid in self.verdicts, "verdict from the monitor")
        if self.recording is not None:
            self.wait_for_reply(self.recording_complete, self.missing_from_recording)
        elif "recorder" in need:
            self.wait_for_reply(lambda: sid in self.recorded, "closed recording")

    def not_ready_text(self, need: set[str], sid: str) -> str:
        """What a scenario's readiness waits for when its time is up: the nodes that never joined
        the graph alone when there are any (the others may have had no time left to answer),
        else every node that has not answered."""
        late = need - self.ready.get(sid, set())
        gone = late & getattr(self, "unjoined", set())
        if gone:
            return f"ready from {', '.join(sorted(gone))} (it never subscribed to the graph)"
        return f"ready from {', '.join(sorted(late))}"

    def run_scenario(self) -> None:
        self.live = {  # the truth streams published, not only recorded
            t: self.publish_all or pub.get_subscription_count() > 0
            for t, pub in [(C.HINGES, self.pub_hinges)]
            + [(C.ODOM[b], self.pub_odom[b]) for b in C.BODY_FRAMES]
        }
        self.sensors_live = (
            self.publish_all
            or self.sensors_always
            or self.fsw_needs_sensors
            or self.pub_sensors[C.IMU].get_subscription_count() > 0
        )
        self.sensing = self.sensors_live or self.recording is not None
        self.raise_node_error()  # e.g. a sequencer that could not be loaded
        self.check_isolation()
        self.get_logger().info(
            f"F={self.cfg.deployment.F:g}, rate {self.rate:g} Hz, real-time factor {self.rtf:g}"
        )
        d = self.cfg.deployment
        self.publish_event(
            N.STARTED,
            0.0,
            F=d.F,
            T_SL=d.T_SL,
            T_SR=d.T_SR,
            rate_hz=self.rate,
            real_time_factor=self.rtf,
            config_hash=self.config_hash,
            config=self.cfg.to_dict(),
            **({} if self.scenario is None else {"scenario": self.scenario}),
        )
        self.publish_geometry()
        wall0 = time.monotonic()
        k = 0
        while True:
            if self.remaining() < 0:
                raise ScenarioError(
                    N.run_error(
                        N.TIMEOUT,
                        f"the scenario ran out of its {self.timeout:g} s of wall time at "
                        f"t = {self.dep.t:.3f} s",
                        node="simulator",
                        t=self.dep.t,
                    )
                )
            self.raise_node_error()
            self.take_commands()
            self.apply_due(self.dep.t)
            y, aux = self.dep.state()  # once a step (inside a step: an RK4 landing, not free)
            self.publish_sensors(y, aux)
            self.publish_state(y, aux)
            self.flush_events()
            if self.lockstep:
                self.wait_heartbeat(self.dep.t)  # the step's messages are written meanwhile
                # what the flight software commanded on this /clock goes to the actuator now;
                # a command for this time takes effect at it, as in the offline loop
                self.take_commands()
                self.apply_due(self.dep.t)
            else:
                self.flush_recording()
            t_end = self.end_time_now()
            if self.dep.terminated or self.dep.t >= t_end - 1e-12:
                break
            k += 1
            t_next = min(sample_time(k, self.rate), t_end)  # k / rate, as offline: not k * dt
            self.apply_due(t_next - 1e-9)  # releases inside the step, each at its own time
            self.flush_events()
            if not self.dep.terminated:
                self.dep.advance_to(t_next)
            if self.rtf > 0:
                delay = wall0 + t_next / self.rtf - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        self.dep.finish()
        wall = time.monotonic() - wall0
        self.check_isolation()
        self.counts[C.EVENTS] += 1  # the finished event itself
        self.publish_event_finished(wall)
        if self.suite_file:
            # a suite's conductor waits for the verdict and the closed recording instead, which
            # confirm that every sample arrived; an ack wait would only add a heartbeat period
            self.get_logger().info(f"finished at t = {self.dep.t:.3f} s in {wall:.2f} s wall")
            return
        for pub in [
            self.pub_clock,
            self.pub_hinges,
            self.pub_loads,
            self.pub_events,
            self.pub_geometry,
            *self.pub_odom.values(),
            *self.pub_applied.values(),
        ]:
            # slow readers too, within the run's time
            pub.wait_for_all_acked(timeout=Duration(seconds=max(1.0, self.remaining())))
        self.get_logger().info(f"finished at t = {self.dep.t:.3f} s in {wall:.2f} s wall")

    def publish_event_finished(self, wall: float, error: dict | None = None) -> None:
        """The run's last event: how it ended and what was published; with ``error`` the
        scenario gave no verdict (the monitor then gives none)."""
        d = {
            "t": self.dep.t,
            "kind": N.FINISHED,
            "wall_time": wall,
            "failure": self.dep.failure,
            "release_time": self.dep.release_time,
            "lock_time": self.dep.lock_time,
            "commanded": sorted(self.taken),  # wings whose command reached the actuator
            "published": dict(self.counts),
            "F": self.cfg.deployment.F,
            "config_hash": self.config_hash,
            **({} if self.scenario is None else {"scenario": self.scenario}),
        }
        if error is not None:
            d["error"] = error
        msg = tag(self, d)
        self._record(C.EVENTS, msg)  # counted before (its own count is in it)
        self.hand_over()  # before the monitor can answer it
        self.pub_events.publish(msg)


def main() -> None:
    raise SystemExit(run_node(Simulator, lambda n: n.run()))


if __name__ == "__main__":
    main()
