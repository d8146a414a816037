"""Small shared pieces: parameter declaration with descriptors, the one way every node loads the
sim_core configuration, time stamps, node entry points."""

from __future__ import annotations

import contextlib
import faulthandler
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Imu, JointState
from std_msgs.msg import Bool, String

from sim_core import Config, ConfigError, load_config
from sim_core.config import config_hash, parse_set
from sim_core.interface import contract as C
from sim_core.interface.dds import use_loopback
from sim_core.interface.messages import seconds_of, stamp_pair
from sim_core.interface.names import SCENARIO_LOG_MARK
from sim_core.interrupts import Interrupted

from . import qos as Q
from .processes import STACK_SIGNAL

EXIT_BAD_PARAMETER = 2
# A node closing (its files, its participant) ignores stop signals so that a second one cannot
# cut the closing short; a closing that has not ended after this long is stuck (a DDS shutdown
# that spins, say) and the process ends itself hard, so that a node whose parent died while it
# closed (and so will never get the parent's SIGKILL) cannot live on. Above the parents' grace
# (processes.STOP_GRACE_S, 5 s: they kill it first) and the recorder's longest close (an MCAP's
# summary: well under a second).
CLOSE_LIMIT_S = 10.0
EXIT_CLOSE_STUCK = 124
_HARD_EXIT = os._exit  # the real one (sim_core.sequencers stands in for it during user code)

# Parameters every config-reading node declares: shorthands for one config key each (NaN: the
# configuration's own value). They only add overrides, so a node given the same config_file and
# overrides as the others runs the same configuration, and one given a shorthand of its own is
# caught by the monitor's configuration check.
CONFIG_SHORTHANDS = {
    "F": "deployment.F",
    "T_SL": "deployment.T_SL",
    "T_SR": "deployment.T_SR",
    "initial_speed_mps": "initial.speed_mps",
    "gust_mps": "gust.speed_mps",
    "initial_pitch_deg": "initial.pitch_deg",
    "initial_height_m": "initial.height_m",
}


class ParameterError(ValueError):
    """A parameter has a bad value; the message names it."""


def declare(
    node: Node,
    name: str,
    default,
    description: str,
    low: float | None = None,
    high: float | None = None,
):
    """Declare a parameter with a descriptor (and a range for floats) and return its value."""
    desc = ParameterDescriptor(description=description)
    ranged = isinstance(default, float) and not math.isnan(default)
    if ranged and (low is not None or high is not None):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=-1e300 if low is None else low,
                to_value=1e300 if high is None else high,
                step=0.0,
            )
        ]
    try:
        value = node.declare_parameter(name, default, desc).value
    except Exception as exc:  # rclpy raises several types for a bad override
        raise ParameterError(f"parameter '{name}': {exc}") from None
    if isinstance(default, float):
        if isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, float):
            raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
        if math.isinf(value) or (math.isnan(value) and not math.isnan(default)):
            raise ParameterError(f"parameter '{name}' must be a finite number, got {value!r}")
        if not math.isnan(value) and (
            (low is not None and value < low) or (high is not None and value > high)
        ):
            raise ParameterError(f"parameter '{name}' must lie in [{low}, {high}], got {value}")
    return value


def declare_config(node: Node) -> Config:
    """Declare ``config_file``, ``overrides`` and the shorthands, and load the configuration
    (defaults, then the file, then the overrides, then the shorthands). A bad value raises
    ParameterError naming the key."""
    config_file = declare(node, "config_file", "", "sim_core YAML config ('' = shipped defaults)")
    overrides = declare(node, "overrides", [""], "config overrides, 'section.key=value' each")
    short = {
        p: declare(node, p, math.nan, f"shorthand for overrides {key}=... (NaN: config)")
        for p, key in CONFIG_SHORTHANDS.items()
    }
    try:
        over = parse_set([o for o in overrides if o])
        for p, key in CONFIG_SHORTHANDS.items():
            if not math.isnan(short[p]):
                over[key] = short[p]
        node.config_overrides = over  # kept: a suite's scenario reloads with the same
        return load_config(config_file or None, over)
    except ConfigError as exc:
        raise ParameterError(str(exc)) from None


