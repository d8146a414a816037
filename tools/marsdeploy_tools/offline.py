"""Write an offline simulation (``simulate --mcap FILE``) as MCAP with the graph's topics and types.

Same channels, schemas and QoS metadata as a recording of the ROS graph, so every run can be
inspected, evaluated, exported and replayed with the same tools. Messages are encoded to CDR by
mcap-ros2-support from the ros2msg definitions; no ROS install is needed. Log and publish times
are the sim time (nanoseconds from the drop), the rate is the config's ``output.dt_s``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from marsdeploy_ros import contract as C
from marsdeploy_ros.convert import sample
from marsdeploy_ros.mcap_recording import McapRos2Writer, qos_from_spec
from marsdeploy_ros.ros2msg import full_definition
from mcap_ros2._dynamic import serialize_dynamic

from sim_core.simulation import SimulationResult


def _time(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _header(t: float, frame: str = "") -> dict:
    return {"stamp": _time(t), "frame_id": frame}


def write_mcap(result: SimulationResult, path: str | Path, dt: float | None = None) -> dict:
    """Write ``result`` to ``path``; returns per-topic message counts."""
    cfg = result.config
    dt = cfg.output.dt_s if dt is None else dt
    if dt <= 0:
        dt = 0.005
    t, y, aux = result.resample(dt)
    specs = {name: (ty, q) for name, ty, q in C.TOPIC_SPECS}
    encoders: dict[str, object] = {}

    def enc(type_name: str):
        if type_name not in encoders:
            fns = serialize_dynamic(type_name, full_definition(type_name))
            short = type_name.replace("/msg/", "/")
            encoders[type_name] = fns.get(type_name) or fns[short]
        return encoders[type_name]

    with McapRos2Writer(path) as w:
        w.custom_data["source"] = "mars-deploy simulate --mcap"

        def put(topic: str, msg: dict, t_s: float) -> None:
            ty, q = specs[topic]
            w.add_topic(topic, ty, [qos_from_spec(C.QOS_SPEC[q])])
            ns = int(round(t_s * 1e9))
            w.write(topic, enc(ty)(msg), log_time_ns=ns, publish_time_ns=ns)

        def event(kind: str, t_s: float, **extra) -> None:
            put(C.EVENTS, {"data": json.dumps({"t": t_s, "kind": kind, **extra})}, t_s)

        event("started", 0.0, F=cfg.deployment.F, rate_hz=1.0 / dt, real_time_factor=0.0,
              config=cfg.to_dict(), offline=True)  # fmt: skip
        pending = sorted(result.events, key=lambda e: e.t)
        bs = np.empty((3, 13))
        loads_rows: list[list[float]] = []
        for k in range(len(t)):
            tk = float(t[k])
            while pending and pending[0].t <= tk + 1e-12:
                e = pending.pop(0)
                if e.kind == "release":
                    put(C.RELEASE_APPLIED[e.wing], _header(e.t, e.wing), e.t)
                event(e.kind, e.t, wing=e.wing, detail=e.detail)  # "contact" ends the run
            t_prev = float(t[k - 1]) if k else -1.0
            between = result.aux[(result.t > t_prev) & (result.t <= tk + 1e-12)]  # peak hold
            s = sample(result.model.P, y[k], aux[k], bs, result.config.evaluation.load_factor,
                       between)  # fmt: skip
            put(C.CLOCK, {"clock": _time(tk)}, tk)
            for i, b in enumerate(C.BODY_FRAMES):
                p, o, v, wv = s.position[i], s.orientation[i], s.linear[i], s.angular[i]
                put(C.ODOM[b], {
                    "header": _header(tk, C.FRAME_INERTIAL), "child_frame_id": b,
                    "pose": {"pose": {"position": dict(zip("xyz", p, strict=True)),
                                      "orientation": dict(zip("wxyz", o, strict=True))},
                             "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": dict(zip("xyz", v, strict=True)),
                                        "angular": dict(zip("xyz", wv, strict=True))},
                              "covariance": [0.0] * 36},
                }, tk)  # fmt: skip
            put(C.HINGES, {"header": _header(tk), "name": list(C.HINGE_NAMES),
                           "position": s.hinge_position, "velocity": s.hinge_velocity,
                           "effort": s.hinge_effort}, tk)  # fmt: skip
            put(C.LOADS, {"header": _header(tk), "name": list(C.LOAD_NAMES),
                          "position": s.loads, "velocity": [], "effort": []}, tk)  # fmt: skip
            loads_rows.append(s.loads)
        for e in pending:
            event(e.kind, e.t, wing=e.wing, detail=e.detail)
        t_end = float(t[-1])
        ev = result.evaluation
        published = {name: topic.count for name, topic in w.topics.items()}
        published[C.EVENTS] = published.get(C.EVENTS, 0) + 1
        rel = {w_: next((e.t for e in result.events if e.kind == "release" and e.wing == w_), None)
               for w_ in ("right", "left")}  # fmt: skip
        stop = next((e for e in result.events if e.kind in ("contact", "diverged")), None)
        failure = None
        if stop is not None:  # the run's own end, as the simulator node reports it
            failure = ("wing contact: right wing tip touched the left wing"
                       if stop.kind == "contact" else stop.detail)  # fmt: skip
        event(
            "finished",
            t_end,
            wall_time=result.wall_time,
            failure=failure,
            release_time=rel,
            lock_time=ev.lock_time,
            published=published,
            F=cfg.deployment.F,
        )
        # the verdict a monitor would give from these samples (simulate's own, from every
        # integrator step, is kept beside it)
        from sim_core.evaluation import evaluate_series

        series = {n: np.array([row[i] for row in loads_rows]) for i, n in enumerate(C.LOAD_NAMES)}
        mon = evaluate_series(t, series, cfg.limits, ev.lock_time, t_end, failure,
                              cfg.evaluation.load_factor)  # fmt: skip
        verdict = mon.to_dict()
        verdict.update({"t_end": t_end, "samples": len(t), "release_time": rel,
                        "F": cfg.deployment.F, "source": "simulate --mcap",
                        "simulate_margins": ev.margins, "simulate_status": ev.status})  # fmt: skip
        put(C.VERDICT, {"data": json.dumps(verdict)}, t_end)
        return {name: topic.count for name, topic in w.topics.items()}
