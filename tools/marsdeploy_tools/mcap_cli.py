"""``mars-deploy mcap info | evaluate | export | replay FILE``: recorded deployments.

Exit codes: 0 done on an intact recording of a finished run (for ``evaluate``: the recomputed
verdict matches the recorded one); 2 bad input or a file that is not a recording; 3 ``evaluate``
found a mismatch; 4 the recording is damaged, or its run did not finish (no ``finished`` event on
/deployment/events: the simulator was killed): the command ran on what the file holds and said
what is missing (never 0 for such a file, and 4 rather than 3; ``evaluate`` of an unfinished run
gives no verdict, only the margins of the samples so far); 5 ``replay``: a ``--wait-for`` topic
had no subscriber within ``--wait`` s (nothing was published).

``replay``'s DDS participant binds 127.0.0.1 only (sim_core.interface.dds.LOOPBACK_PROFILE)
unless the user names another Fast DDS profile: ``--dds-profile FILE``, else an exported
``FASTRTPS_DEFAULT_PROFILES_FILE``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sim_core.fileio import atomic_write_text, check_output_dir
from sim_core.interface import contract as C
from sim_core.interface import dds
from sim_core.interface import names as N
from sim_core.interface.mcap_writer import RecordingError

from .recording import (
    EXIT_DAMAGED,
    Recording,
    read_recording,
    stamp_seconds,
    timeseries_columns,
)

EXIT_MISMATCH = 3
EXIT_NO_SUBSCRIBER = 5


class NoSubscriberError(RuntimeError):
    """A topic named in --wait-for had no subscriber in time."""


def _open(path: str) -> Recording:
    from sim_core.config import ConfigError

    try:
        rec = read_recording(path)
    except RecordingError as exc:
        raise ConfigError(str(exc)) from None
    for p in rec.problems:
        print(f"warning: {p}", file=sys.stderr)
    for line in rec.losses():
        print(f"warning: {line}", file=sys.stderr)
    return rec


def _done(rec: Recording, code: int = 0) -> int:
    """The exit code: a damaged or unfinished recording is never a plain success, and what it
    lacks outranks a mismatch (which the lost samples may explain)."""
    losses = rec.losses()
    if losses:
        print(f"mars-deploy mcap: {'; '.join(losses)}; exit {EXIT_DAMAGED}", file=sys.stderr)
        return EXIT_DAMAGED
    return code


# ---- info ------------------------------------------------------------------------------------------
def info(rec: Recording) -> dict[str, Any]:
    started = rec.event(N.STARTED) or {}
    finished = rec.event(N.FINISHED) or {}
    span = [t.first_ns for t in rec.topics.values() if t.first_ns is not None]
    end = [t.last_ns for t in rec.topics.values() if t.last_ns is not None]
    return {
        "file": str(rec.path),
        "profile": rec.profile,
        "partial": rec.partial,
        "damaged": rec.damaged,
        "lost_messages": rec.lost_messages,
        "finished": rec.finished,
        "messages": len(rec.messages),
        "duration_s": (max(end) - min(span)) * 1e-9 if span else 0.0,
        "sim_time": rec.sim_time_range(),
        "topics": {
            n: {
                "type": t.type,
                "count": t.count,
                "rate_hz": t.rate_hz,
                "reliability": t.qos[0].get("reliability") if t.qos else None,
                "durability": t.qos[0].get("durability") if t.qos else None,
            }
            for n, t in sorted(rec.topics.items())
        },
        "parameters": {
            "F": started.get("F", finished.get("F")),
            "T_SR_applied": (finished.get("release_time") or {}).get("right"),
            "T_SL_applied": (finished.get("release_time") or {}).get("left"),
            "rate_hz": started.get("rate_hz"),
            "real_time_factor": started.get("real_time_factor"),
            "config": started.get("config"),
        },
        "verdict": rec.verdict(),
        "problems": rec.problems,
    }


def _print_info(d: dict) -> None:
    lost = "unknown" if d["lost_messages"] is None else d["lost_messages"]
    print(
        f"{d['file']}: {d['messages']} messages, {d['duration_s']:.3f} s"
        + (" (PARTIAL: the file ends early)" if d["partial"] else "")
        + (f" (DAMAGED: {lost} messages lost)" if d["damaged"] else "")
        + ("" if d["finished"] else " (UNFINISHED: the run did not finish)")
    )
    if d["sim_time"]:
        print(f"sim time {d['sim_time'][0]:.3f} .. {d['sim_time'][1]:.3f} s")
    print(f"{'topic':40s} {'type':38s} {'count':>6s} {'rate Hz':>8s}  qos")
    for n, t in d["topics"].items():
        r = f"{t['rate_hz']:.1f}" if t["rate_hz"] else "-"
        print(
            f"{n:40s} {t['type']:38s} {t['count']:6d} {r:>8s}  {t['reliability']}, {t['durability']}"
        )
    p = d["parameters"]
    print(
        f"F = {p['F']}, right released at {p['T_SR_applied']}, left at {p['T_SL_applied']}, "
        f"rate {p['rate_hz']} Hz, real-time factor {p['real_time_factor']}"
        + ("" if p["config"] else " (no config recorded)")
    )
    v = d["verdict"]
    if not d["finished"]:
        print(f"the run did not finish: no '{N.FINISHED}' event on {C.EVENTS}")
    if v:
        print(
            f"verdict: {v['status']}"
            + (f" ({v['failure_reason']})" if v.get("failure_reason") else "")
            + f", margins {json.dumps(v.get('margins'))}"
        )
    else:
        print("verdict: none recorded" + ("" if d["finished"] else " (the run did not finish)"))


# ---- evaluate --------------------------------------------------------------------------------
def evaluate(rec: Recording) -> dict[str, Any]:
    """Recompute the evaluation from the recorded loads through sim_core, beside the verdict.

    A run that did not finish has no verdict to recompute: ``status``, ``failure_reason`` and
    ``margins`` are None and ``margins_so_far`` holds the Eq. (13) margins of the samples it has
    (sim_core.evaluation.live_margins, what a live monitor shows), up to ``t_last``."""
    from sim_core.config import from_dict, load_config
    from sim_core.evaluation import evaluate_series, live_margins

    loads = rec.of(C.LOADS)
    if not loads and rec.finished:
        raise RecordingError(f"'{rec.path}' has no {C.LOADS} messages to evaluate")
    t = np.array([stamp_seconds(m.msg.header) for m in loads])
    names = list(loads[0].msg.name) if loads else []
    vals = np.array([list(m.msg.position) for m in loads])
    series = {n: vals[:, i] for i, n in enumerate(names)}
    started = rec.event(N.STARTED)
    cfg = from_dict(started["config"]) if started and started.get("config") else load_config()
    finished = rec.event(N.FINISHED) or {}
    lock = dict.fromkeys(N.WING_NAMES)
    failure = None
    for e in rec.events():
        if e.get("kind") == N.LOCK:
            lock[e["wing"]] = e["t"]
        elif e.get("kind") in N.RUN_ENDING:
            failure = N.failure_text(e["kind"], e.get("detail", ""))
    recorded = rec.verdict()
    common = {
        "samples": len(t),
        "recorded_verdict": recorded,
        "finished": rec.finished,
        "partial": rec.partial,
        "damaged": rec.damaged,
        "lost_messages": rec.lost_messages,
    }
    if not rec.finished:
        so_far = live_margins(t, series, cfg.limits, cfg.evaluation.load_factor) if loads else None
        return {
            "status": None,
            "failure_reason": None,
            "margins": None,
            "margins_so_far": so_far,
            "t_last": float(t[-1]) if loads else None,
            "lock_time": lock,
            "failure_so_far": failure,
            "match": None,
            "mismatch": [],
            **common,
        }
    failure = finished.get("failure") or failure
    t_end = finished.get("t", float(t[-1]))
    ev = evaluate_series(t, series, cfg.limits, lock, t_end, failure, cfg.evaluation.load_factor)
    out = ev.to_dict()
    out.update(common)
    mismatch = []
    if recorded:
        if recorded.get("status") != ev.status:
            mismatch.append(f"status {ev.status} != recorded {recorded.get('status')}")
        for k, v in ev.margins.items():
            r = (recorded.get("margins") or {}).get(k)
            if r is None or not math.isclose(v, r, rel_tol=1e-9, abs_tol=1e-9):
                mismatch.append(f"margin {k} {v:.9g} != recorded {r}")
    out["match"] = None if recorded is None else not mismatch
    out["mismatch"] = mismatch
    return out


# ---- export ------------------------------------------------------------------------------------
def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if hasattr(obj, "__slots__") or hasattr(obj, "__dict__"):
        fields = getattr(obj, "__slots__", None) or list(vars(obj))
        out: dict[str, Any] = {}
        for f in fields:
            out.update(_flatten(getattr(obj, f), f"{prefix}{f}."))
        return out
    if isinstance(obj, (list, tuple, np.ndarray)):
        out = {}
        for i, v in enumerate(obj):
            out.update(_flatten(v, f"{prefix}{i}."))
        return out
    return {prefix.rstrip("."): obj}


def export(rec: Recording, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    (out / "topics").mkdir(exist_ok=True)
    written = []
    cols = timeseries_columns(rec)
    if len(cols.get("t", [])):
        p = out / "timeseries.csv"
        _write_csv(p, list(cols), zip(*cols.values(), strict=True))
        written.append(p)
    for name in sorted(rec.topics):
        msgs = rec.of(name)
        if not msgs:
            continue
        rows = [{"log_time": m.log_ns * 1e-9, **_flatten(m.msg)} for m in msgs]
        header = list(dict.fromkeys(k for r in rows for k in r))
        p = out / "topics" / (name.strip("/").replace("/", "__") + ".csv")
        _write_csv(p, header, ([r.get(k, "") for k in header] for r in rows))
        written.append(p)
    return written


def _write_csv(path: Path, header: list[str], rows) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([repr(float(v)) if isinstance(v, float) else v for v in r])
    atomic_write_text(path, buf.getvalue())


# ---- replay ------------------------------------------------------------------------------------
def _qos(spec: list[dict]):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    q = spec[0] if spec else {}
    keep_all = q.get("history") == "keep_all"
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(q.get("depth", 10) or 10)),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if q.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if q.get("durability") == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def dds_profile(requested: str | None) -> str | None:
    """The profile a replay's participant is to use (sim_core.interface.dds.chosen_profile);
    a bad one is a ConfigError (exit 2)."""
    from sim_core.config import ConfigError

    try:
        return dds.chosen_profile(requested)
    except dds.ProfileError as exc:
        raise ConfigError(str(exc)) from None


def _message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``; ModuleNotFoundError when its package is not
    installed."""
    import importlib

    pkg, ns, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def _not_installed(topic: str, type_name: str) -> str:
    """Why ``topic`` cannot be replayed and what provides its message package."""
    from .msgbuild import buildable

    pkg = type_name.split("/")[0]
    how = (
        "built from its definition by `python -m marsdeploy_tools.msgbuild` (make runs it), or "
        "provided by a sourced ROS 2 installation"
        if buildable(type_name)
        else "a ROS 2 installation that has it, sourced, provides it"
    )
    return (
        f"{topic} ({type_name}): the Python package '{pkg}' is not installed; rclpy publishes "
        f"only types whose package and compiled type support it can import ({how})"
    )


