"""Small shared pieces: parameter declaration with descriptors, time stamps, node entry points."""

from __future__ import annotations

import math
import signal
import sys
from collections.abc import Callable

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXIT_BAD_PARAMETER = 2


class ParameterError(ValueError):
    """A parameter has a bad value; the message names it."""


def declare(node: Node, name: str, default, description: str, low: float | None = None,
            high: float | None = None):  # fmt: skip
    """Declare a parameter with a descriptor (and a range for floats) and return its value."""
    desc = ParameterDescriptor(description=description)
    ranged = isinstance(default, float) and not math.isnan(default)
    if ranged and (low is not None or high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-1e300 if low is None else low, to_value=1e300 if high is None else high,
            step=0.0)]  # fmt: skip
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
        if not math.isnan(value) and ((low is not None and value < low)
                                      or (high is not None and value > high)):  # fmt: skip
            raise ParameterError(f"parameter '{name}' must lie in [{low}, {high}], got {value}")
    return value


def stamp(t: float) -> Time:
    """Sim time in seconds -> builtin_interfaces/Time."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


def seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def run_node(factory: Callable[[], Node], spin: Callable[[Node], None] | None = None) -> int:
    """rclpy.init, build the node, spin until done or Ctrl-C / SIGTERM, clean shutdown.

    Returns the process exit code: 0, or 2 for a bad parameter (the message names it).
    """
    rclpy.init(args=sys.argv)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    node = None
    code = 0
    try:
        node = factory()
        if spin is None:
            # a timeout keeps Python in control, so SIGTERM (handled in Python) is seen promptly
            executor = SingleThreadedExecutor()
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
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
