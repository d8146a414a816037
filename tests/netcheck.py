"""The network sockets a process tree holds, read from /proc (Linux), to check what it exposes.

:func:`sockets_of_tree` lists every TCP and UDP socket (IPv4 and IPv6) of a process and all its
descendants: the ``socket:[inode]`` links under ``/proc/<pid>/fd`` matched with the inodes of
``/proc/<pid>/net/{tcp,tcp6,udp,udp6}`` (the tables of that process's network namespace).
:func:`non_loopback` keeps those bound to a wildcard (0.0.0.0, ::) or to any address outside the
loopback range. :func:`sample_while_running` collects them over a command's whole run.

Run a command that may open sockets only inside a network namespace that has nothing but
loopback (:data:`NAMESPACE`): whatever it binds is then unreachable from outside even when the
check fails.
"""

from __future__ import annotations

import ipaddress
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

TABLES = ("tcp", "tcp6", "udp", "udp6")
# a new network namespace (root, or user namespaces) whose loopback is brought up, then the command
NAMESPACE = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


class Socket(NamedTuple):
    proto: str  # one of TABLES
    local_ip: str
    port: int
    pid: int


def _children(pid: int) -> list[int] | None:
    """The children of ``pid`` from /proc/<pid>/task/*/children (None: not available)."""
    out: list[int] = []
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return []  # gone
    for t in tasks:
        try:
            out += [int(c) for c in (t / "children").read_text().split()]
        except FileNotFoundError:
            return None  # a kernel without CONFIG_PROC_CHILDREN
        except OSError:
            continue
    return out


def descendants(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    if _children(pid) is None:  # scan the parent pids of every process
        children: dict[int, list[int]] = {}
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])  # the name may hold spaces and ')'
            children.setdefault(ppid, []).append(int(d.name))
        below = children.get
    else:
        below = _children
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(below(p) or [])
    return out


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def _address(hex_ip: str) -> str:
    """An address of /proc/net/{tcp,udp}[6]: 32-bit words in host byte order, in hex."""
    words = [int(hex_ip[i : i + 8], 16) for i in range(0, len(hex_ip), 8)]
    raw = b"".join(struct.pack("=I", w) for w in words)
    return socket.inet_ntop(socket.AF_INET if len(raw) == 4 else socket.AF_INET6, raw)


def _table(pid: int, proto: str) -> dict[int, tuple[str, int]]:
    """inode -> (local address, port) of one table of ``pid``'s network namespace."""
    out = {}
    try:
        lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
    except OSError:
        return out
    for line in lines:
        f = line.split()
        ip, port = f[1].rsplit(":", 1)
        out[int(f[9])] = (_address(ip), int(port, 16))
    return out


def sockets_of_tree(pid: int) -> list[Socket]:
    """Every TCP/UDP socket (IPv4 and IPv6) held by ``pid`` and its descendants, once each."""
    found: dict[tuple[int, str], Socket] = {}
    tables: dict[str, dict[str, dict[int, tuple[str, int]]]] = {}  # per network namespace
    for p in descendants(pid):
        inodes = _socket_inodes(p)
        if not inodes:
            continue
        try:
            ns = os.readlink(f"/proc/{p}/ns/net")
        except OSError:
            continue
        if ns not in tables:
            tables[ns] = {proto: _table(p, proto) for proto in TABLES}
        for proto, table in tables[ns].items():
            for inode in inodes & table.keys():
                ip, port = table[inode]
                found.setdefault((inode, proto), Socket(proto, ip, port, p))
    return list(found.values())


def is_loopback(ip: str) -> bool:
    """127.0.0.0/8, ::1, or an IPv4-mapped loopback address; never a wildcard."""
    a = ipaddress.ip_address(ip)
    mapped = getattr(a, "ipv4_mapped", None)
    return (mapped or a).is_loopback


def non_loopback(sockets: list[Socket]) -> list[Socket]:
    """The sockets bound to a wildcard (0.0.0.0, ::) or to an address off loopback."""
    return [s for s in sockets if not is_loopback(s.local_ip)]


def sample_while_running(
    proc: subprocess.Popen, interval_s: float = 0.1, timeout_s: float = 120.0
) -> set[Socket]:
    """The sockets of ``proc``'s tree seen at any sample until it exits (killed after
    ``timeout_s``), ``interval_s`` apart."""
    seen: set[Socket] = set()
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None:
        if time.monotonic() > deadline:
            proc.kill()
            break
        seen.update(sockets_of_tree(proc.pid))
        time.sleep(interval_s)
    proc.wait(30)
    return seen


def namespaces_work() -> bool:
    """Whether a loopback-only network namespace can be made here (unshare and ip, as root)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    r = subprocess.run([*NAMESPACE, "true"], capture_output=True, timeout=30)
    return r.returncode == 0


def run_in_namespace(
    argv: list[str], env: dict | None = None, timeout_s: float = 240.0, cwd=None
) -> tuple[int, str, str, set[Socket]]:
    """Run ``argv`` in a loopback-only network namespace: (exit code, stdout, stderr, every
    socket its process tree held while it ran)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        # files, not pipes: nothing reads them until the process has exited
        p = subprocess.Popen([*NAMESPACE, *argv], stdout=out, stderr=err, env=env, cwd=cwd)
        seen = sample_while_running(p, timeout_s=timeout_s)
        out.seek(0)
        err.seek(0)
        return p.returncode, out.read(), err.read(), seen
