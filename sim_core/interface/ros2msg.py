"""Full ``ros2msg`` message definitions (the MCAP ``ros2`` profile's schema text), from .msg files.

The text is built the way rosbag2's MCAP storage builds it: the type's own .msg file, then every
dependency once, depth first in sorted order, each after a line of 80 ``=`` and ``MSG: pkg/Type``.
Works without rclpy: it reads the .msg files installed under ``<prefix>/share/<pkg>/msg``; a type
of a package that the PyPI message packages do not provide is in :data:`EMBEDDED`.
"""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path

PRIMITIVES = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
}
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_TYPENAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
DELIMITER = "=" * 80 + "\n"


# .msg texts of types whose package is not installable from PyPI (only std, geometry, sensor, nav,
# diagnostic, visualization and rosgraph messages are), verbatim from the ROS 2 Jazzy package
# (comments left out: they are not part of the type); used only when no installed package has the
# file. tf2_msgs/TFMessage: the transforms of a recording (contract.TF, TF_STATIC).
EMBEDDED = {"tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n"}


class DefinitionNotFoundError(LookupError):
    """No .msg file for a type."""


def share_dir(package: str) -> Path:
    """``<prefix>/share/<package>`` of an installed ROS 2 package: the prefixes of
    ``AMENT_PREFIX_PATH`` (as the ament index searches them), then this interpreter's prefixes
    (the PyPI message packages install there), then /opt/ros/jazzy."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for base in (*prefixes, Path(sys.prefix), Path(sys.base_prefix), Path("/opt/ros/jazzy")):
        if (base / "share" / package).is_dir():
            return base / "share" / package
    raise DefinitionNotFoundError(f"package '{package}' is not installed (no share/{package})")


@cache
def msg_text(type_name: str) -> str:
    """The .msg file text of ``pkg/Type`` or ``pkg/msg/Type``."""
    m = _TYPENAME.match(type_name)
    if not m:
        raise DefinitionNotFoundError(f"type name '{type_name}' is not pkg/Type or pkg/msg/Type")
    pkg, ns, name = m.group(1), m.group(2) or "msg", m.group(3)
    embedded = EMBEDDED.get(f"{pkg}/{ns}/{name}")
    try:
        path = share_dir(pkg) / ns / f"{name}.msg"
    except DefinitionNotFoundError:
        if embedded is not None:
            return embedded
        raise
    if not path.is_file():
        if embedded is not None:
            return embedded
        raise DefinitionNotFoundError(f"no definition for '{type_name}' at {path}")
    return path.read_text()


def dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


@cache
def full_definition(type_name: str) -> str:
    """The complete ros2msg schema text of a type (e.g. ``nav_msgs/msg/Odometry``)."""
    seen: set[str] = set()

    def walk(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"definition of {type_name} nests too deeply")
        text = msg_text(name)
        out = text
        for dep in dependencies(text, name.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + f"MSG: {dep}\n" + walk(dep, depth - 1)
        return out

    return walk(type_name, 50)
