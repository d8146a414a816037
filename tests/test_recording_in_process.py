"""Recording in the simulator's process: the same MCAP files as the recorder node's.

The simulator writes its own messages as it publishes them (``marsdeploy_ros.recording``) and
takes only the other nodes' few through subscriptions; the recorder node, kept for that purpose
(``recorder_node``), receives every sample over DDS. The two ways give, scenario by scenario,
the same channels (topic, type, schema, encoding, offered QoS), the same number of messages on
each, and the same messages: byte for byte, except what differs between any two runs (the run id
in the JSON topics, wall times, the transforms' stamps, which are the log times), and the node
reports in the order they arrived. Each file is in log-time order. A recording that cannot be
written ends its scenario as the error ``recording``, and the suite goes on; a single run's is a
parameter error. ``mars-deploy graph --recorder-node`` without ``--record`` is exit 2.
"""

import json
from collections import Counter
from pathlib import Path

import pytest
import yaml
from conftest import require

require("rclpy")
require("marsdeploy_ros")

from marsdeploy_ros.fsil import load_suite, run_suite  # noqa: E402
from marsdeploy_ros.fsil_executors.graph import GraphExecutor  # noqa: E402
from marsdeploy_ros.graph import GraphError, run_graph  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from sim_core import load_config  # noqa: E402
from sim_core.interface import contract as C  # noqa: E402
from sim_core.interface import names as N  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "examples" / "fsil_suite.yaml"
# the nominal design point, a scenario whose flight software reads the sensors, one with a
# release fault (a wing nobody commands), one with a sensor fault (the sensor streams differ)
SCENARIOS = ("nominal", "closed_loop", "fault_never_right", "closed_loop_encoder_dropout")
JSON_TOPICS = (C.EVENTS, C.VERDICT, C.NODE_CONFIG)
VARYING_KEYS = (C.RUN_KEY, "wall_time")  # differ between any two runs of a scenario
ARRIVAL_ORDER = (C.NODE_CONFIG,)  # several nodes publish it: the order is their arrival


def read(path: str) -> tuple[dict, dict, list[int], dict]:
    """(topic -> (type, schema text, message encoding, the distinct offered QoS profiles)),
    (topic -> message bytes in file order), every message's log time in file order, and
    (topic -> its messages' decoder, by the file's schema)."""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        channels, decoders = {}, {}
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            distinct = {json.dumps(p, sort_keys=True) for p in profiles}
            channels[ch.topic] = (schema.name, schema.data, ch.message_encoding, distinct)
            decoders[ch.topic] = DecoderFactory().decoder_for(ch.message_encoding, schema)
        messages: dict[str, list[bytes]] = {}
        times = []
        for _, ch, m in reader.iter_messages(log_time_order=False):
            messages.setdefault(ch.topic, []).append(m.data)
            times.append(m.log_time)
    return channels, messages, times, decoders


def first_log_times(path: str) -> dict[str, int]:
    """Each topic's first log time, ns."""
    first: dict[str, int] = {}
    with open(path, "rb") as fh:
        for _, ch, m in make_reader(fh).iter_messages():
            first.setdefault(ch.topic, m.log_time)
    return first


def comparable(topic: str, data: bytes, decode):
    """What of one message must agree between two runs of the same scenario."""
    if topic in JSON_TOPICS:
        d = json.loads(decode(data).data)
        return json.dumps({k: v for k, v in d.items() if k not in VARYING_KEYS}, sort_keys=True)
    if topic == C.TF:  # each transform's stamp is its log time
        return [
            (t.header.frame_id, t.child_frame_id, repr(t.transform))
            for t in decode(data).transforms
        ]
    return data  # byte for byte


def assert_same_recording(a: str, b: str) -> None:
    ch_a, msg_a, times_a, dec = read(a)
    ch_b, msg_b, times_b, _ = read(b)
    assert ch_a == ch_b, (a, set(ch_a) ^ set(ch_b))
    for path, times in ((a, times_a), (b, times_b)):
        assert times == sorted(times), "a recording out of log-time order"
        # an answer is logged after what it answers: the first grant after the first /clock
        t = first_log_times(path)
        assert t[C.CLOCK] < t[C.FSW_HEARTBEAT], path
    for topic in ch_a:
        got = [comparable(topic, d, dec[topic]) for d in msg_a.get(topic, [])]
        want = [comparable(topic, d, dec[topic]) for d in msg_b.get(topic, [])]
        assert len(got) == len(want), (a, topic, len(got), len(want))
        if topic in ARRIVAL_ORDER:
            got, want = sorted(got), sorted(want)
        assert got == want, (a, topic)


@pytest.fixture(scope="module")
def both_ways(tmp_path_factory):
    """The scenarios recorded by the simulator and by the recorder node, one graph each."""
    d = tmp_path_factory.mktemp("rec")
    scenarios = [sc for sc in load_suite(SUITE) if sc.name in SCENARIOS]
    assert sorted(sc.name for sc in scenarios) == sorted(SCENARIOS)
    reports = {}
    for way, recorder_node in (("simulator", False), ("node", True)):
        reports[way] = run_suite(
            scenarios,
            load_config(),
            record_dir=str(d / way),
            log_dir=str(d / f"logs-{way}"),
            executor=GraphExecutor(domain_id=None, recorder_node=recorder_node),
        )
    return reports


def test_the_simulator_records_what_the_recorder_node_recorded(both_ways):
    mine, theirs = both_ways["simulator"].results, both_ways["node"].results
    assert [r["status"] for r in mine] == [r["status"] for r in theirs]
    assert all(r["error"] is None for r in mine + theirs), [r["error"] for r in mine + theirs]
    for r, s in zip(mine, theirs, strict=True):
        assert_same_recording(r["recording"], s["recording"])
        counts = Counter(read(r["recording"])[1].keys())
        assert C.SCENARIO not in counts and C.RECORDER_STATUS not in counts


