"""Every DDS participant of the graph commands stays on loopback: `mars-deploy graph` (recorded
through the recorder node: all four nodes), `mars-deploy fsil` with an external flight software (examples/
external_sequencer.py), a node run by hand (as `ros2 run` starts it) and the external example run
by hand, each inside a network namespace that has only loopback (tests/netcheck.py): the test
lists every socket of the whole process tree while it runs and fails on a wildcard or an address
off loopback. `--dds-profile` is the explicit way out (checked the same way: a user profile that
binds every interface shows up). `mcap replay`: tests/test_replay.py.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import netcheck as nc
import pytest
from conftest import REQUIRE_ALL, require

require("rclpy")
require("marsdeploy_ros")

from sim_core.interface import dds  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 300.0  # s: one graph command in the namespace, the machine busy

if not nc.namespaces_work():
    if REQUIRE_ALL:
        raise RuntimeError("network namespaces (unshare -n, ip) are needed for the loopback tests")
    pytest.skip("no network namespace (unshare -n) here", allow_module_level=True)


def _env() -> dict:
    """No profile or domain of the caller's: the commands' own choices are tested."""
    drop = (*dds.PROFILE_ENVS, "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")
    return {k: v for k, v in os.environ.items() if k not in drop}


def _mars_deploy(*args) -> list[str]:
    return [sys.executable, "-m", "sim_core.cli", *args]


def _assert_loopback(seen: set, what: str) -> None:
    assert seen, f"{what}: no socket seen (the sampling missed the run)"
    bad = nc.non_loopback(sorted(seen))
    assert not bad, f"{what} bound off loopback: {bad}"


def test_graph_binds_loopback_only(tmp_path):
    code, out, err, seen = nc.run_in_namespace(
        _mars_deploy("graph", "--record", str(tmp_path / "r.mcap"), "--recorder-node"),
        _env(),
        TIMEOUT_S,
        tmp_path,
    )
    assert code == 0, out + err
    assert len({s.pid for s in seen}) >= 4  # the four nodes each held sockets
    _assert_loopback(seen, "graph")


def test_fsil_with_an_external_flight_software_binds_loopback_only(tmp_path):
    suite = tmp_path / "s.yaml"
    suite.write_text("scenarios:\n  - {name: a}\n  - {name: b, config: {deployment.T_SR: 2.0}}\n")
    cmd = f"{sys.executable} {ROOT / 'examples' / 'external_sequencer.py'}"
    code, out, err, seen = nc.run_in_namespace(
        _mars_deploy("fsil", str(suite), "--sequencer-cmd", cmd), _env(), TIMEOUT_S, tmp_path
    )
    assert code == 0, out + err
    _assert_loopback(seen, "fsil --sequencer-cmd")


@pytest.mark.parametrize(
    "argv",
    [
        [sys.executable, "-m", "marsdeploy_ros.monitor_node"],  # as `ros2 run` starts it
        [sys.executable, str(ROOT / "examples" / "external_sequencer.py")],
    ],
    ids=["node", "external_example"],
)
def test_a_participant_started_by_hand_binds_loopback_only(argv, tmp_path):
    """No profile in the environment: the node takes the shipped one itself (common.run_node),
    the example the repository's copy."""
    p = subprocess.Popen(
        [*nc.NAMESPACE, *argv],
        env={**_env(), "ROS_DOMAIN_ID": "7"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
        start_new_session=True,
    )
    seen: set = set()
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and p.poll() is None:
        seen.update(nc.sockets_of_tree(p.pid))
        if len(seen) >= 3:  # the participant is up: discovery, user traffic, its own
            time.sleep(1.0)
            seen.update(nc.sockets_of_tree(p.pid))
            break
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGINT)
    p.wait(30)
    _assert_loopback(seen, " ".join(argv[-1:]))


def test_dds_profile_is_the_way_off_loopback(tmp_path):
    """--dds-profile FILE is used as given: a profile with Fast DDS's default transports binds
    the wildcard address (harmless here: the namespace has nothing but loopback)."""
    profile = tmp_path / "open.xml"
    profile.write_text(
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        '  <participant profile_name="open" is_default_profile="true"><rtps/></participant>\n'
        "</profiles>\n"
    )
    code, out, err, seen = nc.run_in_namespace(
        _mars_deploy("graph", "--dds-profile", str(profile)), _env(), TIMEOUT_S, tmp_path
    )
    assert code == 0, out + err
    assert nc.non_loopback(sorted(seen)), "the user's profile was not used"