def replay(
    rec: Recording,
    rate: float = 1.0,
    topics: list[str] | None = None,
    wait_s: float = 5.0,
    linger_s: float = 2.0,
    wait_for: list[str] | None = None,
    profile: str | None = None,
) -> dict[str, int]:
    """Republish the recording with its timing (scaled by ``rate``; 0 = as fast as possible) and
    each topic's recorded QoS, /clock and the transforms included: every message is the
    recorded CDR, unchanged. Monitor outputs are left out unless asked for.

    The participant uses the Fast DDS ``profile`` file if given, else the one the environment
    names, else the loopback profile (sim_core.interface.dds.use_loopback: 127.0.0.1 only).

    Before the first message it waits (up to ``wait_s``) until every topic in ``wait_for`` has a
    subscriber (else NoSubscriberError, nothing published), or, without ``wait_for``, until any
    topic has one (then it starts anyway)."""
    from sim_core.config import ConfigError

    chosen = topics or [t for t in rec.topics if t not in C.MONITOR_OUTPUTS]
    missing = [t for t in chosen if t not in rec.topics]
    if missing:
        raise ConfigError(f"--topics: not in the recording: {', '.join(missing)}")
    not_replayed = [t for t in (wait_for or []) if t not in chosen]
    if not_replayed:
        raise ConfigError(f"--wait-for: not among the replayed topics: {', '.join(not_replayed)}")
    dds.use_loopback(profile)  # before rclpy creates the participant
    import rclpy
    from rclpy.duration import Duration

    classes = {}
    for t in chosen:
        try:
            classes[t] = _message_class(rec.topics[t].type)
        except ModuleNotFoundError:
            why = _not_installed(t, rec.topics[t].type)
            if topics:  # asked for by name: an error; else left out, said so
                raise ConfigError(f"--topics: cannot replay {why}") from None
            print(f"not replayed: {why}", file=sys.stderr)
    unpublishable = [t for t in (wait_for or []) if t not in classes]
    if unpublishable:
        raise ConfigError(f"--wait-for: cannot be replayed: {', '.join(unpublishable)}")
    rclpy.init()
    node = rclpy.create_node("mcap_replay")
    try:
        pubs = {t: node.create_publisher(c, t, _qos(rec.topics[t].qos)) for t, c in classes.items()}
        deadline = time.monotonic() + wait_s
        while True:
            if wait_for:
                waiting = [t for t in wait_for if pubs[t].get_subscription_count() == 0]
                if not waiting:
                    break
                if time.monotonic() > deadline:
                    raise NoSubscriberError(
                        f"--wait-for: no subscriber on {', '.join(waiting)} "
                        f"within {wait_s:g} s; nothing was replayed"
                    )
            elif any(p.get_subscription_count() for p in pubs.values()):
                break
            elif time.monotonic() > deadline:
                break
            time.sleep(0.02)
        return _publish(rec, pubs, rate, linger_s, Duration)
    finally:
        node.destroy_node()
        rclpy.shutdown()


