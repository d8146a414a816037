"""``mcap replay`` on live DDS, each run inside a network namespace that has only loopback
(tests/netcheck.py): the participant binds 127.0.0.1 only unless the user names another Fast DDS
profile, ``--wait-for`` gives its documented exit code, and /tf and /tf_static are republished
from their recorded CDR (tf2_msgs built by marsdeploy_tools.msgbuild where no ROS 2 install has
it)."""

import json
import os
import re
import shutil
import sys
from pathlib import Path

import netcheck as nc
import pytest
from conftest import REQUIRE_ALL, require

require("rclpy")
require("marsdeploy_tools")

from marsdeploy_tools import mcap_cli, msgbuild  # noqa: E402
from marsdeploy_tools.recording import read_recording  # noqa: E402

from sim_core.cli import main  # noqa: E402
from sim_core.interface import contract as C  # noqa: E402
from sim_core.interface import dds  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 240.0  # one replay run, the machine busy (a recording of 7223 messages at --rate 0)


if not nc.namespaces_work():
    if REQUIRE_ALL:
        raise RuntimeError("network namespaces (unshare -n, ip) are needed for the replay tests")
    pytest.skip("no network namespace (unshare -n) here", allow_module_level=True)


def _env(**extra: str) -> dict:
    """This test's environment for a child: the checkout first on the path, no profile of the
    caller's, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in dds.PROFILE_ENVS}
    paths = [str(ROOT), str(ROOT / "tools"), *filter(None, [extra.pop("PYTHONPATH", "")])]
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    if "LD_LIBRARY_PATH" in extra:  # before the ROS wheels' own (set when this Python started)
        lib = [extra.pop("LD_LIBRARY_PATH"), env.get("LD_LIBRARY_PATH", "")]
        env["LD_LIBRARY_PATH"] = os.pathsep.join(lib).rstrip(os.pathsep)
    env.update(extra)
    return env


def run_in_namespace(argv: list[str], env: dict | None = None):
    """(exit code, stdout, stderr, every socket its process tree held while it ran)."""
    return nc.run_in_namespace(argv, env or _env(), TIMEOUT_S)


def replay_argv(path, *args) -> list[str]:
    return [sys.executable, "-m", "sim_core.cli", "mcap", "replay", str(path), *args]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    assert main(["simulate", "--mcap", str(path)]) == 0
    return path


def _profile_with_port(tmp_path: Path, name: str, port: int) -> Path:
    """The loopback profile with its metatraffic unicast locator on a fixed ``port``: a socket
    that only this profile opens."""
    text = dds.LOOPBACK_PROFILE.read_text()
    text, n = re.subn(
        r"(<metatrafficUnicastLocatorList>\s*<locator>\s*<udpv4>\s*"
        r"<address>127\.0\.0\.1</address>)",
        rf"\1<port>{port}</port>",
        text,
    )
    assert n == 1
    path = tmp_path / name
    path.write_text(text)
    return path


def test_replay_binds_loopback_only(recording):
    """Without a profile of the user's, every socket of the replay is on 127.0.0.1 (the
    default Fast DDS participant binds 0.0.0.0:7400, 7410, 7411 and more)."""
    rc, out, err, seen = run_in_namespace(replay_argv(recording, "--rate", "0", "--wait", "3"))
    assert rc == 0, err
    assert "replayed" in out
    assert any(s.proto == "udp" for s in seen), seen  # the participant was sampled
    assert nc.non_loopback(list(seen)) == [], sorted(seen)


DEFAULT_SUBSCRIBER = r"""
import os, subprocess, sys
for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
    os.environ.pop(k, None)
