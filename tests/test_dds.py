"""sim_core.interface.dds: a run's domain lease (a domain another participant uses is refused
when asked for and skipped when drawn; one lease per domain at a time; released with the
process), the RTPS port arithmetic it probes, and the profile choice."""

import random
import socket
import subprocess
import sys

import pytest

from sim_core.interface import dds


class _Participant:
    """UDP sockets where a DDS participant of ``domain`` takes its pair of unicast ports."""

    def __init__(self, domain: int, pair: bool = True):
        u = dds.port_base(domain) + dds.UNICAST_OFFSET
        self.socks = []
        for port in (u, u + 1) if pair else (u,):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", port))
            self.socks.append(s)

    def close(self) -> None:
        for s in self.socks:
            s.close()


def _participant_on(domain: int, pair: bool = True) -> _Participant:
    return _Participant(domain, pair)


def test_port_arithmetic_is_the_rtps_default():
    # domain 0: 7400 multicast, 7410/7411 for participant 0 (what a Fast DDS participant binds)
    assert dds.port_base(0) == 7400
    assert {7400, 7401, 7410, 7411, 7412, 7413} <= dds.domain_ports(0)
    assert max(dds.domain_ports(dds.DOMAIN_MAX)) <= 65535


def test_a_requested_domain_a_participant_uses_is_refused_unless_shared():
    d = 150
    s = _participant_on(d)
    try:
        assert dds.domain_users(d)
        with pytest.raises(dds.DomainBusyError, match="another DDS participant uses it"):
            dds.lease_domain(d)
        with dds.lease_domain(d, share=True) as lease:
            assert lease.domain == d and lease.shared
    finally:
        s.close()
    with dds.lease_domain(d) as lease:  # free again
        assert not lease.shared


def test_a_lone_socket_on_a_domain_port_is_not_a_participant():
    """Another program's socket on one port of the domain (the ports above domain 101 lie in the
    ephemeral range) does not make the domain busy; a participant binds a pair."""
    s = _participant_on(155, pair=False)
    try:
        assert dds.domain_users(155) == []
        with dds.lease_domain(155):
            pass
    finally:
        s.close()


def test_a_held_domain_is_refused_and_a_drawn_one_avoids_busy_domains(monkeypatch):
    with dds.lease_domain(151):
        with pytest.raises(dds.DomainBusyError, match="another marsdeploy run holds it"):
            dds.lease_domain(151)
        # another process sees the lease too
        out = subprocess.run(
            [sys.executable, "-c", "from sim_core.interface import dds; dds.lease_domain(151)"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode != 0 and "holds it" in out.stderr
    s = _participant_on(152)
    try:
        monkeypatch.setattr(dds, "RANDOM_DOMAINS", range(151, 154))
        with dds.lease_domain(151):
            for seed in range(10):  # 151 held, 152 used: 153 every time
                with dds.lease_domain(rng=random.Random(seed)) as lease:
                    assert lease.domain == 153
            with dds.lease_domain(153), pytest.raises(dds.DomainBusyError, match="no free"):
                dds.lease_domain()
    finally:
        s.close()


def test_a_lease_ends_with_its_process():
    code = "from sim_core.interface import dds; l = dds.lease_domain(154); import os; os._exit(0)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
    with dds.lease_domain(154):
        pass


@pytest.mark.parametrize("bad", [-1, 232, 1.5, True])
def test_domains_fast_dds_refuses_are_refused(bad):
    with pytest.raises(ValueError, match=r"0\.\.231"):
        dds.check_domain_id(bad)


def test_the_profile_choice(tmp_path):
    env = {}
    assert dds.chosen_profile(None, env) is None  # the loopback profile
    assert dds.loopback_environment(env)[dds.PROFILE_ENV] == str(dds.LOOPBACK_PROFILE)
    mine = tmp_path / "mine.xml"
    mine.write_text('<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>')
    env = {dds.PROFILE_ENV: str(mine)}
    assert dds.chosen_profile(None, env) == str(mine)
    assert dds.loopback_environment(env)[dds.PROFILE_ENV] == str(mine)  # the user's choice
    (tmp_path / "x.xml").write_text("<notdds/>")
    for path, needle in ((tmp_path / "none.xml", "no such file"), (tmp_path / "x.xml", "not a")):
        with pytest.raises(dds.ProfileError, match=needle):
            dds.chosen_profile(str(path), {})


def test_a_tcp_socket_on_the_port_base_does_not_hold_the_domain():
    """Another program's TCP socket on the domain's port base (above domain 101 the port lies in
    the kernel's ephemeral range: any outgoing connection may take it) is not a lease; two
    leases of one domain still exclude each other."""
    d = 156
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("127.0.0.1", dds.port_base(d)))
        with dds.lease_domain(d) as lease:
            assert lease.domain == d
            with pytest.raises(dds.DomainBusyError, match="another marsdeploy run holds it"):
                dds.lease_domain(d)
    finally:
        s.close()