def _publish(rec: Recording, pubs: dict, rate: float, linger_s: float, Duration) -> dict[str, int]:
    """Publish the recorded messages of ``pubs``' topics with their recorded timing."""
    chosen = list(pubs)
    counts = dict.fromkeys(chosen, 0)
    msgs = sorted((m for m in rec.messages if m.topic in pubs), key=lambda m: m.log_ns)
    t0_rec = msgs[0].log_ns if msgs else 0
    t0 = time.monotonic()
    for m in msgs:
        if rate > 0:
            delay = t0 + (m.log_ns - t0_rec) * 1e-9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pubs[m.topic].publish(m.data)  # the recorded CDR bytes (rclpy publishes them raw)
        counts[m.topic] += 1
    for p in pubs.values():
        p.wait_for_all_acked(timeout=Duration(seconds=60.0))  # slow readers too
    time.sleep(linger_s)  # transient-local topics stay available a little for late joiners
    return counts


# ---- the sub-command -----------------------------------------------------------------------------
def register(sub: argparse._SubParsersAction):
    p = sub.add_parser("mcap", help="inspect, evaluate, export or replay a recorded deployment")
    s = p.add_subparsers(dest="mcap_command", required=True)
    i = s.add_parser("info", help="topics, counts, rates, sim time, parameters, verdict")
    i.add_argument("file", help="the recording (MCAP, ROS 2 profile)")
    i.add_argument("--json", action="store_true", help="print the summary as JSON")
    e = s.add_parser("evaluate", help="recompute margins and status; compare with the verdict")
    e.add_argument("file", help="the recording (MCAP, ROS 2 profile)")
    e.add_argument(
        "--json", action="store_true", help="print the evaluation and the comparison as JSON"
    )
    x = s.add_parser("export", help="per-topic CSV and timeseries.csv (simulate's columns)")
    x.add_argument("file", help="the recording (MCAP, ROS 2 profile)")
    x.add_argument("--out", required=True, metavar="DIR", help="the directory to write the CSVs to")
    r = s.add_parser("replay", help="republish onto live ROS topics with the recorded timing")
    r.add_argument("file", help="the recording (MCAP, ROS 2 profile)")
    r.add_argument("--rate", type=float, default=1.0, help="time scale (0 = as fast as possible)")
    r.add_argument("--topics", nargs="+", help="topics to replay (default: all but the monitor's)")
    r.add_argument(
        "--wait",
        type=float,
        default=5.0,
        help=f"s to wait for subscribers first (with --wait-for: then exit {EXIT_NO_SUBSCRIBER})",
    )
    r.add_argument(
        "--wait-for",
        nargs="+",
        metavar="TOPIC",
        help="topics that must each have a subscriber before the replay starts; "
        f"exit {EXIT_NO_SUBSCRIBER} if one has none within --wait s",
    )
    r.add_argument(
        "--dds-profile",
        metavar="FILE",
        help="Fast DDS XML profile for the replay's participant (default: an exported "
        f"{dds.PROFILE_ENV}, else {dds.LOOPBACK_PROFILE.name}: 127.0.0.1 only)",
    )
    return cmd_mcap


