"""marsdeploy_tools.msgbuild: a message package built from its definition has the ROS 2 package's
type hash, or nothing is installed (the DDS round trip is in test_replay.py)."""

import pytest
from conftest import require

require("rosidl_generator_py")
msgbuild = require("marsdeploy_tools.msgbuild")

from sim_core.interface import contract as C  # noqa: E402


def test_known_types_are_the_embedded_definitions():
    assert msgbuild.buildable(C.TF_TYPE)
    assert msgbuild.packages() == {"tf2_msgs": [C.TF_TYPE]}
    assert C.TF_TYPE in msgbuild.KNOWN_HASHES


def test_a_hash_other_than_the_ros_packages_installs_nothing(tmp_path, monkeypatch):
    """The generated type hash is checked against the ROS 2 package's before anything is
    compiled or installed (a changed definition would not match a full install's nodes)."""
    monkeypatch.setitem(msgbuild.KNOWN_HASHES, C.TF_TYPE, "RIHS01_" + "0" * 64)
    monkeypatch.setattr(msgbuild, "_importable_elsewhere", lambda package: False)
    lib, py = tmp_path / "lib", tmp_path / "py"
    with pytest.raises(msgbuild.BuildError, match="type hash RIHS01_e369d0f0"):
        msgbuild.build_missing(lib, py)
    assert not lib.exists() and not py.exists()
