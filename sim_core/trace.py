"""What a run did, as the events and the signals a scenario's expectations name (docs/fsil.md,
"Expectations").

One definition for both ways a scenario runs: offline (``simulate --scenario``: the messages
:func:`sim_core.recording.simulation_messages` gives) and through the graph (the messages of the
scenario's recording). :func:`trace_from_messages` reads either: a message is a mapping of its
fields (offline) or a decoded ROS message (a recording), field for field the same.

Every time is sim time (s from the drop) read from the message itself (a header stamp, the
event's ``t``), never from when it was received, so a recording gives the offline run's times.

Events (a name, then each occurrence's time):

* ``release_command.right`` / ``.left``: the flight software's release command, at its stamp
  (the release time it commands);
* ``release.right`` / ``.left``: the hinge released (the command took effect);
* ``lock.right`` / ``.left``: the free wing reached 180 deg and locked;
* ``contact``, ``diverged``: the run-ending events; ``started`` (t = 0), ``finished`` (the end).

Signals (sampled, as published; :data:`SIGNALS` gives each one's unit and source):
the hinges' truth (``theta``, ``theta_dot``, ``M_hinge`` per wing), every channel of
``/truth/loads`` by its name, and the sensors the flight software reads (``encoder.*``, the
IMU's rates and specific force in A's axes, the pressures). The latch switches are not signals:
their ``std_msgs/Bool`` carries no time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .interface import contract as C
from .interface.messages import seconds_of
from .interface.names import CONTACT, DIVERGED, FINISHED, LOCK, RELEASE, STARTED, WING_NAMES

RELEASE_COMMAND = "release_command"  # the flight software's command (the other kinds: names.py)
EVENT_NAMES = (
    STARTED,
    *(f"{RELEASE_COMMAND}.{w}" for w in WING_NAMES),
    *(f"{RELEASE}.{w}" for w in WING_NAMES),
    *(f"{LOCK}.{w}" for w in WING_NAMES),
    CONTACT,
    DIVERGED,
    FINISHED,
)
DEG = 180.0 / math.pi

# signal name -> (unit, what it is); angles in degrees, as an engineer states them
SIGNALS: dict[str, tuple[str, str]] = {
    **{f"theta.{w}": ("deg", f"{w} hinge angle (truth; 180 aligned)") for w in WING_NAMES},
    **{f"theta_dot.{w}": ("deg/s", f"{w} hinge rate (truth)") for w in WING_NAMES},
    **{f"M_hinge.{w}": ("N m", f"{w} hinge moment (truth, as /truth/hinges)") for w in WING_NAMES},
    **{name: ("", f"/truth/loads channel {name}") for name in C.LOAD_NAMES},
    **{f"encoder.{w}": ("deg", f"{w} hinge encoder (NaN: no data)") for w in WING_NAMES},
    **{f"imu.{a}": ("deg/s", f"IMU rate about A's {a.upper()} axis") for a in ("p", "q", "r")},
    **{f"imu.f_{a}": ("m/s^2", f"IMU specific force along A's {a}") for a in "xyz"},
    "pressure.static": ("Pa", "static pressure (NaN: no data)"),
    "pressure.dynamic": ("Pa", "pitot dynamic pressure (NaN: no data)"),
}


@dataclass
class Trace:
    """A run's events (name -> sorted occurrence times, s) and signals (name -> (t, value))."""

    events: dict[str, list[float]] = field(default_factory=dict)
    signals: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def t_end(self) -> float | None:
        """The run's end (its ``finished`` event), None when it did not finish."""
        done = self.events.get(FINISHED)
        return done[-1] if done else None

    def times(self, name: str) -> list[float]:
        """Each occurrence of event ``name`` (s), in order; [] when it never came."""
        return self.events.get(name, [])

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, value) of signal ``name``: empty arrays when the run published none."""
        return self.signals.get(name, (np.empty(0), np.empty(0)))


def _get(msg: Any, key: str) -> Any:
    return msg[key] if isinstance(msg, dict) else getattr(msg, key)


def _seconds(stamp: Any) -> float:
    """A builtin_interfaces/Time in s (messages.seconds_of: 0.3 s reads 0.3)."""
    return seconds_of(_get(stamp, "sec"), _get(stamp, "nanosec"))


def _stamp(msg: Any) -> float:
    """The sim time of a message with a header (s)."""
    return _seconds(_get(_get(msg, "header"), "stamp"))


def _named(msg: Any) -> dict[str, float]:
    """A JointState's ``position`` by ``name``."""
    return dict(zip(_get(msg, "name"), (float(v) for v in _get(msg, "position")), strict=False))


