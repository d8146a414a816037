"""CDR encoding of ROS 2 messages given as plain dicts, from their ``ros2msg`` definitions.

The wire format rmw_fastrtps writes and every ROS 2 reader decodes: a 4-byte encapsulation
header (CDR, little endian), then the fields in definition order; a primitive is aligned to its
size (counted from the end of the header), a string is a uint32 length (with the terminating
NUL), its bytes and a NUL; a sequence is a uint32 count and its elements; a fixed array has no
count. Constants in a definition are not fields. A field missing from the dict is encoded as its
type's zero (ROS 2's default value), so ``{"header": ...}`` alone is a valid message.

Checked by decoding with rclpy's deserializer for every type of the contract
(tests/test_ros_graph.py) and with mcap-ros2-support's reader (tests/test_interface.py).
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from functools import cache
from typing import Any

from .ros2msg import DELIMITER, full_definition

# primitive -> (struct code, size in bytes)
_PRIMITIVES = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "int8": ("b", 1), "uint8": ("B", 1),
    "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4),
    "int64": ("q", 8), "uint64": ("Q", 8), "float32": ("f", 4), "float64": ("d", 8),
}  # fmt: skip
_HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation
_FIELD = re.compile(r"^([A-Za-z][\w/]*)(<=\d+)?(\[(<=)?(\d*)\])?\s+([A-Za-z]\w*)(\s*=)?")


class _Field:
    __slots__ = ("array", "count", "name", "type")

    def __init__(self, name: str, type_: str, array: bool, count: int | None):
        self.name, self.type, self.array, self.count = name, type_, array, count


def _parse(definition: str) -> dict[str, list[_Field]]:
    """Every type in a full definition: its name (``pkg/Type``) -> its fields in order."""
    blocks = definition.split(DELIMITER)
    types: dict[str, list[_Field]] = {}
    main = None
    for k, block in enumerate(blocks):
        lines = block.splitlines()
        if k == 0:
            name, body = None, lines
        else:
            name, body = lines[0].removeprefix("MSG: ").strip(), lines[1:]
        fields = []
        for line in body:
            line = line.split("#", 1)[0].strip()
            m = _FIELD.match(line)
            if not m or m.group(7):  # blank, comment or a constant (NAME=VALUE)
                continue
            type_, bracket, bounded, size = m.group(1), m.group(3), m.group(4), m.group(5)
            array = bracket is not None
            count = int(size) if array and size and not bounded else None
            fields.append(_Field(m.group(6), type_, array, count))
        if name is None:
            main = fields
        else:
            types[name.replace("/msg/", "/")] = fields
    types[""] = main or []
    return types


class _Buffer:
    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = bytearray(_HEADER)

    def align(self, n: int) -> None:
        pad = -(len(self.data) - 4) % n
        if pad:
            self.data += b"\x00" * pad

    def pack(self, code: str, size: int, value: Any) -> None:
        self.align(size)
        self.data += struct.pack("<" + code, value)

    def pack_many(self, code: str, size: int, values: Any) -> None:
        if len(values):
            self.align(size)
            self.data += struct.pack(f"<{len(values)}{code}", *values)

    def string(self, value: str) -> None:
        raw = value.encode()
        self.pack("I", 4, len(raw) + 1)
        self.data += raw + b"\x00"


Encoder = Callable[[_Buffer, Any], None]


def _compile(types: dict[str, list[_Field]], name: str, package: str) -> Encoder:
    fields = types[name]
    steps: list[tuple[str, Encoder]] = []
    for f in fields:
        steps.append((f.name, _field_encoder(types, f, package)))

    def encode(buf: _Buffer, msg: Any) -> None:
        get = msg.get if isinstance(msg, dict) else (lambda k, d=None: getattr(msg, k, d))
        for key, enc in steps:
            enc(buf, get(key, None))

    return encode


def _resolve(types: dict[str, list[_Field]], type_: str, package: str) -> tuple[str, str]:
    """(type key in ``types``, its package) of a field type written as ``T``, ``pkg/T`` or
    ``pkg/msg/T``; ``Header`` alone is std_msgs' (the ROS 1 shorthand kept by ROS 2)."""
    t = type_.replace("/msg/", "/")
    if "/" not in t:
        t = (
            "std_msgs/Header"
            if t == "Header" and f"{package}/Header" not in types
            else f"{package}/{t}"
        )
    if t not in types:
        raise KeyError(f"definition of '{t}' not found")
    return t, t.split("/")[0]


