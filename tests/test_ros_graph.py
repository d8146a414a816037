"""The ROS 2 graph: colcon build, a recorded deployment against sim_core, FSIL faults, the monitor's
stall detection, parameter validation and the MCAP recorder's guarantees.

Every test runs its graph on loopback only (the shipped Fast DDS profile) and its own domain ID.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import GRAPH_MARGIN_TOL, fresh_domain, require

rclpy = require("rclpy")
require("marsdeploy_ros")

from marsdeploy_ros import qos as Q  # noqa: E402
from marsdeploy_ros.graph import dds_environment, run_graph  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from sim_core import build_model, load_config, simulate  # noqa: E402
from sim_core.interface import contract as C  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NODES = ("simulator", "release_sequencer", "monitor", "recorder")


def domain() -> int:
    """A fresh ROS_DOMAIN_ID per test."""
    return fresh_domain()


# the graph's margins against simulate's (conftest.GRAPH_MARGIN_TOL: the same numbers)
TOL = dict.fromkeys(("load_factor", "hinge_moment", "wing_bending"), GRAPH_MARGIN_TOL)


@pytest.fixture(scope="module")
def nominal_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("graph")
    rec = d / "nominal.mcap"
    v = run_graph(record=str(rec), rtf=0.0, domain_id=domain(), timeout=240, log_dir=str(d))
    return v, rec


def test_colcon_build_puts_executables_where_ros2_run_looks(tmp_path):
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    if not Path(colcon).exists():
        pytest.skip("colcon not installed")
    # a copy of the package in a workspace of one's own, as a ROS user puts it (symlinks kept,
    # as cp -r does): nothing in it may point outside it
    src = tmp_path / "my_ws" / "src"
    for name in ("marsdeploy_ros", "marsdeploy_fsw"):
        pkg = ROOT / "ros2_ws" / "src" / name
        for link in (p for p in pkg.rglob("*") if p.is_symlink()):
            assert link.resolve().is_relative_to(pkg.resolve()), f"{link} points out of {name}"
        shutil.copytree(pkg, src / name, symlinks=True, ignore=shutil.ignore_patterns("*.egg-info"))
    out = subprocess.run(
        [
            colcon,
            "build",
            "--base-paths",
            str(src),
            "--build-base",
            str(tmp_path / "build"),
            "--install-base",
            str(tmp_path / "install"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    lib = tmp_path / "install" / "marsdeploy_ros" / "lib" / "marsdeploy_ros"
    for exe in NODES:
        assert os.access(lib / exe, os.X_OK), exe
    share = tmp_path / "install" / "marsdeploy_ros" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "marsdeploy_ros").exists()
    assert (share / "marsdeploy_ros" / "launch" / "deployment_launch.py").exists()
    assert (share / "marsdeploy_ros" / "config" / "deployment.yaml").exists()
    # the launch file's default Fast DDS profile: the loopback one of the installed sim_core
    from sim_core.interface.dds import LOOPBACK_PROFILE

    launch = (share / "marsdeploy_ros" / "launch" / "deployment_launch.py").read_text()
    assert "LOOPBACK_PROFILE" in launch and LOOPBACK_PROFILE.is_file()
    site = tmp_path / "install" / "marsdeploy_ros" / "lib"
    assert list(site.glob("python3*/site-packages/marsdeploy_ros/data/foxglove_layout.json"))
    # the external flight software's client, with its own loopback profile
    fsw = tmp_path / "install" / "marsdeploy_fsw"
    assert (
        fsw / "share" / "ament_index" / "resource_index" / "packages" / "marsdeploy_fsw"
    ).exists()
    assert list(fsw.glob("lib/python3*/site-packages/marsdeploy_fsw/fastdds_loopback.xml"))


def _agrees_with_simulate(v, cfg):
    """The graph's verdict is simulate's on the same configuration: the same status, release and
    lock times; the margins within TOL of simulate's, from every integrator step."""
    ref = simulate(cfg).evaluation
    assert v["status"] == ref.status
    d = cfg.deployment
    assert v["release_time"] == {"right": d.T_SR, "left": d.T_SL}  # as scheduled, not a step late
    for w in ("left", "right"):
        assert v["lock_time"][w] == pytest.approx(ref.lock_time[w], abs=1e-9), w
    for k in TOL:
        assert v["margins"][k] == pytest.approx(ref.margins[k], abs=TOL[k]), k


