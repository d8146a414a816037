"""DDS on loopback, one domain per run (plain Python, no rclpy).

Every DDS participant this project starts (the graph's nodes, an external flight software that
``fsil`` starts, ``mcap replay``, the nodes run by hand) uses :data:`LOOPBACK_PROFILE`, a Fast
DDS profile that binds every socket to 127.0.0.1, unless the user names another profile
(``FASTRTPS_DEFAULT_PROFILES_FILE`` set, or ``--dds-profile FILE``): nothing of a run is seen
off this machine.

A run takes a domain of its own (:func:`lease_domain`): a domain that no participant on this
machine uses (its RTPS ports, :func:`domain_ports`, are free in ``/proc/net/udp``) and that no
other run holds (a lease is a Unix socket bound to the domain's name in the abstract namespace,
:func:`lease_name`: no port, so neither a participant nor any program's temporary TCP port can
take it, and like DDS traffic it belongs to the network namespace; the kernel frees it when the
run ends, however it ends, and nothing is left on disk). An explicitly requested domain that is in use is
refused unless sharing is asked for.
"""

from __future__ import annotations

import os
import random
import socket
from dataclasses import dataclass
from pathlib import Path

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"  # Fast DDS's variable (2.x; FASTDDS_... too)
PROFILE_ENVS = (PROFILE_ENV, "FASTDDS_DEFAULT_PROFILES_FILE")
RMW = "rmw_fastrtps_cpp"  # the profile is Fast DDS's
LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")

# RTPS port mapping (the DDS-RTPS specification's defaults, which Fast DDS uses): PB + DG * domain
# for multicast discovery, + d1 + PG * participant for a participant's discovery unicast, one more
# for its user traffic.
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN, UNICAST_OFFSET = 7400, 250, 2, 10
PARTICIPANTS = 64  # participant ids probed per domain: the profile's maxInitialPeersRange
DOMAIN_MAX = 231  # Fast DDS 2.14 refuses 232 here ("Calculated port number is too high")
# domains a run draws from when none is asked for: their ports lie below Linux's ephemeral range
# (32768 up), so no other program's outgoing socket can take one (the ROS 2 documentation's
# "0 to 101 are safe on Linux"); 0, the ROS 2 default, is left to whoever uses it by default
RANDOM_DOMAINS = range(1, 102)


class DomainBusyError(ValueError):
    """The requested domain is used by another participant or held by another run."""


class ProfileError(ValueError):
    """A Fast DDS profile file that cannot be used (the message names where it was given)."""


def port_base(domain: int) -> int:
    """The domain's first RTPS port (its multicast discovery port)."""
    return PORT_BASE + DOMAIN_GAIN * domain


def domain_ports(domain: int) -> set[int]:
    """Every UDP port a participant of ``domain`` may bind (multicast discovery and user
    traffic, and the unicast pair of each of the first PARTICIPANTS participant ids)."""
    pb = port_base(domain)
    ports = {pb, pb + 1}
    for p in range(PARTICIPANTS):
        u = pb + UNICAST_OFFSET + PARTICIPANT_GAIN * p
        ports |= {u, u + 1}
    return ports


def bound_udp_ports() -> set[int]:
    """The local ports of every UDP socket in this network namespace (``/proc/net/udp``, IPv4
    and IPv6); empty where the kernel does not show them."""
    ports: set[int] = set()
    for name in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def domain_users(domain: int, bound: set[int] | None = None) -> list[int]:
    """The ports of ``domain``'s participants that sockets on this machine hold (empty: no
    participant). A participant binds a pair of consecutive ports (its discovery and its user
    traffic, or the domain's multicast pair), so a port counts only with its pair: a lone one is
    another program's socket that happens to lie there (above domain 101 the ports lie in Linux's
    ephemeral range, where any outgoing socket may take one)."""
    bound = bound_udp_ports() if bound is None else bound
    pb = port_base(domain)
    firsts = [pb] + [pb + UNICAST_OFFSET + PARTICIPANT_GAIN * p for p in range(PARTICIPANTS)]
    return sorted(q for u in firsts if u in bound and u + 1 in bound for q in (u, u + 1))


def check_domain_id(domain: int, what: str = "--domain-id") -> None:
    """ValueError naming ``what`` for a domain outside 0..DOMAIN_MAX."""
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= DOMAIN_MAX:
        raise ValueError(
            f"{what} must be an integer in 0..{DOMAIN_MAX} (Fast DDS refuses higher domains: "
            f"their ports pass 65535), got {domain!r}"
        )


