"""The rclpy QoS profiles of the contract's plain QoS data (sim_core.interface.contract.QOS_SPEC)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sim_core.interface import contract as C


def qos_profile(name: str) -> QoSProfile:
    """The rclpy QoSProfile of a QOS_SPEC entry ("STREAM", "LATCHED" or "EVENT_LOG")."""
    q = C.QOS_SPEC[name]
    keep_all = q["history"] == "keep_all"
    transient = q["durability"] == "transient_local"
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=q["depth"],
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


STREAM = qos_profile("STREAM")
LATCHED = qos_profile("LATCHED")
EVENT_LOG = qos_profile("EVENT_LOG")


def topic_table() -> list[tuple[str, str, QoSProfile]]:
    """Every topic of the graph: (name, type, rclpy QoS of its publisher)."""
    return [(t, ty, qos_profile(q)) for t, ty, q in C.TOPIC_SPECS]