def test_graph_verdict_agrees_with_simulate(nominal_run):
    v, _ = nominal_run
    _agrees_with_simulate(v, load_config())
    assert v["config"]["agree"] is True


@pytest.mark.parametrize("how", ["set", "config"])
def test_one_configuration_reaches_every_node(how, tmp_path, capsys):
    """--set and --config change what every node runs, the sequencer included; the graph's JSON
    names the configuration all of them confirmed, and agrees with simulate's."""
    from sim_core.cli import main
    from sim_core.config import config_hash

    if how == "set":
        args = ["--set", "deployment.T_SR=0.5"]
    else:
        f = tmp_path / "late.yaml"
        f.write_text("deployment:\n  T_SR: 0.5\n")
        args = ["--config", str(f)]
    code = main(
        [
            "graph",
            *args,
            "--json",
            "--domain-id",
            str(domain()),
            "--timeout",
            "240",
            "--logs",
            str(tmp_path / "logs"),
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    v = json.loads(out.out)
    cfg = load_config(overrides={"deployment.T_SR": 0.5})
    assert v["release_time"]["right"] == 0.5
    assert v["graph"]["config_hash"] == config_hash(cfg)
    assert v["config"]["confirmed"] == dict.fromkeys(
        ("monitor", "release_sequencer", "simulator"), config_hash(cfg)
    )
    _agrees_with_simulate(v, cfg)
    # simulate --json of the same configuration: the same status and lock times
    assert main(["simulate", *args, "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == v["status"]
    for w in ("left", "right"):
        assert s["lock_time"][w] == pytest.approx(v["lock_time"][w], abs=1e-9)


def test_a_node_on_another_configuration_fails_the_run(tmp_path):
    """A sequencer given its own T_SR (a shorthand only it gets) runs another scenario: the
    monitor sees its configuration report differ and the graph refuses the verdict."""
    from marsdeploy_ros.graph import GraphError

    with pytest.raises(GraphError, match="release_sequencer") as exc:
        run_graph(
            rtf=0.0,
            domain_id=domain(),
            timeout=240,
            log_dir=str(tmp_path),
            extra={"release_sequencer": {"T_SR": 0.7}},
        )
    assert "T_SR 0.7" in str(exc.value)
    verdict = json.loads((tmp_path / "verdict.json").read_text())
    assert verdict["config"]["agree"] is False
    assert verdict["release_time"]["right"] == pytest.approx(0.7)


def _mcap_summary(path):
    with open(path, "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        s = r.get_summary()
        header = r.get_header()
        meta = list(r.iter_metadata())
        counts = {}
        decoded = {}
        for _schema, channel, _message, ros in r.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            decoded.setdefault(channel.topic, ros)
    return header, s, meta, counts, decoded


def test_recording_is_a_ros2_bag(nominal_run):
    v, rec = nominal_run
    header, s, meta, _counts, decoded = _mcap_summary(rec)
    assert header.profile == "ros2"
    types = dict(C.TOPIC_TYPES)  # the graph's topics and the recorder's derived /tf, /tf_static
    for ch in s.channels.values():
        schema = s.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr"
        assert schema.encoding == "ros2msg"
        assert schema.name == types[ch.topic]  # pkg/msg/Type
        assert "offered_qos_profiles" in ch.metadata
        qos = ch.metadata["offered_qos_profiles"]
        assert "reliability: reliable" in qos
    geometry = next(c for c in s.channels.values() if c.topic == C.GEOMETRY)  # latched
    assert "durability: transient_local" in geometry.metadata["offered_qos_profiles"]
    odom = next(s.schemas[c.schema_id] for c in s.channels.values() if c.topic == C.ODOM["A"])
    text = odom.data.decode()
    assert "=" * 80 + "\nMSG: std_msgs/Header" in text
    assert "MSG: geometry_msgs/PoseWithCovariance" in text
    bag = next(m for m in meta if m.name == "rosbag2")
    assert (
        "serialized_metadata" in bag.metadata
        and "ros_distro: jazzy" in bag.metadata["serialized_metadata"]
    )
    # decodable, and the right physics in it
    assert decoded[C.ODOM["A"]].child_frame_id == "A"
    assert list(decoded[C.LOADS].name) == list(C.LOAD_NAMES)
    verdict = json.loads(decoded[C.VERDICT].data)
    assert verdict["status"] == v["status"]


def test_recording_shows_the_aircraft(nominal_run):
    """The simulator's latched geometry is recorded once; the recorder adds /tf_static once and
    one /tf per sample whose poses are that sample's recorded odometry (the i-th /tf is the i-th
    sample), stamped with its log time (Foxglove looks transforms up at its playback time)."""
    from mcap.reader import make_reader

    _, rec = nominal_run
    msgs: dict[str, list] = {}
    with open(rec, "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _s, ch, m, ros in r.iter_decoded_messages(log_time_order=True):
            if ch.topic in (C.GEOMETRY, C.TF, C.TF_STATIC, *C.ODOM.values()):
                msgs.setdefault(ch.topic, []).append((m.log_time, ros))
    assert len(msgs[C.GEOMETRY]) == 1 and len(msgs[C.TF_STATIC]) == 1
    markers = msgs[C.GEOMETRY][0][1].markers
    model = build_model(load_config())
    assert len([m for m in markers if m.type == 1]) == len(model.plate_names)
    assert all(m.frame_locked and m.header.frame_id in C.BODY_FRAMES for m in markers)
    static = {t.child_frame_id: t.header.frame_id for t in msgs[C.TF_STATIC][0][1].transforms}
    assert static == {C.FRAME_INERTIAL: C.FRAME_WORLD, C.FRAME_BASE_LINK: "A"}
    n = len(msgs[C.ODOM["A"]])
    assert len(msgs[C.TF]) == n > 600
    by_stamp = {
        b: {(o.header.stamp.sec, o.header.stamp.nanosec): o for _, o in msgs[C.ODOM[b]]}
        for b in C.BODY_FRAMES
    }
    for (log_tf, tf), (_, odom_a) in zip(msgs[C.TF], msgs[C.ODOM["A"]], strict=True):
        key = (odom_a.header.stamp.sec, odom_a.header.stamp.nanosec)
        assert [t.child_frame_id for t in tf.transforms] == list(C.BODY_FRAMES)
        for t in tf.transforms:
            assert t.header.frame_id == C.FRAME_INERTIAL
            assert t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec == log_tf
            pose = by_stamp[t.child_frame_id][key].pose.pose
            assert (t.transform.translation.x, t.transform.rotation.w) == (
                pose.position.x,
                pose.orientation.w,
            )


def test_no_message_lost(nominal_run):
    v, rec = nominal_run
    _, _, _, counts, _ = _mcap_summary(rec)
    published = v["published"]  # what the simulator counted
    assert published[C.CLOCK] > 600
    for topic, n in published.items():
        assert counts.get(topic, 0) == n, topic
    assert counts[C.VERDICT] == 1
    assert published[C.GEOMETRY] == counts[C.GEOMETRY] == 1
    assert counts[C.RELEASE["left"]] == 1 and counts[C.RELEASE["right"]] == 1
    assert counts[C.DIAGNOSTICS] == v["diagnostics_published"]


@pytest.mark.parametrize(
    ("fault", "reason"),
    [("both_at_once", "wing contact"), ("never_right", "right wing not locked")],
)
def test_faulty_sequencer_is_caught(fault, reason, tmp_path):
    v = run_graph(rtf=0.0, fault=fault, domain_id=domain(), timeout=240, log_dir=str(tmp_path))
    assert v["status"] == "failure"
    assert reason in v["failure_reason"]


def _launch(module, params, env, log):
    cmd = [
        sys.executable,
        "-m",
        module,
        "--ros-args",
        *[a for p in params for a in ("-p", p)],
    ]
    return subprocess.Popen(cmd, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)


def test_monitor_flags_a_stalled_simulator(tmp_path):
    env = dds_environment(domain())
    mon = _launch(
        "marsdeploy_ros.monitor_node",
        ["stall_timeout:=0.5", "diagnostics_every:=1"],
        env,
        tmp_path / "monitor.log",
    )
    # the right wing far after the data stops (the bound of deployment.T_SR: 30 s)
    seq = _launch("marsdeploy_ros.sequencer_node", ["T_SR:=25.0"], env, tmp_path / "seq.log")
    sim = _launch(
        "marsdeploy_ros.simulator_node",
        ["real_time_factor:=1.0", "wait_for:=['monitor','release_sequencer']"],
        env,
        tmp_path / "sim.log",
    )
    try:
        deadline = time.time() + 60
        while time.time() < deadline and "F=" not in (tmp_path / "sim.log").read_text():
            time.sleep(0.1)
        time.sleep(1.0)
        sim.send_signal(signal.SIGSTOP)  # the simulator freezes mid-run
        deadline = time.time() + 20
        while time.time() < deadline and "stalled" not in (tmp_path / "monitor.log").read_text():
            time.sleep(0.1)
        assert "simulator stalled" in (tmp_path / "monitor.log").read_text()
    finally:
        sim.send_signal(signal.SIGCONT)
        for p in (sim, seq, mon):
            p.send_signal(signal.SIGINT)
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.parametrize(
    ("module", "param", "needle"),
    [
        ("marsdeploy_ros.simulator_node", "real_time_factor:=-1.0", "real_time_factor"),
        ("marsdeploy_ros.simulator_node", "rate_hz:=0.0", "rate_hz"),
        ("marsdeploy_ros.simulator_node", "overrides:=['gust.speed_mps=fast']", "gust.speed_mps"),
        ("marsdeploy_ros.simulator_node", "F:=-0.5", "F"),
        (
            "marsdeploy_ros.sequencer_node",
            "overrides:=['flight_software.sequencer=nope']",
            "flight_software.sequencer",
        ),
        ("marsdeploy_ros.sequencer_node", "T_SR:=-1.0", "T_SR"),
        ("marsdeploy_ros.monitor_node", "stall_timeout:=0.0", "stall_timeout"),
        ("marsdeploy_ros.recorder_node", "output:=/nonexistent/dir/x.mcap", "output"),
    ],
)
def test_bad_parameter_is_a_clear_error(module, param, needle):
    env = dds_environment(domain())
    out = subprocess.run(
        [sys.executable, "-m", module, "--ros-args", "-p", param],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert needle in out.stderr


def _recorder_with_traffic(tmp_path, n_msgs):
    """A recorder and a publisher of n_msgs Headers on a new topic; returns (proc, path)."""
    from rclpy.node import Node
    from std_msgs.msg import Header

    env = dds_environment(domain())
    path = tmp_path / "rec.mcap"
    rec = _launch(
        "marsdeploy_ros.recorder_node",
        [f"output:={path}", "chunk_size:=4096"],
        env,
        tmp_path / "rec.log",
    )
    os.environ.update(
        {
            k: env[k]
            for k in ("ROS_DOMAIN_ID", "FASTRTPS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")
        }
    )
    rclpy.init()
    node = Node("test_publisher")
    pub = node.create_publisher(Header, C.CLOCK.replace("clock", "test_topic"), Q.STREAM)
    from rosgraph_msgs.msg import Clock

    clock = node.create_publisher(Clock, C.CLOCK, Q.STREAM)
    deadline = time.time() + 60
    while clock.get_subscription_count() < 1 and time.time() < deadline:
        time.sleep(0.05)
    for i in range(n_msgs):
        clock.publish(Clock())
        pub.publish(Header(frame_id=f"m{i}"))
    clock.wait_for_all_acked()
    time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()
    return rec, path


def test_recorder_sigterm_closes_the_file(tmp_path):
    rec, path = _recorder_with_traffic(tmp_path, 300)
    rec.send_signal(signal.SIGTERM)
    assert rec.wait(30) == 0
    _, _s, meta, counts, _ = _mcap_summary(path)
    assert counts[C.CLOCK] == 300
    assert any(m.name == "rosbag2" for m in meta)


def test_recorder_sigkill_leaves_readable_chunks(tmp_path):
    rec, path = _recorder_with_traffic(tmp_path, 2000)
    # let the recorder catch up (its file stops growing), then kill it mid-chunk
    size, stable_since = -1, time.time()
    deadline = time.time() + 60
    while time.time() < deadline and time.time() - stable_since < 1.0:
        now = path.stat().st_size
        if now != size:
            size, stable_since = now, time.time()
        time.sleep(0.1)
    rec.send_signal(signal.SIGKILL)
    rec.wait(30)
    n = 0
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh, skip_magic=False).records:
                if type(record).__name__ == "Message":
                    n += 1
        except Exception:  # the unfinished tail
            pass
    assert n > 1000  # every complete chunk is there


def test_graph_recording_evaluates_to_the_monitors_verdict(nominal_run, capsys):
    from sim_core.cli import main

    _, rec = nominal_run
    assert main(["mcap", "evaluate", str(rec)]) == 0
    assert "matches the recorded verdict" in capsys.readouterr().out


def test_replay_into_a_live_monitor_gives_the_same_verdict(nominal_run, tmp_path):
    from marsdeploy_tools.mcap_cli import replay
    from marsdeploy_tools.recording import read_recording

    v, rec = nominal_run
    env = dds_environment(domain())
    verdict_file = tmp_path / "verdict.json"
    mon = _launch(
        "marsdeploy_ros.monitor_node",
        [f"verdict_file:={verdict_file}"],
        env,
        tmp_path / "monitor.log",
    )
    os.environ.update(
        {
            k: env[k]
            for k in ("ROS_DOMAIN_ID", "FASTRTPS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")
        }
    )
    try:
        counts = replay(
            read_recording(rec),
            rate=1.0,
            wait_s=60.0,
            linger_s=1.0,
            wait_for=[C.LOADS, C.EVENTS, *C.RELEASE_APPLIED.values()],
        )
        assert counts[C.LOADS] == v["published"][C.LOADS]
        assert C.VERDICT not in counts  # the live monitor makes its own
        mon.wait(60)
    finally:
        if mon.poll() is None:
            mon.kill()
    replayed = json.loads(verdict_file.read_text())
    assert replayed["status"] == v["status"]
    assert replayed["margins"] == v["margins"]
    assert replayed["lock_time"] == v["lock_time"]


_COUNTING_SUBSCRIBER = """
import sys, time, rclpy
from sensor_msgs.msg import JointState
from marsdeploy_ros import qos as Q
from sim_core.interface import contract as C
rclpy.init()
node = rclpy.create_node("counting_subscriber")
got = []
node.create_subscription(JointState, C.LOADS, lambda m: got.append(m), Q.STREAM)
deadline = time.monotonic() + float(sys.argv[2])
while time.monotonic() < deadline and len(got) < int(sys.argv[1]):
    rclpy.spin_once(node, timeout_sec=0.05)
print(len(got), flush=True)
"""


def test_replay_waits_for_a_named_subscriber(tmp_path, capsys):
    """--wait-for holds the replay until the named topic has a subscriber (a real one, in its own
    process, started late), which then receives every recorded sample; with none, exit 4."""
    from sim_core.cli import main

    rec = tmp_path / "run.mcap"
    assert main(["simulate", "--mcap", str(rec)]) == 0
    capsys.readouterr()
    env = dds_environment(domain())
    os.environ.update(
        {
            k: env[k]
            for k in ("ROS_DOMAIN_ID", "FASTRTPS_DEFAULT_PROFILES_FILE", "RMW_IMPLEMENTATION")
        }
    )
    t0 = time.monotonic()
    assert (
        main(["mcap", "replay", str(rec), "--rate", "0", "--wait", "1.5", "--wait-for", C.LOADS])
        == 5
    )
    assert 1.4 < time.monotonic() - t0 < 30
    assert f"no subscriber on {C.LOADS} within 1.5 s" in capsys.readouterr().err
    n_loads = 601
    sub = subprocess.Popen(
        [sys.executable, "-c", _COUNTING_SUBSCRIBER, str(n_loads), "120"],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert (
            main(["mcap", "replay", str(rec), "--rate", "0", "--wait", "60", "--wait-for", C.LOADS])
            == 0
        )
        out, _ = sub.communicate(timeout=120)
    finally:
        if sub.poll() is None:
            sub.kill()
    assert int(out.strip()) == n_loads
    assert main(["mcap", "replay", str(rec), "--wait-for", "/not/recorded"]) == 2
    assert "not among the replayed topics" in capsys.readouterr().err