@dataclass
class DomainLease:
    """One domain held for one run until :meth:`release` (or the end of the process)."""

    domain: int
    sock: socket.socket | None
    shared: bool = False  # taken although other participants use it (the user asked)

    def release(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lease_name(domain: int) -> str:
    """The abstract Unix socket name that holds ``domain`` (Linux: a leading NUL byte). Once a
    TCP port on 127.0.0.1 at the domain's port base; above domain 101 that port lies in the
    kernel's ephemeral range, where any program's outgoing connection could hold it."""
    return f"\0marsdeploy-ros-domain-{domain}"


def _hold(domain: int) -> socket.socket | None:
    """The lease socket of ``domain``, or None when another run holds it."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.bind(lease_name(domain))
    except OSError:
        s.close()
        return None
    s.set_inheritable(False)
    return s


def lease_domain(
    requested: int | None = None, share: bool = False, rng: random.Random | None = None
) -> DomainLease:
    """A domain for one run. ``requested`` (a ``--domain-id`` or an exported ROS_DOMAIN_ID):
    that one, refused with DomainBusyError when another run holds it or a participant uses it,
    unless ``share`` (then taken as it is). None: a random free domain of RANDOM_DOMAINS."""
    if requested is not None:
        check_domain_id(requested)
        sock = _hold(requested)
        users = domain_users(requested)
        if sock is not None and not users:
            return DomainLease(requested, sock)
        if share:
            return DomainLease(requested, sock, shared=True)
        if sock is not None:
            sock.close()
        why = (
            "another marsdeploy run holds it"
            if sock is None
            else f"another DDS participant uses it (UDP ports {', '.join(map(str, users[:4]))})"
        )
        raise DomainBusyError(
            f"ROS domain {requested} is in use: {why}; choose another --domain-id, leave it out "
            "(a free one is drawn), or pass --share-domain to run beside it"
        )
    rng = rng or random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    candidates = list(RANDOM_DOMAINS)
    rng.shuffle(candidates)
    bound = bound_udp_ports()
    for d in candidates:
        if domain_users(d, bound):
            continue
        sock = _hold(d)
        if sock is not None:
            return DomainLease(d, sock)
    raise DomainBusyError(
        f"no free ROS domain in {RANDOM_DOMAINS.start}..{RANDOM_DOMAINS.stop - 1}: every one is "
        "used by a participant or held by another run"
    )


def check_profile(path: str, what: str) -> str:
    """A Fast DDS XML profile named by ``what`` (``--dds-profile`` or the environment variable),
    resolved: ProfileError unless it is a readable XML file whose root is ``<profiles>`` or
    ``<dds>`` (Fast DDS ignores a profile it cannot load and falls back to its defaults, which
    bind every interface)."""
    import xml.etree.ElementTree as ET

    p = Path(path).expanduser()
    if not p.is_file():
        raise ProfileError(f"{what}: no such file: '{path}'")
    try:
        root = ET.parse(p).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ProfileError(f"{what}: '{path}' is not a readable XML file ({exc})") from None
    if root.tag.rsplit("}", 1)[-1] not in ("profiles", "dds"):
        raise ProfileError(
            f"{what}: '{path}' is not a Fast DDS profile (root <{root.tag}>, not <profiles>)"
        )
    return str(p.resolve())


def chosen_profile(requested: str | None = None, env: dict | None = None) -> str | None:
    """The profile a participant is to use: ``requested`` (``--dds-profile``) if given, else the
    one the environment names, each checked (:func:`check_profile`); None: LOOPBACK_PROFILE."""
    if requested is not None:
        return check_profile(requested, "--dds-profile")
    e = os.environ if env is None else env
    for k in PROFILE_ENVS:
        if e.get(k):
            return check_profile(e[k], k)
    return None


def user_profile(env: dict | None = None) -> str | None:
    """The Fast DDS profile file the user named in the environment, if any."""
    e = os.environ if env is None else env
    for k in PROFILE_ENVS:
        if e.get(k):
            return e[k]
    return None


def loopback_environment(
    env: dict | None = None, domain: int | None = None, profile: str | None = None
) -> dict:
    """A copy of ``env`` (default: this process's) for a participant of this project: Fast DDS,
    ``profile`` if given, else the user's own profile if the environment names one, else
    LOOPBACK_PROFILE; ``ROS_DOMAIN_ID`` set to ``domain`` when given."""
    e = dict(os.environ if env is None else env)
    e.setdefault("RMW_IMPLEMENTATION", RMW)
    chosen = profile or user_profile(e) or str(LOOPBACK_PROFILE)
    for k in PROFILE_ENVS:
        e.pop(k, None)
    e[PROFILE_ENV] = chosen
    if domain is not None:
        e["ROS_DOMAIN_ID"] = str(domain)
    return e


def use_loopback(profile: str | None = None) -> str:
    """Set this process's environment as :func:`loopback_environment` says, before its DDS
    participant is created (rclpy.init); returns the profile in use."""
    e = loopback_environment(profile=profile)
    for k in PROFILE_ENVS:
        os.environ.pop(k, None)
    os.environ.update({k: e[k] for k in ("RMW_IMPLEMENTATION", PROFILE_ENV)})
    return e[PROFILE_ENV]


def requested_domain(env: dict | None = None) -> int | None:
    """The domain the environment asks for (an exported ROS_DOMAIN_ID), or None; ValueError for
    a value that is not a domain."""
    text = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    try:
        d = int(text)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {text!r}") from None
    check_domain_id(d, "ROS_DOMAIN_ID")
    return d