def _field_encoder(types: dict[str, list[_Field]], f: _Field, package: str) -> Encoder:
    if f.type in _PRIMITIVES:
        code, size = _PRIMITIVES[f.type]
        if not f.array:
            if f.type in ("byte", "char"):  # rclpy gives a byte as bytes of length 1
                return lambda buf, v: buf.pack(
                    code, size, v[0] if isinstance(v, bytes) else 0 if v is None else v
                )
            return lambda buf, v: buf.pack(code, size, 0 if v is None else v)  # -0.0 kept
        if f.count is not None:
            n = f.count
            return lambda buf, v: buf.pack_many(code, size, list(v) if v is not None else [0] * n)

        def seq(buf: _Buffer, v: Any) -> None:
            vals = [] if v is None else (v if isinstance(v, (bytes, bytearray)) else list(v))
            buf.pack("I", 4, len(vals))
            buf.pack_many(code, size, vals)

        return seq
    if f.type in ("string", "wstring"):
        if not f.array:
            return lambda buf, v: buf.string(v or "")
        fixed = f.count

        def strings(buf: _Buffer, v: Any) -> None:
            vals = list(v or [])
            if fixed is None:
                buf.pack("I", 4, len(vals))
            else:
                vals += [""] * (fixed - len(vals))
            for s in vals:
                buf.string(s)

        return strings
    key, pkg = _resolve(types, f.type, package)
    inner = _compile(types, key, pkg)
    if not f.array:
        return lambda buf, v: inner(buf, v if v is not None else {})
    fixed = f.count

    def messages(buf: _Buffer, v: Any) -> None:
        vals = list(v or [])
        if fixed is None:
            buf.pack("I", 4, len(vals))
        else:
            vals += [{}] * (fixed - len(vals))
        for m in vals:
            inner(buf, m)

    return messages


@cache
def encoder(type_name: str) -> Callable[[Any], bytes]:
    """A function from a message (a dict, nested dicts and lists, or an object with the fields
    as attributes) to its CDR bytes, for ``pkg/msg/Type``."""
    types = _parse(full_definition(type_name))
    package = type_name.split("/")[0]
    types[type_name.replace("/msg/", "/")] = types[""]
    encode = _compile(types, "", package)

    def serialize(msg: Any) -> bytes:
        buf = _Buffer()
        encode(buf, msg)
        return bytes(buf.data)

    return serialize


# ---- fixed layouts: a stream of one shape, its numbers rewritten in place ----------------------
def _walk(
    types: dict[str, list[_Field]],
    fields: list[_Field],
    package: str,
    msg: dict,
    prefix: str,
    pos: int,
    out: list[tuple[str, int, str]],
) -> int:
    """The primitive leaves of ``msg`` as ``_compile`` encodes it: (dotted path, offset after
    the encapsulation header, struct code) appended to ``out``; the position after it. The
    elements of an array share their field's path."""
    for f in fields:
        path, v = prefix + f.name, msg.get(f.name)
        if f.type in _PRIMITIVES:
            code, size = _PRIMITIVES[f.type]
            if f.array:
                vals = list(v) if v is not None else [0] * (f.count or 0)
                if f.count is None:
                    pos += -pos % 4 + 4
            else:
                vals = [v]
            if vals:
                pos += -pos % size
            for _ in vals:
                out.append((path, pos, code))
                pos += size
        elif f.type in ("string", "wstring"):
            vals = [v or ""] if not f.array else list(v or [])
            if f.array and f.count is None:
                pos += -pos % 4 + 4
            elif f.array:
                vals += [""] * (f.count - len(vals))
            for s in vals:
                pos += -pos % 4 + 4 + len(s.encode()) + 1
        else:
            key, pkg = _resolve(types, f.type, package)
            if not f.array:
                pos = _walk(types, types[key], pkg, v or {}, path + ".", pos, out)
                continue
            vals = list(v or [])
            if f.count is None:
                pos += -pos % 4 + 4
            else:
                vals += [{}] * (f.count - len(vals))
            for k, m in enumerate(vals):
                pos = _walk(types, types[key], pkg, m, f"{path}.{k}.", pos, out)
    return pos


class FixedLayout:
    """The CDR bytes of a stream of ``pkg/msg/Type`` messages that keep one shape: their
    strings and sequence lengths those of ``template``, only the numbers under ``fields``
    (dotted paths, e.g. ``header.stamp``, ``pose.pose.position``, ``position`` for a whole
    sequence; one run of numbers, else ValueError) changing. The template is encoded once by
    :func:`encoder`; :meth:`pack` rewrites each field's numbers in place: the same bytes as :func:`encoder` of the same message, in a
    few microseconds (the graph's every-sample messages)."""

    def __init__(self, type_name: str, template: dict, fields: list[str]) -> None:
        types = _parse(full_definition(type_name))
        leaves: list[tuple[str, int, str]] = []
        _walk(types, types[""], type_name.split("/")[0], template, "", 0, leaves)
        self.base = bytearray(encoder(type_name)(template))
        self.fields = list(fields)
        self._runs: list[tuple[int, struct.Struct]] = []
        for name in fields:
            mine = [(o, c) for p, o, c in leaves if p == name or p.startswith(name + ".")]
            if not mine:
                raise KeyError(f"{type_name} has no numeric field '{name}' in this template")
            fmt, end = "<", mine[0][0]
            for offset, code in mine:
                size = _PRIMITIVES_SIZE[code]
                if offset - end >= size:  # more than alignment: a string or a count between
                    raise ValueError(
                        f"{type_name}: field '{name}' is not one run of numbers (a string or a "
                        "sequence length lies inside it): name its numeric parts"
                    )
                fmt += "x" * (offset - end) + code  # alignment padding, zero as encoded
                end = offset + size
            self._runs.append((4 + mine[0][0], struct.Struct(fmt)))

    def pack(self, *values) -> bytes:
        """The message's bytes with ``values[k]`` (a sequence of numbers, in definition order)
        as the numbers of ``fields[k]``."""
        base = self.base
        for (offset, st), v in zip(self._runs, values, strict=True):
            st.pack_into(base, offset, *v)
        return bytes(base)


_PRIMITIVES_SIZE = {code: size for code, size in _PRIMITIVES.values()}