def _hinge_columns(msg: Any, prefix: str, key: str, scale: float) -> dict[str, float]:
    values = [float(v) for v in _get(msg, key)]
    names = list(_get(msg, "name"))
    out = {}
    for w, hinge in zip(WING_NAMES, C.HINGE_NAMES, strict=True):
        if hinge in names and names.index(hinge) < len(values):
            out[f"{prefix}.{w}"] = values[names.index(hinge)] * scale
    return out


def _imu(msg: Any) -> dict[str, float]:
    out = {}
    for key, cov, names, scale in (
        ("angular_velocity", "angular_velocity_covariance", ("p", "q", "r"), DEG),
        ("linear_acceleration", "linear_acceleration_covariance", ("f_x", "f_y", "f_z"), 1.0),
    ):
        v = _get(msg, key)
        flu = {k: float(_get(v, k)) for k in "xyz"}
        no_data = float(_get(msg, cov)[0]) == -1.0  # sensor_msgs' rule for a missing channel
        for name, k, sign in zip(names, "xyz", C.FRD_TO_FLU, strict=True):
            out[f"imu.{name}"] = math.nan if no_data else flu[k] * sign * scale
    return out


def trace_from_messages(messages: Iterable[tuple[str, Any, float]]) -> Trace:
    """The Trace of a run's messages, each (topic, message, log time s); the log time is used
    only by messages that carry no time of their own (none of those the trace reads)."""
    events: dict[str, list[float]] = {}
    rows: dict[str, list[tuple[float, float]]] = {}

    def sample(t: float, values: dict[str, float]) -> None:
        for name, v in values.items():
            rows.setdefault(name, []).append((t, v))

    command_topics = {topic: w for w, topic in C.RELEASE.items()}
    for topic, msg, _log_t in messages:
        if topic == C.EVENTS:
            e = json.loads(_get(msg, "data"))
            kind, wing = e.get("kind"), e.get("wing")
            name = f"{kind}.{wing}" if wing else kind
            if name in EVENT_NAMES:
                events.setdefault(name, []).append(float(e["t"]))
        elif topic in command_topics:
            name = f"{RELEASE_COMMAND}.{command_topics[topic]}"
            events.setdefault(name, []).append(_seconds(_get(msg, "stamp")))  # a Header
        elif topic == C.HINGES:
            t = _stamp(msg)
            sample(t, _hinge_columns(msg, "theta", "position", DEG))
            sample(t, _hinge_columns(msg, "theta_dot", "velocity", DEG))
            sample(t, _hinge_columns(msg, "M_hinge", "effort", 1.0))
        elif topic == C.LOADS:
            sample(_stamp(msg), {k: v for k, v in _named(msg).items() if k in SIGNALS})
        elif topic == C.ENCODERS:
            sample(_stamp(msg), _hinge_columns(msg, "encoder", "position", DEG))
        elif topic == C.IMU:
            sample(_stamp(msg), _imu(msg))
        elif topic in (C.PRESSURE_STATIC, C.PRESSURE_DYNAMIC):
            which = "static" if topic == C.PRESSURE_STATIC else "dynamic"
            sample(_stamp(msg), {f"pressure.{which}": float(_get(msg, "fluid_pressure"))})
    signals = {}
    for name, pts in rows.items():
        pts.sort(key=lambda p: p[0])
        signals[name] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return Trace({k: sorted(v) for k, v in events.items()}, signals)


def save_trace(trace: Trace, path: str | Path) -> None:
    """Write ``trace`` to ``path`` (NumPy .npz: each signal's t and value arrays, the events as
    JSON), whole or not at all: what :func:`load_trace` reads back, float for float."""
    arrays = {"events": np.array(json.dumps(trace.events))}
    for i, (name, (t, v)) in enumerate(sorted(trace.signals.items())):
        arrays[f"name{i}"], arrays[f"t{i}"], arrays[f"v{i}"] = np.array(name), t, v
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)  # a failed write leaves no partial file behind


def load_trace(path: str | Path) -> Trace:
    """The Trace :func:`save_trace` wrote to ``path``."""
    with np.load(path) as z:
        signals = {}
        for i in range(sum(1 for k in z.files if k.startswith("name"))):
            signals[str(z[f"name{i}"])] = (z[f"t{i}"], z[f"v{i}"])
        return Trace(json.loads(str(z["events"])), signals)


def recording_trace(path: str | Path) -> tuple[Trace | None, str | None]:
    """(Trace, None) of a recording (the graph's run of a scenario), or (None, why it gives
    none: it cannot be read, is damaged, or its run did not finish)."""
    from .interface.mcap_reader import RecordingError, read_recording

    try:
        rec = read_recording(path)
    except RecordingError as exc:
        return None, f"its recording cannot be read: {exc}"
    losses = rec.losses()
    if losses:
        return None, "; ".join(losses)
    return trace_from_messages((m.topic, m.msg, m.log_ns * 1e-9) for m in rec.messages), None
