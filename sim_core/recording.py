"""Write an offline simulation (``simulate --mcap FILE``) as MCAP with the graph's topics and types.

Same channels, schemas and QoS metadata as a recording of the ROS graph, so every run can be
inspected, evaluated, exported and replayed with the same tools. Messages are encoded to CDR by
:mod:`sim_core.interface.cdr` from the ros2msg definitions (the .msg files of the installed
message packages; no rclpy). Log and publish times are the sim time (nanoseconds from the drop),
the rate is the config's ``output.dt_s``. Besides the graph's topics, the aircraft's shape
(``/aircraft/geometry``, once) and its transforms (``/tf_static`` once, ``/tf`` at every sample),
as the graph's recorder writes them, so Foxglove and RViz show the aircraft.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import numpy as np

from .evaluation import LoadsBlock, evaluate_series, hold_rows
from .geometry import hinge_lines, plate_boxes
from .interface import contract as C
from .interface import messages as M
from .interface.cdr import encoder
from .interface.mcap_writer import McapRos2Writer, RecordingError, contract_qos
from .interface.names import FINISHED, RELEASE, RUN_ENDING, STARTED, WING_NAMES, failure_text
from .sampling import sample
from .simulation import SimulationResult


def write_mcap(result: SimulationResult, path: str | Path, dt: float | None = None) -> dict:
    """Write ``result`` to ``path``; returns per-topic message counts. The file is written beside
    ``path`` under a temporary name and renamed when whole: a failure (a full disk, an
    interruption) leaves no half-written recording behind, nor the temporary file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with McapRos2Writer(tmp) as w:
            w.custom_data["source"] = "mars-deploy simulate --mcap"
            for topic, msg, t_s in simulation_messages(result, dt):
                ty = C.TOPIC_TYPES[topic]
                w.add_topic(topic, ty, [contract_qos(topic)])
                ns = int(round(t_s * 1e9))
                w.write(topic, encoder(ty)(msg), log_time_ns=ns, publish_time_ns=ns)
            counts = {name: topic.count for name, topic in w.topics.items()}
        os.replace(tmp, path)
        return counts
    except RecordingError as exc:  # a write the machine refused: name the file the user asked for
        refused = exc.__cause__
        if not isinstance(refused, OSError):
            raise
        refused.filename = str(path)
        raise refused from None
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(path)
        raise
    finally:
        tmp.unlink(missing_ok=True)