DAMAGED_NOTE = " (DAMAGED recording: salvaged samples only)"


def _print_evaluation(d: dict) -> None:
    if not d["finished"]:
        print(f"the run did not finish (no '{N.FINISHED}' event on {C.EVENTS}): no verdict")
        m = d["margins_so_far"]
        if m is not None:
            print(
                f"margins of the {d['samples']} samples up to t = {d['t_last']:.3f} s (so far, "
                f"not a verdict): load factor {m['load_factor']:+.6f}, hinge moment "
                f"{m['hinge_moment']:+.6f} N m, wing bending {m['wing_bending']:+.6f} N m"
                + DAMAGED_NOTE
                * d["damaged"]
            )
        if d["recorded_verdict"] is not None:
            print("a verdict is recorded although the run did not finish; not compared")
        return
    m = d["margins"]
    print(
        f"recomputed: {d['status']}"
        + (f" ({d['failure_reason']})" if d["failure_reason"] else "")
        + f"; margins load factor {m['load_factor']:+.6f}, hinge moment "
        f"{m['hinge_moment']:+.6f} N m, wing bending {m['wing_bending']:+.6f} N m "
        f"from {d['samples']} samples" + DAMAGED_NOTE * d["damaged"]
    )
    if d["match"] is None:
        print("no verdict recorded to compare with")
    elif d["match"]:
        print("matches the recorded verdict")
    else:
        print("MISMATCH with the recorded verdict: " + "; ".join(d["mismatch"]))