def declare_run(node: Node) -> str:
    """Declare ``run_id``: the id of the run this node belongs to ('' = an untagged run, e.g.
    nodes started by hand). It tags every JSON message the node sends (contract.RUN_KEY), and
    one of another run is ignored (:func:`of_this_run`)."""
    node.run_id = declare(node, "run_id", "", "the run's id, in every JSON message ('' = none)")
    return node.run_id


def tag(node: Node, d: dict) -> String:
    """A JSON message of this node's run (contract.RUN_KEY)."""
    return String(data=json.dumps({**d, C.RUN_KEY: getattr(node, "run_id", "")}))


def of_this_run(node: Node, d: dict, topic: str) -> bool:
    """Whether a received JSON message belongs to this node's run; one of another run is logged
    once per topic and counted in ``node.foreign`` (topic -> count). A node without a run id
    (started by hand, e.g. a monitor fed by ``mcap replay``) takes every run's."""
    mine = getattr(node, "run_id", "")
    if not mine or d.get(C.RUN_KEY, "") == mine:
        return True
    foreign = node.__dict__.setdefault("foreign", {})
    if topic not in foreign:
        node.get_logger().error(
            f"a message of another run ({d.get(C.RUN_KEY)!r}) on {topic}: another graph shares "
            "this ROS domain; it is ignored"
        )
    foreign[topic] = foreign.get(topic, 0) + 1
    return False


def extra_publishers(node: Node, expected: dict[str, int]) -> list[str]:
    """The streams with more publishers in the ROS graph than ``expected`` (topic -> count):
    another run on this domain (contract.RUN_KEY's rule for the typed streams)."""
    out = []
    for topic, n in expected.items():
        have = node.count_publishers(topic)
        if have > n:
            out.append(f"{topic} has {have} publishers, {n} expected")
    return out


def reload_config(node: Node, config_file: str) -> Config:
    """A suite's next scenario: its configuration file, then this node's own ``overrides`` and
    shorthands (as at start), so a node given a value of its own is caught per scenario too."""
    return load_config(config_file or None, getattr(node, "config_overrides", {}))


def announce_config(node: Node, cfg: Config, scenario: str | None = None, pub=None):
    """Publish, latched, which configuration this node runs (topic NODE_CONFIG); in a suite
    with the scenario id, which is also the node's "ready" for that scenario."""
    if pub is None:
        pub = node.create_publisher(String, C.NODE_CONFIG, Q.EVENT_LOG)
    d = cfg.deployment
    msg = {
        "node": node.get_name(),
        "config_hash": config_hash(cfg),
        "F": d.F,
        "T_SL": d.T_SL,
        "T_SR": d.T_SR,
    }
    if scenario is not None:
        msg["scenario"] = scenario
    pub.publish(tag(node, msg))
    return pub