def simulation_messages(
    result: SimulationResult, dt: float | None = None
) -> list[tuple[str, dict, float]]:
    """The messages a graph run of ``result`` publishes (and its recorder writes), in time order,
    as (topic, message as a dict of its fields, sim time in s): what :func:`write_mcap` writes
    and what ``simulate --scenario`` checks a scenario's events and signals on
    (:mod:`sim_core.trace`). ``dt``: the output period (s; the config's ``output.dt_s``)."""
    cfg = result.config
    dt = cfg.output.dt_s if dt is None else dt
    if dt <= 0:
        dt = 0.005
    t, y, aux = result.resample(dt)
    out: list[tuple[str, dict, float]] = []
    counts: Counter[str] = Counter()

    def put(topic: str, msg: dict, t_s: float) -> None:
        counts[topic] += 1
        out.append((topic, msg, t_s))

    def event(kind: str, t_s: float, **extra) -> None:
        put(C.EVENTS, {"data": json.dumps({"t": t_s, "kind": kind, **extra})}, t_s)

    event(
        STARTED,
        0.0,
        F=cfg.deployment.F,
        rate_hz=1.0 / dt,
        real_time_factor=0.0,
        config=cfg.to_dict(),
        offline=True,
    )
    put(
        C.GEOMETRY,
        M.geometry_markers(plate_boxes(result.model), hinge_lines(result.model)),
        0.0,
    )
    put(C.TF_STATIC, M.tf_static(), 0.0)
    pending = sorted(result.events, key=lambda e: e.t)
    bs = np.empty((3, 13))
    loads_rows: list[list[float]] = []
    frames = list(result.flight.frames) if result.flight is not None else []
    # the flight software's release commands, as the sequencer node publishes them: a Header
    # on /deployment/release/<wing> stamped with the commanded time, sent when issued
    commands = sorted(result.flight.commands, key=lambda c: c["t"]) if result.flight else []
    commanded = sorted({c["wing"] for c in commands})

    sent: set[str] = set()

    def commands_until(t_s: float) -> None:
        while commands and commands[0]["t"] <= t_s + 1e-12:
            c = commands.pop(0)
            if c["wing"] in sent:  # a repeat: the sequencer node sends one per wing
                continue
            sent.add(c["wing"])
            put(C.RELEASE[c["wing"]], M.header(c["t_cmd"], c["wing"]), c["t"])

    for k in range(len(t)):
        tk = float(t[k])
        while frames and frames[0].t <= tk + 1e-12:  # the sensor samples up to now
            f = frames.pop(0)
            for topic, msg in M.sensor_messages(f):
                put(topic, msg, f.t)
        commands_until(tk)
        while pending and pending[0].t <= tk + 1e-12:
            e = pending.pop(0)
            if e.kind == RELEASE:
                put(C.RELEASE_APPLIED[e.wing], M.header(e.t, e.wing), e.t)
            event(e.kind, e.t, wing=e.wing, detail=e.detail)  # "contact" ends the run
        t_prev = float(t[k - 1]) if k else -1.0
        rows = hold_rows(result.t, t_prev, tk)  # peak hold, as the simulator node's
        between = LoadsBlock(result.t[rows], result.aux[rows])
        s = sample(result.model.P, y[k], aux[k], bs, result.config.evaluation.load_factor, between)
        put(C.CLOCK, {"clock": M.stamp(tk)}, tk)
        for i, b in enumerate(C.BODY_FRAMES):
            put(C.ODOM[b], M.odometry(s, i, tk), tk)
        put(C.TF, M.tf_bodies(s, tk), tk)
        put(C.HINGES, M.hinges(s, tk), tk)
        put(C.LOADS, M.loads(s, tk), tk)
        loads_rows.append(s.loads)
    commands_until(float("inf"))
    for e in pending:
        event(e.kind, e.t, wing=e.wing, detail=e.detail)
    for f in frames:
        for topic, msg in M.sensor_messages(f):
            put(topic, msg, f.t)
    t_end = float(t[-1])
    ev = result.evaluation
    # what the simulator node would count: not the sequencer's commands, not the transforms
    # a graph's recorder derives
    not_simulator = {*C.RELEASE.values(), *(t for t, _, _ in C.DERIVED_TOPIC_SPECS)}
    published = {n: c for n, c in counts.items() if n not in not_simulator}
    published[C.EVENTS] = published.get(C.EVENTS, 0) + 1
    rel = {
        w_: next((e.t for e in result.events if e.kind == RELEASE and e.wing == w_), None)
        for w_ in WING_NAMES
    }
    stop = next((e for e in result.events if e.kind in RUN_ENDING), None)
    # the run's own end, as the simulator node reports it
    failure = None if stop is None else failure_text(stop.kind, stop.detail)
    event(
        FINISHED,
        t_end,
        wall_time=result.wall_time,
        failure=failure,
        release_time=rel,
        lock_time=ev.lock_time,
        commanded=commanded,
        published=published,
        F=cfg.deployment.F,
    )
    # the verdict a monitor would give from these samples (simulate's own, from every
    # integrator step, is kept beside it)
    series = {n: np.array([row[i] for row in loads_rows]) for i, n in enumerate(C.LOAD_NAMES)}
    mon = evaluate_series(
        t, series, cfg.limits, ev.lock_time, t_end, failure, cfg.evaluation.load_factor
    )
    verdict = mon.to_dict()
    verdict.update(
        {
            "t_end": t_end,
            "samples": len(t),
            "release_time": rel,
            "F": cfg.deployment.F,
            "source": "simulate --mcap",
            "simulate_margins": ev.margins,
            "simulate_status": ev.status,
        }
    )
    put(C.VERDICT, {"data": json.dumps(verdict)}, t_end)
    return out