def cmd_mcap(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError

    out = None
    profile = None
    if args.mcap_command == "export":
        out = check_output_dir(args.out, "--out")  # before any work
    if args.mcap_command == "replay":
        if not (args.rate >= 0 and math.isfinite(args.rate)):
            raise ConfigError(f"--rate must be a finite number >= 0, got {args.rate}")
        if not (args.wait >= 0 and math.isfinite(args.wait)):
            raise ConfigError(f"--wait must be a finite number >= 0 s, got {args.wait}")
        profile = dds_profile(args.dds_profile)
    rec = _open(args.file)
    if args.mcap_command == "info":
        d = info(rec)
        print(json.dumps(d, indent=2)) if args.json else _print_info(d)
        return _done(rec)
    if args.mcap_command == "evaluate":
        try:
            d = evaluate(rec)
        except RecordingError as exc:
            raise ConfigError(str(exc)) from None
        print(json.dumps(d, indent=2)) if args.json else _print_evaluation(d)
        return _done(rec, EXIT_MISMATCH if d["match"] is False else 0)
    if args.mcap_command == "export":
        files = export(rec, out)
        print(f"wrote {len(files)} files to {args.out}")
        return _done(rec)
    try:
        counts = replay(
            rec, args.rate, args.topics, args.wait, wait_for=args.wait_for, profile=profile
        )
    except NoSubscriberError as exc:
        print(f"mars-deploy mcap replay: error: {exc}", file=sys.stderr)
        return EXIT_NO_SUBSCRIBER
    print(f"replayed {sum(counts.values())} messages on {len(counts)} topics")
    return _done(rec)