os.environ["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("default_profile_subscriber")
got = []
q = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(Clock, "/clock", got.append, q)
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
while p.poll() is None:
    rclpy.spin_once(node, timeout_sec=0.05)
out, err = p.communicate()
print(p.returncode, len(got))
sys.stderr.write(err)
"""


def test_a_default_profile_subscriber_receives_the_loopback_replay(recording, tmp_path):
    """A subscriber with Fast DDS's own defaults (every interface; allowed only here, in the
    namespace) gets every /clock message of the loopback-only replay."""
    script = tmp_path / "subscriber.py"
    script.write_text(DEFAULT_SUBSCRIBER)
    argv = replay_argv(recording, "--rate", "0", "--topics", C.CLOCK, "--wait-for", C.CLOCK)
    rc, out, err, _ = run_in_namespace([sys.executable, str(script), *argv, "--wait", "60"])
    assert rc == 0, err
    code, received = out.split()
    assert code == "0", err
    assert int(received) == len(read_recording(recording).of(C.CLOCK))


def test_replay_uses_the_users_profile(recording, tmp_path):
    """An exported FASTRTPS_DEFAULT_PROFILES_FILE is honoured; --dds-profile wins over it."""
    exported = _profile_with_port(tmp_path, "exported.xml", 17411)
    named = _profile_with_port(tmp_path, "named.xml", 17511)
    env = _env(**{dds.PROFILE_ENV: str(exported)})
    rc, _, err, seen = run_in_namespace(replay_argv(recording, "--rate", "0", "--wait", "2"), env)
    assert rc == 0, err
    assert 17411 in {s.port for s in seen}
    rc, _, err, seen = run_in_namespace(
        replay_argv(recording, "--rate", "0", "--wait", "2", "--dds-profile", str(named)), env
    )
    assert rc == 0, err
    ports = {s.port for s in seen}
    assert 17511 in ports and 17411 not in ports
    assert nc.non_loopback(list(seen)) == []


def test_a_bad_profile_is_refused_before_any_participant(recording, tmp_path):
    not_xml = tmp_path / "profile.xml"
    not_xml.write_text("<profiles>")  # unclosed
    rc, _, err, seen = run_in_namespace(
        replay_argv(recording, "--dds-profile", str(tmp_path / "missing.xml"))
    )
    assert rc == 2 and "--dds-profile" in err and "no such file" in err
    assert not seen
    env = _env(**{dds.PROFILE_ENV: str(not_xml)})
    rc, _, err, seen = run_in_namespace(replay_argv(recording), env)
    assert rc == 2 and dds.PROFILE_ENV in err and "XML" in err
    assert not seen


def test_wait_for_without_a_subscriber_exits_as_documented(recording, capsys):
    """The code --wait-for returns is the one its help, the module docstring and
    docs/commands.md give."""
    code = mcap_cli.EXIT_NO_SUBSCRIBER
    rc, _, err, _ = run_in_namespace(
        replay_argv(recording, "--wait-for", C.CLOCK, "--wait", "1", "--rate", "0")
    )
    assert rc == code, err
    assert "no subscriber on /clock" in err and "nothing was replayed" in err
    assert main(["mcap", "replay", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert re.findall(r"exit (\d)", text) == [str(code)] * 2  # --wait and --wait-for
    doc = " ".join(mcap_cli.__doc__.split())
    assert re.search(r"(\d) ``replay``: a ``--wait-for`` topic had no subscriber", doc)[1] == str(
        code
    )
    docs = " ".join((ROOT / "docs" / "commands.md").read_text().split())
    assert re.search(r"--wait-for TOPIC \.\.\.` holds the replay .*?\(exit (\d)", docs)[1] == str(
        code
    )
    assert "--dds-profile FILE" in docs


def test_missing_message_package_says_why_and_what_provides_it():
    why = mcap_cli._not_installed(C.TF, C.TF_TYPE)
    assert "'tf2_msgs' is not installed" in why and "marsdeploy_tools.msgbuild" in why
    assert "ROS 2 installation" in why
    other = mcap_cli._not_installed("/x", "foo_msgs/msg/Bar")
    assert "'foo_msgs' is not installed" in other and "msgbuild" not in other


# ---- /tf and /tf_static ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def tf2_msgs_env(tmp_path_factory):
    """The environment a child needs to import tf2_msgs: nothing more where it is installed
    (``make`` builds it into the venv), else a build of it into a temporary directory."""
    import importlib.util

    if importlib.util.find_spec("tf2_msgs") is not None:
        return {}
    if shutil.which("cc") is None or shutil.which("c++") is None:
        if REQUIRE_ALL:
            raise RuntimeError("tf2_msgs is not installed and no compiler can build it")
        pytest.skip("tf2_msgs is not installed and no compiler can build it")
    d = tmp_path_factory.mktemp("msgs")
    assert msgbuild.main(["--lib-dir", str(d / "lib"), "--python-dir", str(d / "py")]) == 0
    return {"PYTHONPATH": str(d / "py"), "LD_LIBRARY_PATH": str(d / "lib")}


SUBSCRIBER = r"""
import json, subprocess, sys, time
from sim_core.interface import dds
dds.use_loopback()
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage
rclpy.init()
node = rclpy.create_node("tf_check")
got = {"/tf": [], "/tf_static": []}
q = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL)
for t in got:
    node.create_subscription(TFMessage, t, lambda m, t=t: got[t].append(bytes(m)), q, raw=True)
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
hashes = set()
while p.poll() is None:
    rclpy.spin_once(node, timeout_sec=0.05)
    hashes |= {str(i.topic_type_hash) for i in node.get_publishers_info_by_topic("/tf")}
end = time.monotonic() + 1.0
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
out, err = p.communicate()
print(json.dumps({"rc": p.returncode, "out": out, "err": err, "hashes": sorted(hashes),
                  "got": {k: [b.hex() for b in v] for k, v in got.items()}}))
"""


def test_tf_is_replayed_from_the_recorded_cdr(recording, tf2_msgs_env, tmp_path):
    """A subscriber (raw) receives every recorded /tf and /tf_static message, byte for byte,
    from a publisher whose type hash is the ROS 2 tf2_msgs package's."""
    script = tmp_path / "subscriber.py"
    script.write_text(SUBSCRIBER)
    argv = replay_argv(recording, "--rate", "0", "--topics", C.TF, C.TF_STATIC)
    argv += ["--wait-for", C.TF, C.TF_STATIC, "--wait", "60"]
    rc, out, err, seen = run_in_namespace(
        [sys.executable, str(script), *argv], _env(**tf2_msgs_env)
    )
    assert rc == 0, err
    d = json.loads(out)
    assert d["rc"] == 0, d["err"]
    assert "not replayed" not in d["err"]
    assert d["hashes"] == [msgbuild.KNOWN_HASHES[C.TF_TYPE]]
    rec = read_recording(recording)
    for topic in (C.TF, C.TF_STATIC):
        recorded = [m.data.hex() for m in sorted(rec.of(topic), key=lambda m: m.log_ns)]
        assert len(recorded) >= 1
        assert d["got"][topic] == recorded, topic
    assert nc.non_loopback(list(seen)) == []