def test_every_message_the_simulator_counted_is_in_its_recording(both_ways):
    for r in both_ways["simulator"].results:
        _, messages, _, _ = read(r["recording"])
        v = r["verdict"]
        for topic, n in v["published"].items():
            assert len(messages.get(topic, [])) == n, (r["name"], topic)
        assert len(messages[C.DIAGNOSTICS]) == v["diagnostics_published"], r["name"]
        assert len(messages[C.TF]) == len(messages[C.CLOCK]) == len(messages[C.ODOM["A"]])
        assert len(messages[C.VERDICT]) == 1
        for wing, t in v["release_time"].items():  # the commanded wings' commands are in
            if wing in (v.get("commanded") or []):
                assert len(messages[C.RELEASE[wing]]) == 1, (r["name"], wing, t)
        # the recorder node is not in the graph when the simulator records
        assert not (Path(r["logs"]) / "recorder.log").exists()


def test_a_single_graph_run_is_recorded_the_same_both_ways(tmp_path):
    files = {}
    for way, recorder_node in (("simulator", False), ("node", True)):
        files[way] = str(tmp_path / f"{way}.mcap")
        v = run_graph(record=files[way], domain_id=None, recorder_node=recorder_node, timeout=120)
        assert v["graph"]["recording"] == files[way]
        assert ("recorder" in v["graph"]["exit_codes"]) == recorder_node
    assert_same_recording(files["simulator"], files["node"])


def test_an_unwritable_recording_is_the_scenario_error_recording(tmp_path):
    scenarios = [sc for sc in load_suite(SUITE) if sc.name in ("nominal", "t_sr_0.0")]
    rec = tmp_path / "rec"
    (rec / f"000-{scenarios[0].name}.mcap").mkdir(parents=True)  # a folder where the file goes
    rep = run_suite(
        scenarios,
        load_config(),
        record_dir=str(rec),
        log_dir=str(tmp_path / "logs"),
        executor=GraphExecutor(domain_id=None),
    )
    first, second = rep.results
    assert first["error"]["kind"] == N.RECORDING, first["error"]
    assert "cannot record the scenario" in first["error"]["text"]
    assert second["error"] is None and second["met"], second
    assert_same_channels_as_contract(second["recording"])


def assert_same_channels_as_contract(path: str) -> None:
    channels, *_ = read(path)
    for topic, (type_name, *_rest) in channels.items():
        assert C.TOPIC_TYPES[topic] == type_name, topic


def test_an_unwritable_single_run_recording_is_a_parameter_error(tmp_path):
    bad = tmp_path / "a-folder.mcap"
    bad.mkdir()
    with pytest.raises(GraphError, match="record"):
        run_graph(record=str(bad), domain_id=None, timeout=60)


def test_recorder_node_without_record_is_exit_2(capsys):
    from sim_core.cli import main

    assert main(["graph", "--recorder-node"]) == 2
    assert "--recorder-node" in capsys.readouterr().err


def test_a_write_that_fails_gives_the_file_up_and_says_so(tmp_path):
    """A full disk in the middle of a recording: RecordingError naming the file, nothing more
    written, a second close harmless; the chunks written before it stay readable."""
    from marsdeploy_ros.recording import Recording

    from sim_core.interface.mcap_writer import RecordingError

    class Log:
        def info(self, _text):
            pass

        warn = error = info

    path = tmp_path / "r.mcap"
    rec = Recording(str(path), chunk_size=1024, deferred=True)
    for _ in range(200):  # several chunks
        rec.write_batch([(C.CLOCK, bytes(12))], lambda t: lambda: [])
    rec.flush()
    written = path.stat().st_size

    def full(_data):
        raise OSError(28, "No space left on device")

    rec.writer._fh.write = full
    for _ in range(200):
        rec.write_batch([(C.CLOCK, bytes(12))], lambda t: lambda: [])
    with pytest.raises(RecordingError, match=r"r\.mcap.*No space left"):
        rec.flush()
    assert rec.closed
    rec.write(C.CLOCK, bytes(12))  # ignored
    rec.close(Log())  # harmless
    assert path.stat().st_size == written
    from sim_core.interface.mcap_reader import read_recording

    assert len(read_recording(path, decode=False).messages) > 0


def test_another_runs_report_is_dropped_not_held():
    """classify: a node report of another run is DROP (never held for a later scenario); one of
    this run for another scenario LATER; a release command answering an earlier scenario DROP."""
    from marsdeploy_ros.recording import DROP, LATER, RECORD, classify
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header, String

    from sim_core.interface import messages as M

    mine = lambda d, _t: d.get(C.RUN_KEY) == "r1"  # noqa: E731

    def report(run, scenario):
        return serialize_message(String(data=json.dumps({C.RUN_KEY: run, "scenario": scenario})))

    assert classify(C.NODE_CONFIG, report("r2", "b"), mine, True, "a", 0) == DROP
    assert classify(C.NODE_CONFIG, report("r1", "b"), mine, True, "a", 0) == LATER
    assert classify(C.NODE_CONFIG, report("r1", "a"), mine, True, "a", 0) == RECORD
    old = serialize_message(Header(frame_id=M.scenario_frame("left", 0)))
    assert classify(C.RELEASE["left"], old, mine, True, "b", 1) == DROP
    assert classify(C.RELEASE["left"], old, mine, True, "a", 0) == RECORD