def make_executor(node: str = "") -> Executor:
    """rclpy's EventsExecutor (C++ event queue; measured 1.7x the steps per second of the
    SingleThreadedExecutor in a two-process lockstep loop here), else the SingleThreadedExecutor."""
    choice = os.environ.get(f"MARSDEPLOY_EXECUTOR_{node}", os.environ.get("MARSDEPLOY_EXECUTOR"))
    if (choice or "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:  # an rclpy without it
            pass
    return SingleThreadedExecutor()


# the rclpy message class of each sensor topic of the contract
SENSOR_TYPES = {
    C.IMU: Imu,
    C.ENCODERS: JointState,
    C.PRESSURE_STATIC: FluidPressure,
    C.PRESSURE_DYNAMIC: FluidPressure,
    **{C.LATCH[w]: Bool for w in C.WINGS},
}


def to_dict(msg):
    """An rclpy message as nested dicts and lists (the layout of sim_core.interface.messages)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: to_dict(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("array", "ndarray"):
        return [to_dict(v) for v in msg]
    return msg


def _element_class(msg, field: str):
    """The message class of the elements of a sequence field (e.g. Marker of MarkerArray.markers)."""
    import importlib

    slot = msg.SLOT_TYPES[list(msg.get_fields_and_field_types()).index(field)]
    t = slot.value_type
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


def fill(msg, d: dict):
    """Set an rclpy message's fields from nested dicts and lists (the inverse of to_dict);
    returns the message."""
    for k, v in d.items():
        if isinstance(v, dict):
            fill(getattr(msg, k), v)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            cls = _element_class(msg, k)
            setattr(msg, k, [fill(cls(), e) for e in v])
        else:
            setattr(msg, k, v)
    return msg


def stamp(t: float) -> Time:
    """Sim time in seconds -> builtin_interfaces/Time: the whole nanosecond nearest it
    (messages.stamp_pair, the offline writer's)."""
    sec, nsec = stamp_pair(t)
    return Time(sec=int(sec), nanosec=int(nsec))


def seconds(t: Time) -> float:
    """builtin_interfaces/Time -> s: the double nearest the stamp (messages.seconds_of)."""
    return seconds_of(t.sec, t.nanosec)


def refuse_undeclared(node: Node) -> None:
    """ParameterError for a parameter given to this node (parameters file, ``-p``) that it does
    not declare: rclpy would drop it silently, and a misspelt or stale parameter must not pass
    unnoticed."""
    given = set(node._parameter_overrides)  # rclpy keeps them there; no public accessor
    unknown = sorted(given - set(node._parameters))
    if unknown:
        raise ParameterError(
            f"node '{node.get_name()}' has no parameter {', '.join(map(repr, unknown))} "
            f"(its parameters: {', '.join(sorted(node._parameters))})"
        )


def _close_stuck() -> None:
    sys.stderr.write(f"closing took over {CLOSE_LIMIT_S:g} s: ending the process\n")
    sys.stderr.flush()
    _HARD_EXIT(EXIT_CLOSE_STUCK)


_HELD = {"depth": 0, "signal": None}  # signals_held: its nesting, the stop signal it holds


def _interrupt(signum, _frame):
    # Interrupted (a KeyboardInterrupt): a stop signal, which the flight software's guard lets
    # through, where an exit or KeyboardInterrupt the user's code raises is its error
    if _HELD["depth"]:
        _HELD["signal"] = signum  # raised when the section ends
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def signals_held():
    """A section of the main thread that a stop signal does not cut in two (a file's records
    being written): the signal (Interrupted) is raised when the section ends, also over an
    exception of its own, since the process is stopping."""
    _HELD["depth"] += 1
    try:
        yield
    finally:
        _HELD["depth"] -= 1
        if not _HELD["depth"] and _HELD["signal"] is not None:
            signum, _HELD["signal"] = _HELD["signal"], None
            raise Interrupted(signum)


def run_node(factory: Callable[[], Node], spin: Callable[[Node], None] | None = None) -> int:
    """rclpy.init on loopback DDS (sim_core.interface.dds: the shipped profile unless the user's
    environment names one), build the node, refuse parameters it does not declare, spin until
    done or Ctrl-C / SIGTERM / SIGHUP, clean shutdown.

    Returns the process exit code: 0, the node's ``exit_code``, or 2 for a bad parameter (the
    message names it).
    """
    use_loopback()
    faulthandler.register(STACK_SIGNAL, all_threads=True)  # the stacks to the log, on demand
    rclpy.init(args=sys.argv)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # SIGINT: in place of rclpy's
        signal.signal(sig, _interrupt)
    node = None
    code = 0
    try:
        node = factory()
        refuse_undeclared(node)
        if spin is None:
            # a timeout keeps Python in control, so SIGTERM (handled in Python) is seen promptly
            executor = make_executor(node.get_name())
            executor.add_node(node)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            spin(node)
        code = getattr(node, "exit_code", 0)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # closing (files, the spinner): a stop signal now waits for it, the graph's SIGKILL
        # after its grace still ends it, and so does CLOSE_LIMIT_S; one that came before this
        # line is caught below
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)
        stuck = threading.Timer(CLOSE_LIMIT_S, _close_stuck)
        stuck.daemon = True
        stuck.start()
        try:
            if node is not None:
                close = getattr(node, "close", None)
                if close:
                    close()
                node.destroy_node()
        except KeyboardInterrupt:  # a stop (SIGINT) while closing: the node was ending anyway
            pass
        if rclpy.ok():
            rclpy.shutdown()
    return code


def log_scenario(node, sid: str) -> None:
    """Mark the start of scenario ``sid`` in this node's log."""
    node.get_logger().info(f"{SCENARIO_LOG_MARK}{sid}")
