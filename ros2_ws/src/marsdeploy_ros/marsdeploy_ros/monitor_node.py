"""monitor: checks the Table 2 limits and the failure conditions live.

Publishes diagnostic_msgs/DiagnosticArray on /diagnostics (each limit's current margin and level,
and the lock state of each wing), flags a stalled simulator (no loads for ``stall_timeout`` s of
wall time) as an error, and when the simulator reports the end publishes a latched verdict (JSON
on /deployment/verdict) with the status, failure reason, margins and extrema. All limits and the
evaluation are sim_core's.
"""

from __future__ import annotations

import json
import math
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from sim_core.config import config_hash
from sim_core.evaluation import (
    RunningExtrema,
    evaluation_of,
    limit_bounds,
    margins_from_extrema,
)
from sim_core.fileio import atomic_write_text
from sim_core.interface import contract as C
from sim_core.interface import names as N
from sim_core.interface.messages import seconds_of
from sim_core.interface.streams import joint_state

from . import qos as Q
from .common import (
    ParameterError,
    announce_config,
    declare,
    declare_config,
    declare_run,
    extra_publishers,
    log_scenario,
    make_executor,
    of_this_run,
    reload_config,
    run_node,
    seconds,
    stamp,
)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


REQUIRED = ("load_factor", "M_hinge_B", "M_hinge_C", "M_bending")  # and all LOAD_NAMES kept


class Monitor(Node):
    def __init__(self) -> None:
        super().__init__("monitor")
        self.cfg = declare_config(self)  # the limits (Table 2) and the evaluation
        self.stall_timeout = declare(
            self,
            "stall_timeout",
            2.0,
            "s of wall time without data before the simulator counts as stalled",
            0.01,
            3600.0,
        )
        self.every = declare(self, "diagnostics_every", 20, "publish diagnostics every N samples")
        self.verdict_timeout = declare(
            self,
            "verdict_timeout",
            10.0,
            "s of wall time after the end to wait for every sample",
            0.0,
            3600.0,
        )
        self.warn_fraction = declare(
            self,
            "warn_fraction",
            0.1,
            "WARN when a margin is below this fraction of its limit",
            0.0,
            1.0,
        )
        self.verdict_file = declare(self, "verdict_file", "", "also write the verdict JSON here")
        self.exit_on_verdict = declare(self, "exit_on_verdict", True, "exit after the verdict")
        self.wait_subscribers = declare(
            self,
            "wait_for_subscribers",
            0,
            "subscribers (e.g. a recorder) the diagnostics and verdict "
            "must have before the monitor takes data",
        )
        self.startup_timeout = declare(
            self, "startup_timeout", 30.0, "s to wait for them", 0.0, 3600.0
        )
        if self.every < 1:
            raise ParameterError(f"parameter 'diagnostics_every' must be >= 1, got {self.every}")
        self.confirm_nodes = declare(
            self,
            "confirm_nodes",
            ["simulator", "release_sequencer"],
            "nodes that must report running this monitor's configuration",
        )
        self.suite = declare(self, "suite", False, "wait for /deployment/scenario resets")
        declare_run(self)
        self.scenario: str | None = None
        self.configs_by_scenario: dict[str | None, dict[str, dict]] = {}
        self.reset(self.cfg)
        self.exit_code = 0
        self.pub_diag = self.create_publisher(DiagnosticArray, C.DIAGNOSTICS, Q.STREAM)
        self.pub_verdict = self.create_publisher(String, C.VERDICT, Q.LATCHED)
        # Subscribe only once our own outputs are matched: the simulator waits for these
        # subscriptions, so nothing the monitor says can be lost to a late-discovered recorder.
        deadline = time.monotonic() + self.startup_timeout
        while (
            time.monotonic() < deadline
            and min(
                self.pub_diag.get_subscription_count(), self.pub_verdict.get_subscription_count()
            )
            < self.wait_subscribers
        ):
            time.sleep(0.02)
        self.create_subscription(JointState, C.LOADS, self.on_loads, Q.STREAM, raw=True)
        self.create_subscription(String, C.EVENTS, self.on_event, Q.EVENT_LOG)
        self.create_subscription(String, C.NODE_CONFIG, self.on_node_config, Q.EVENT_LOG)
        if self.suite:
            self.pub_config = self.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)
        else:
            self.pub_config = announce_config(self, self.cfg)
        for w in C.WINGS:
            self.create_subscription(
                Header,
                C.RELEASE_APPLIED[w],
                lambda m, w=w: self.release_time.__setitem__(w, seconds(m.stamp)),
                Q.LATCHED,
            )
        self.create_timer(0.1, self.check_stall)

    def reset(self, cfg, scenario: str | None = None) -> None:
        """A new run (a suite's next scenario): its configuration, no data, no verdict."""
        self.cfg = cfg
        self.scenario = scenario
        self.limits = self.cfg.limits
        self.config_hash = config_hash(self.cfg)
        # node -> its NODE_CONFIG report for this scenario (reports may come before the reset)
        self.node_configs = self.configs_by_scenario.setdefault(scenario, {})
        # the loads samples' extremes as they come (peak-refined, held), their count and the
        # last one's time (s): the verdict's evaluation without keeping the run
        self.extrema = RunningExtrema(self.cfg.evaluation.load_factor)
        self.t_last: float | None = None
        self.lock_time: dict[str, float | None] = {"right": None, "left": None}
        self.release_time: dict[str, float | None] = {"right": None, "left": None}
        self.failure: str | None = None
        self.finished: dict | None = None
        self.finished_wall = 0.0
        self.last_data = None  # wall time of the last loads message
        self.stalled = False
        self.done = False
        self.diag_count = 0
        self.out_of_order: list[str] = []  # loads stamps that did not move forward
        self.foreign = {}  # topic -> messages of another run seen (common.of_this_run)

    def on_scenario(self, msg: String) -> None:
        sc = json.loads(msg.data)
        if not of_this_run(self, sc, C.SCENARIO):
            return
        log_scenario(self, sc["id"])
        try:
            cfg = reload_config(self, sc["config_file"])
        except Exception as exc:
            self.get_logger().error(f"scenario {sc.get('id')}: {exc}")
            return
        self.reset(cfg, sc["id"])
        self.verdict_file = sc.get("verdict_file", "")
        announce_config(self, cfg, self.scenario, self.pub_config)

    # ---- data ------------------------------------------------------------------------------
    def on_loads(self, data: bytes) -> None:
        """A /truth/loads sample, read from its CDR bytes (interface.streams.joint_state)."""
        self.last_data = time.monotonic()
        if self.stalled:
            self.stalled = False
            self.get_logger().info("simulator data resumed")
        try:
            (sec, nanosec), names, position = joint_state(data)
        except ValueError:  # another encapsulation than rmw_fastrtps' little-endian CDR
            try:
                m = deserialize_message(data, JointState)
            except Exception as exc:  # rclpy raises its own kinds
                self.get_logger().error(f"unreadable loads message: {exc}")
                return
            sec, nanosec = m.header.stamp.sec, m.header.stamp.nanosec
            names, position = list(m.name), list(m.position)
        values = dict(zip(names, position, strict=False))
        missing = [n for n in REQUIRED if n not in values]
        if missing:
            self.get_logger().error(f"loads message lacks {missing}")
            return
        t = seconds_of(sec, nanosec)
        if self.t_last is not None and t <= self.t_last and len(self.out_of_order) < 5:
            # one simulator publishes its samples in time order, once each: a stamp that does
            # not move forward is another simulator's on this domain
            self.out_of_order.append(f"t = {t:.6g} s after t = {self.t_last:.6g} s")
        try:
            self.extrema.add(t, values)
        except ValueError as exc:  # other names than the samples before
            self.get_logger().error(f"loads message at t = {t:.6g} s: {exc}")
            return
        self.t_last = t
        if self.extrema.n % self.every == 0:
            self.publish_diagnostics()
        self.maybe_verdict()

    def on_event(self, msg: String) -> None:
        e = json.loads(msg.data)
        if not of_this_run(self, e, C.EVENTS):
            return
        kind = e.get("kind")
        if kind == N.LOCK:
            self.lock_time[e["wing"]] = e["t"]
        elif kind in N.RUN_ENDING:
            self.failure = N.failure_text(kind, e.get("detail", ""))
        elif kind == N.FINISHED and e.get("error") is not None:
            self.done = True  # the scenario ended as an error: no verdict (the simulator says why)
            self.get_logger().error(f"the run ended as an error: {e['error'].get('text')}")
        elif kind == N.FINISHED and self.finished is None:
            self.finished = e
            self.release_time.update({k: v for k, v in e.get("release_time", {}).items()})
            self.lock_time.update(
                {k: v for k, v in e.get("lock_time", {}).items() if v is not None}
            )
            if e.get("failure"):
                self.failure = e["failure"]
            self.finished_wall = time.monotonic()
            self.maybe_verdict()

    def on_node_config(self, msg: String) -> None:
        d = json.loads(msg.data)
        if d.get("node") == self.get_name() or not of_this_run(self, d, C.NODE_CONFIG):
            return
        sid = d.get("scenario")
        self.configs_by_scenario.setdefault(sid, {})[d.get("node", "?")] = d
        if sid != self.scenario:
            return
        if d.get("config_hash") != self.config_hash:
            self.get_logger().error(
                f"node '{d.get('node')}' runs configuration "
                f"{d.get('config_hash')}, the monitor {self.config_hash}"
            )
        self.maybe_verdict()

    def config_check(self) -> dict:
        """Which configuration each node reported, and whether they all run the monitor's."""
        confirmed = {n: d.get("config_hash") for n, d in sorted(self.node_configs.items())}
        confirmed[self.get_name()] = self.config_hash
        missing = [n for n in self.confirm_nodes if n not in confirmed]
        differ = [n for n, h in confirmed.items() if h != self.config_hash]
        problems = [
            f"node '{n}' runs configuration {confirmed[n]} "
            f"(T_SR {self.node_configs[n].get('T_SR')} s, F {self.node_configs[n].get('F')}), "
            f"not {self.config_hash} (T_SR {self.cfg.deployment.T_SR} s, F "
            f"{self.cfg.deployment.F})"
            for n in differ
        ]
        problems += [f"node '{n}' never reported its configuration" for n in missing]
        return {
            "hash": self.config_hash,
            "confirmed": confirmed,
            "agree": not problems,
            "problems": problems,
        }

    def maybe_verdict(self, force: bool = False) -> None:
        """The verdict, once every loads sample the simulator says it published is in (topics
        are not ordered against each other) and every node in ``confirm_nodes`` has reported its
        configuration, or after ``verdict_timeout`` without them."""
        if self.finished is None or self.done:
            return
        expected = self.finished.get("published", {}).get(C.LOADS, 0)
        unconfirmed = [n for n in self.confirm_nodes if n not in self.node_configs]
        if (self.extrema.n >= expected and not unconfirmed) or force:
            if self.extrema.n < expected:
                self.get_logger().warn(f"verdict from {self.extrema.n} of {expected} samples")
            self.publish_verdict()

    # ---- checks ------------------------------------------------------------------------------
    def _margins(self) -> dict[str, float]:
        return margins_from_extrema(
            self.extrema.extrema(), self.limits, self.cfg.evaluation.load_factor
        )

    def _level(self, name: str, m: float) -> int:
        lo, hi = limit_bounds(self.limits)[name]
        span = hi - (lo or 0.0)  # the hinge moment's range runs from zero
        if m < 0:
            return ERROR
        return WARN if m < self.warn_fraction * span else OK

    def publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = stamp(self.t_last) if self.extrema.n else stamp(0.0)
        if self.extrema.n:
            # the latest sample, as evaluated (the hinge moment from its two hinges)
            cur = {k: self.extrema.last(k) for k in (*REQUIRED, "hinge_moment")}
            cur["wing_bending"] = cur["M_bending"]
            for name, m in self._margins().items():
                lvl = self._level(name, m)
                arr.status.append(
                    DiagnosticStatus(
                        level=lvl,
                        name=f"deployment/{name}",
                        hardware_id="marsdeploy",
                        message=(
                            "limit violated"
                            if lvl == ERROR
                            else "near limit"
                            if lvl == WARN
                            else "within limits"
                        )
                        + f" (margin {m:+.3f})",
                        values=[
                            KeyValue(key="value", value=f"{cur[name]:.6g}"),
                            KeyValue(key="margin", value=f"{m:.6g}"),
                        ],
                    )
                )
        for w in C.WINGS:
            lt = self.lock_time[w]
            arr.status.append(
                DiagnosticStatus(
                    level=OK,
                    name=f"deployment/{w}_wing",
                    hardware_id="marsdeploy",
                    message="locked"
                    if lt is not None
                    else ("released" if self.release_time[w] is not None else "folded"),
                    values=[KeyValue(key="lock_time", value="" if lt is None else f"{lt:.6f}")],
                )
            )
        cc = self.config_check()
        if cc["problems"] and (
            self.finished is not None
            or any(h != self.config_hash for h in cc["confirmed"].values())
        ):
            arr.status.append(
                DiagnosticStatus(
                    level=ERROR,
                    name="deployment/config",
                    hardware_id="marsdeploy",
                    message="; ".join(cc["problems"]),
                )
            )
        if self.failure:
            arr.status.append(
                DiagnosticStatus(
                    level=ERROR,
                    name="deployment/failure",
                    hardware_id="marsdeploy",
                    message=self.failure,
                )
            )
        if self.stalled:
            arr.status.append(
                DiagnosticStatus(
                    level=ERROR,
                    name="deployment/simulator",
                    hardware_id="marsdeploy",
                    message=f"simulator stalled: no data for more than {self.stall_timeout:g} s",
                )
            )
        self.pub_diag.publish(arr)
        self.diag_count += 1

    def check_stall(self) -> None:
        if self.finished is not None:
            if not self.done and time.monotonic() - self.finished_wall > self.verdict_timeout:
                self.maybe_verdict(force=True)
            return
        if self.last_data is None or self.stalled:
            return
        if time.monotonic() - self.last_data > self.stall_timeout:
            self.stalled = True
            self.get_logger().error(f"simulator stalled: no data for {self.stall_timeout:g} s")
            self.publish_diagnostics()

    def verdict(self) -> dict:
        if not self.extrema.n:
            return {
                "status": N.FAILURE,
                "failure_reason": "no data received",
                "margins": {},
                "config": self.config_check(),
                **({} if self.scenario is None else {"scenario": self.scenario}),
            }
        t_end = self.finished["t"] if self.finished else self.t_last
        ev = evaluation_of(
            self.extrema.extrema(),
            self.limits,
            self.lock_time,
            t_end,
            self.failure,
            self.cfg.evaluation.load_factor,
        )
        d = ev.to_dict()
        d.update(
            {
                "t_end": t_end,
                "samples": self.extrema.n,
                "release_time": self.release_time,
                "F": (self.finished or {}).get("F"),
                "published": (self.finished or {}).get("published", {}),
                "diagnostics_published": self.diag_count,
                "wall_time": (self.finished or {}).get("wall_time"),
                "config": self.config_check(),
            }
        )
        if self.scenario is not None:
            d["scenario"] = self.scenario
        d[C.RUN_KEY] = self.run_id
        isolation = self.isolation_problems()
        if isolation:
            d["error"] = N.run_error(
                N.INTERFERENCE,
                "another run shares this ROS domain: " + "; ".join(isolation),
                node=self.get_name(),
            )
        return d

    def isolation_problems(self) -> list[str]:
        """What shows that another run's data reached this one: loads stamps that did not move
        forward, more samples than the simulator published, a second publisher of the loads or
        the events, JSON messages of another run."""
        out = (
            [f"/truth/loads out of order ({', '.join(self.out_of_order)})"]
            if self.out_of_order
            else []
        )
        expected = (self.finished or {}).get("published", {}).get(C.LOADS)
        if expected is not None and self.extrema.n > expected:
            out.append(f"{self.extrema.n} loads samples received, {expected} published")
        out += extra_publishers(self, {C.LOADS: 1, C.EVENTS: 1})
        out += [f"{n} message(s) of another run on {t}" for t, n in self.foreign.items()]
        return out

    def publish_verdict(self) -> None:
        self.publish_diagnostics()
        d = self.verdict()
        text = json.dumps(
            d, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x
        )
        if self.verdict_file:  # first: a suite's simulator ends on the message (fsil reads both)
            atomic_write_text(self.verdict_file, text + "\n")
        self.pub_verdict.publish(String(data=text))
        self.get_logger().info(
            f"verdict: {d['status']} {d.get('failure_reason') or ''} margins {d.get('margins')}"
        )
        self.done = True


def spin(node: Monitor) -> None:
    executor = make_executor("monitor")  # one executor for the whole run: cheap per callback
    executor.add_node(node)
    while rclpy.ok() and not (node.done and node.exit_on_verdict and not node.suite):
        executor.spin_once(timeout_sec=0.1)
    if node.done:
        from rclpy.duration import Duration

        node.pub_verdict.wait_for_all_acked(timeout=Duration(seconds=5.0))
        node.pub_diag.wait_for_all_acked(timeout=Duration(seconds=5.0))


def main() -> None:
    raise SystemExit(run_node(Monitor, spin))


if __name__ == "__main__":
    main()
