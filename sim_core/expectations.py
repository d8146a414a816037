"""A scenario's expectations (its ``expect:`` mapping) and their check (docs/fsil.md,
"Expectations").

Checked the same way offline (``simulate --scenario``) and through the graph (``fsil``): on the
verdict (status, reason, margins) and on the run's :class:`sim_core.trace.Trace` (events, their
order and timing, signals held within bounds)::

    expect:
      status: success                      # success | danger | failure
      failure_contains: "right wing"       # text the reason contains (case-insensitive)
      margins: {hinge_moment: {min: 2.0}}  # Eq. (13) margins (names.MARGIN_NAMES), min / max
      crossings:                           # named events: a signal first at or past a value
        left_past_150: {signal: encoder.left, above: 150}
      events:                              # timing (within / after / before) or count
        - {event: release.left, within: [0, 0.01]}
        - {event: lock.left, before: 1.5}
        - {event: release.right, after: left_past_150 + 0.05}
        - {event: release_command.left, count: {max: 1}}
        - {event: contact, count: 0, between: [release.left, finished]}
      order: [release.left, release.right, lock.left, lock.right]   # first occurrences
      holds:                               # every sample within bounds over a window
        - {signal: theta.left, min: 179, max: 181, from: lock.left, to: finished}

A time is a number of seconds of sim time, an event's name (its first occurrence) or
``NAME + x`` / ``NAME - x``. An event is one of :data:`sim_core.trace.EVENT_NAMES` or a
crossing's name; a signal one of :data:`sim_core.trace.SIGNALS`. A crossing is the first sample
at or above (``above``) or at or below (``below``) the value, from its optional ``after`` time:
sampled as published, not interpolated. Windows include their ends; two times within
TIME_TOL_S (1 ns) are the same time. A sample without data (NaN) does not hold a bound.

Each unmet expectation is a :class:`Miss`: what was expected, what came, and when (sim time).
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import ConfigError
from .interface.names import FINISHED, MARGIN_NAMES, STARTED, STATUSES
from .trace import EVENT_NAMES, SIGNALS, Trace

EXPECT_KEYS = ("status", "failure_contains", "margins", "crossings", "events", "order", "holds")
TRACE_KEYS = ("crossings", "events", "order", "holds")  # the keys checked on a run's Trace
MARGIN_UNITS = {"load_factor": "", "hinge_moment": " N m", "wing_bending": " N m"}
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")
NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
TIME_EXPR = re.compile(rf"\s*({NAME.pattern})\s*(?:([+-])\s*({NUMBER}))?\s*")
SHOWN = 5  # occurrences or samples quoted in one message, at most
# s: two times closer than this are the same time. A stamp holds whole nanoseconds while an
# event's time is the float the run computed (0.3 s may read 0.30000000000000004), so an
# event exactly at a window's edge, or two events at one instant, compare equal
TIME_TOL_S = 1e-9


def _s(t: float) -> str:
    return f"{t:.4f} s"


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class SignalView:
    """What shows why a check on a signal failed (a report draws it): ``signal`` over the window
    ``t0`` .. ``t1`` (s of sim time), its bounds ``lo`` and ``hi`` (None: none; a crossing's
    threshold is one of them) and the sample that matters ``mark`` ((t s, value); a hold's first
    sample outside, a crossing's first sample past its threshold; None: there is none)."""

    signal: str
    t0: float
    t1: float
    lo: float | None = None
    hi: float | None = None
    mark: tuple[float, float] | None = None
    what: str = ""  # the check, in words: "hold", "crossing left_past_150"

    def to_dict(self) -> dict:
        mark = None if self.mark is None else [self.mark[0], _finite_or_none(self.mark[1])]
        return {
            "signal": self.signal,
            "t0": self.t0,
            "t1": self.t1,
            "lo": self.lo,
            "hi": self.hi,
            "mark": mark,
            "what": self.what,
        }


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None  # no data: JSON has no NaN


@dataclass(frozen=True)
class Miss:
    """One unmet expectation: what was expected, what came, and when (s of sim time; None: no
    single time), and the signals that show it (a hold's, or a crossing's it depends on)."""

    expected: str
    got: str
    t: float | None = None
    signals: tuple[SignalView, ...] = ()

    def __str__(self) -> str:
        return miss_line(self.to_dict(), timed=False)

    def to_dict(self) -> dict:
        d = {"expected": self.expected, "got": self.got, "t": self.t}
        if self.signals:
            d["signals"] = [v.to_dict() for v in self.signals]
        return d


def miss_line(miss: dict, timed: bool = True) -> str:
    """One miss (``Miss.to_dict()``) as it reads in a report: 'expected X; got Y', then its sim
    time when it has one and ``timed``."""
    text = f"expected {miss['expected']}; got {miss['got']}"
    return text + (f" (t = {miss['t']:.4f} s)" if timed and miss.get("t") is not None else "")


@dataclass(frozen=True)
class TimeRef:
    """A time: ``offset`` s of sim time after an event's first occurrence (``event`` None: after
    the drop)."""

    event: str | None
    offset: float = 0.0

    def __str__(self) -> str:
        if self.event is None:
            return _s(self.offset)
        if self.offset == 0:
            return self.event
        return f"{self.event} {'+' if self.offset > 0 else '-'} {abs(self.offset):g} s"

    def resolve(self, line: Timeline) -> float | None:
        """The time in s, None when the event never came."""
        if self.event is None:
            return self.offset
        t = line.time(self.event)
        return None if t is None else t + self.offset

    def shown(self, line: Timeline) -> str:
        """As written, with its value when it names an event: 'lock.left + 0.05 s (0.8620 s)'."""
        t = self.resolve(line)
        if self.event is None:
            return str(self)
        return f"{self} ({_s(t)})" if t is not None else f"{self} (no {self.event})"


@dataclass(frozen=True)
class Crossing:
    """A named event: the first sample of ``signal`` at or above (``above``) or at or below the
    ``value``, at or after ``after``."""

    name: str
    signal: str
    above: bool
    value: float
    after: TimeRef | None = None

    def time(self, line: Timeline) -> float | None:
        start = self.after.resolve(line) if self.after is not None else -math.inf
        if start is None:
            return None
        t, v = line.trace.signal(self.signal)
        hit = (v >= self.value) if self.above else (v <= self.value)
        idx = np.flatnonzero(hit & (t >= start - TIME_TOL_S))
        return float(t[idx[0]]) if idx.size else None

    def view(self, line: Timeline) -> SignalView | None:
        """Its signal from where it is looked for to the run's end, the threshold, the sample
        that crossed (None: its ``after`` event never came, or no sample of its signal)."""
        start = self.after.resolve(line) if self.after is not None else 0.0
        t, v = line.trace.signal(self.signal)
        if start is None or not t.size:
            return None
        hit = line.time(self.name)
        mark = None if hit is None else (hit, float(v[np.searchsorted(t, hit)]))
        lo, hi = (self.value, None) if self.above else (None, self.value)
        end = line.trace.t_end if line.trace.t_end is not None else float(t[-1])
        return SignalView(self.signal, start, end, lo, hi, mark, f"crossing {self.name}")


class Timeline:
    """The events of a trace, with the crossings' times (computed once)."""

    def __init__(self, trace: Trace, crossings: tuple[Crossing, ...]):
        self.trace = trace
        self.crossings = {c.name: c for c in crossings}
        self._memo: dict[str, float | None] = {}

    def times(self, name: str) -> list[float]:
        if name in self.crossings:
            t = self.time(name)
            return [] if t is None else [t]
        return self.trace.times(name)

    def time(self, name: str, occurrence: int = 1) -> float | None:
        if name in self.crossings and occurrence == 1:
            if name not in self._memo:
                self._memo[name] = None  # a crossing after itself (a cycle) never comes
                self._memo[name] = self.crossings[name].time(self)
            return self._memo[name]
        times = self.times(name)
        return times[occurrence - 1] if len(times) >= occurrence else None

    def never(self, name: str) -> str:
        end = self.trace.t_end
        return f"no {name}" + (f" (the run ended at {_s(end)})" if end is not None else "")

    def views(self, *names: str | None) -> tuple[SignalView, ...]:
        """The signal views of those of ``names`` (events, None skipped) that are crossings."""
        out = []
        for name in dict.fromkeys(n for n in names if n in self.crossings):
            view = self.crossings[name].view(self)
            if view is not None:
                out.append(view)
        return tuple(out)


@dataclass(frozen=True)
class EventCheck:
    """An event's timing (its ``occurrence``-th within ``after`` .. ``before``) or, with
    ``count``, how often it comes within ``between`` (the whole run when None)."""

    event: str
    occurrence: int = 1
    after: TimeRef | None = None
    before: TimeRef | None = None
    count: tuple[int, int | None] | None = None  # (min, max); max None: no upper bound
    between: tuple[TimeRef, TimeRef] | None = None

    def check(self, line: Timeline) -> list[Miss]:
        return self._count(line) if self.count is not None else self._timing(line)

    def _which(self) -> str:
        return (
            self.event if self.occurrence == 1 else f"{self.event} (occurrence {self.occurrence})"
        )

    def _window(self, line: Timeline) -> str:
        parts = []
        if self.after is not None:
            parts.append(f"at or after {self.after.shown(line)}")
        if self.before is not None:
            parts.append(f"at or before {self.before.shown(line)}")
        return " and ".join(parts)

    def _views(self, line: Timeline) -> tuple[SignalView, ...]:
        refs = (self.after, self.before, *(self.between or ()))
        return line.views(self.event, *(r.event for r in refs if r is not None))

    def _timing(self, line: Timeline) -> list[Miss]:
        want = f"{self._which()} " + (self._window(line) or "to come")
        t = line.time(self.event, self.occurrence)
        if t is None:
            n = len(line.times(self.event))
            got = line.never(self.event) if n == 0 else f"only {n} {self.event}"
            return [Miss(want, got, signals=self._views(line))]
        for ref, early in ((self.after, True), (self.before, False)):
            if ref is None:
                continue
            bound = ref.resolve(line)
            if bound is None:
                got = f"{self.event} at {_s(t)}, but {line.never(ref.event)}"
                return [Miss(want, got, t, self._views(line))]
            if (t < bound - TIME_TOL_S) if early else (t > bound + TIME_TOL_S):
                side = "early" if early else "late"
                got = f"{self.event} at {_s(t)}, {abs(t - bound):.4g} s {side}"
                return [Miss(want, got, t, self._views(line))]
        return []

    def _count(self, line: Timeline) -> list[Miss]:
        lo, hi = self.count
        want = (
            f"{lo} {self.event}"
            if lo == hi
            else f"at least {lo} {self.event}"
            if hi is None
            else f"at most {hi} {self.event}"
            if lo == 0
            else f"{lo} to {hi} {self.event}"
        )
        times = line.times(self.event)
        if self.between is not None:
            a, b = (ref.resolve(line) for ref in self.between)
            want += f" between {self.between[0].shown(line)} and {self.between[1].shown(line)}"
            for ref, t in zip(self.between, (a, b), strict=True):
                if t is None:
                    got = f"{line.never(ref.event)}: the window is not defined"
                    return [Miss(want, got, signals=self._views(line))]
            times = [t for t in times if a - TIME_TOL_S <= t <= b + TIME_TOL_S]
        n = len(times)
        if n >= lo and (hi is None or n <= hi):
            return []
        at = ", ".join(_s(t) for t in times[:SHOWN]) + (", ..." if n > SHOWN else "")
        got = f"{n}" + (f" (at {at})" if n else "")
        t_bad = times[hi] if hi is not None and n > hi else None
        return [Miss(want, got, t_bad, self._views(line))]


@dataclass(frozen=True)
class OrderCheck:
    """The first occurrences of ``events`` come in this order (equal times are in order)."""

    events: tuple[str, ...]

    def check(self, line: Timeline) -> list[Miss]:
        want = "the order " + " < ".join(self.events)
        times = [(e, line.time(e)) for e in self.events]
        missing = [e for e, t in times if t is None]
        if missing:
            got = "; ".join(line.never(e) for e in missing)
            return [Miss(want, got, signals=line.views(*self.events))]
        for (a, ta), (b, tb) in itertools.pairwise(times):
            if tb < ta - TIME_TOL_S:
                got = f"{b} at {_s(tb)} before {a} at {_s(ta)}"
                return [Miss(want, got, tb, line.views(*self.events))]
        return []


@dataclass(frozen=True)
class HoldCheck:
    """Every sample of ``signal`` from ``start`` to ``end`` lies within [lo, hi] (None: no
    bound)."""

    signal: str
    lo: float | None
    hi: float | None
    start: TimeRef
    end: TimeRef | None  # None: the run's end

    def check(self, line: Timeline) -> list[Miss]:
        unit = SIGNALS[self.signal][0]
        u = f" {unit}" if unit else ""
        bounds = (
            f"within [{self.lo:g}, {self.hi:g}]{u}"
            if self.lo is not None and self.hi is not None
            else f">= {self.lo:g}{u}"
            if self.lo is not None
            else f"<= {self.hi:g}{u}"
        )
        end_ref = self.end or TimeRef("finished")
        want = f"{self.signal} {bounds} from {self.start.shown(line)} to {end_ref.shown(line)}"
        a, b = self.start.resolve(line), end_ref.resolve(line)

        def crossings() -> tuple[SignalView, ...]:  # a miss's: the window's crossings, if any
            return line.views(self.start.event, end_ref.event)

        for ref, t in ((self.start, a), (end_ref, b)):
            if t is None:
                got = f"{line.never(ref.event)}: the window is not defined"
                return [Miss(want, got, signals=crossings())]
        t, v = line.trace.signal(self.signal)
        inside = (t >= a - TIME_TOL_S) & (t <= b + TIME_TOL_S)
        if not inside.any():
            got = f"no sample of {self.signal} in that window"
            return [Miss(want, got, signals=crossings())]
        tw, vw = t[inside], v[inside]
        ok = np.isfinite(vw)
        if self.lo is not None:
            ok &= vw >= self.lo
        if self.hi is not None:
            ok &= vw <= self.hi
        bad = np.flatnonzero(~ok)
        if not bad.size:
            return []
        k = bad[0]
        first = "no data" if not math.isfinite(vw[k]) else f"{vw[k]:.6g}{u}"
        finite = vw[bad][np.isfinite(vw[bad])]
        worst = ""
        if finite.size:
            lo = -np.inf if self.lo is None else self.lo
            hi = np.inf if self.hi is None else self.hi
            far = finite[np.argmax(np.abs(finite - np.clip(finite, lo, hi)))]
            worst = f", the farthest {far:.6g}{u}"
        got = (
            f"{first} at {_s(float(tw[k]))} (the first of {bad.size} of {tw.size} samples "
            f"outside{worst})"
        )
        view = SignalView(self.signal, a, b, self.lo, self.hi, (float(tw[k]), float(vw[k])), "hold")
        return [Miss(want, got, float(tw[k]), (view, *crossings()))]


@dataclass(frozen=True)
class MarginCheck:
    """An Eq. (13) margin of the verdict within [lo, hi] (None: no bound)."""

    name: str
    lo: float | None
    hi: float | None

    def check(self, verdict: dict) -> list[Miss]:
        u = MARGIN_UNITS[self.name]
        parts = ([f">= {self.lo:g}{u}"] if self.lo is not None else []) + (
            [f"<= {self.hi:g}{u}"] if self.hi is not None else []
        )
        want = f"margin {self.name} " + " and ".join(parts)
        m = (verdict.get("margins") or {}).get(self.name)
        if m is None or not math.isfinite(m):
            return [Miss(want, f"no margin ({verdict.get('status')})")]
        if (self.lo is not None and m < self.lo) or (self.hi is not None and m > self.hi):
            return [Miss(want, f"{m:+.4g}{u}")]
        return []


def reason_text(verdict: dict) -> str:
    """What went wrong in a verdict (``Evaluation.to_dict()`` or the monitor's), in words: the
    failure reason, else each violated limit with its margin (danger), else ''."""
    if verdict.get("failure_reason"):
        return str(verdict["failure_reason"])
    margins = verdict.get("margins") or {}
    bad = verdict.get("danger_reasons") or [
        k for k, v in margins.items() if v is not None and v < 0
    ]
    return "; ".join(
        f"limit violated: {k} (margin {margins.get(k, float('nan')):+.4g})" for k in bad
    )


@dataclass(frozen=True)
class Expectation:
    """What a scenario expects: a status, text its reason contains (the failure reason, or for
    danger the violated limits; case-insensitive), margins, and the run's events and signals."""

    status: str | None = None
    failure_contains: str | None = None
    margins: tuple[MarginCheck, ...] = ()
    crossings: tuple[Crossing, ...] = ()
    events: tuple[EventCheck, ...] = ()
    order: tuple[OrderCheck, ...] = ()
    holds: tuple[HoldCheck, ...] = ()
    source: dict | None = None  # the ``expect:`` mapping as written (reports, --json)

    @property
    def needs_trace(self) -> bool:
        """Whether the check reads the run's events and signals (not only its verdict)."""
        return bool(self.events or self.order or self.holds)

    def to_dict(self) -> dict:
        """The ``expect:`` mapping (status and failure_contains always present)."""
        return {
            "status": self.status,
            "failure_contains": self.failure_contains,
            **{
                k: v
                for k, v in (self.source or {}).items()
                if k not in ("status", "failure_contains")
            },
        }

    def misses(self, verdict: dict, trace: Trace | None = None) -> list[Miss]:
        """Every unmet expectation of the run with ``verdict`` (status, failure_reason, margins)
        and, when :attr:`needs_trace`, its ``trace``; [] when all are met."""
        out: list[Miss] = []
        status, why = verdict.get("status"), reason_text(verdict)
        if self.status is not None and status != self.status:
            out.append(Miss(self.status, f"{status}" + (f": {why}" if why else "")))
        want = self.failure_contains
        if want and want.lower() not in why.lower():
            out.append(Miss(f"a reason containing '{want}'", f"'{why}'"))
        for m in self.margins:
            out += m.check(verdict)
        if self.needs_trace:
            if trace is None:
                raise ValueError("this expectation needs the run's trace")
            line = Timeline(trace, self.crossings)
            for c in (*self.events, *self.order, *self.holds):
                out += c.check(line)
        return out

    def check(self, verdict: dict, trace: Trace | None = None) -> str | None:
        """None when the run meets every expectation, else each miss, '; '-joined."""
        misses = self.misses(verdict, trace)
        return "; ".join(str(m) for m in misses) or None


def miss_report(misses: list[Miss]) -> str:
    """'expectation met', or 'NOT MET: ' and each miss, '; '-joined (one line)."""
    return "NOT MET: " + "; ".join(str(m) for m in misses) if misses else "expectation met"


# ---- parsing the expect: mapping -----------------------------------------------------------------
def _mapping(v: Any, key: str, where: str) -> dict:
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: scenario key '{key}' must be a mapping, got {v!r}")
    return v


def _only(d: dict, allowed: tuple[str, ...], key: str, where: str) -> None:
    for k in d:
        if k not in allowed:
            raise ConfigError(
                f"{where}: unknown scenario key '{key}.{k}' (allowed: {', '.join(allowed)})"
            )


def _bounds(d: dict, key: str, where: str) -> tuple[float | None, float | None]:
    _only(d, ("min", "max"), key, where)
    lo, hi = d.get("min"), d.get("max")
    for k, v in (("min", lo), ("max", hi)):
        if v is not None and not _num(v):
            raise ConfigError(f"{where}: scenario key '{key}.{k}' must be a number, got {v!r}")
    if lo is None and hi is None:
        raise ConfigError(f"{where}: scenario key '{key}' needs min, max or both")
    if lo is not None and hi is not None and lo > hi:
        raise ConfigError(f"{where}: scenario key '{key}': min {lo} is above max {hi}")
    return (None if lo is None else float(lo)), (None if hi is None else float(hi))


class _Names:
    """The event names a scenario may use: the trace's and its crossings'."""

    def __init__(self, crossings: dict[str, Any]):
        self.crossings = tuple(crossings)

    def event(self, v: Any, key: str, where: str) -> str:
        if not isinstance(v, str) or v not in (*EVENT_NAMES, *self.crossings):
            names = ", ".join((*EVENT_NAMES, *self.crossings))
            raise ConfigError(f"{where}: scenario key '{key}' is {v!r}, not an event ({names})")
        return v

    def time(self, v: Any, key: str, where: str) -> TimeRef:
        if _num(v):
            return TimeRef(None, float(v))
        m = TIME_EXPR.fullmatch(v) if isinstance(v, str) else None
        if m is None:
            raise ConfigError(
                f"{where}: scenario key '{key}' is {v!r}, not a time (seconds, EVENT, "
                "EVENT + SECONDS or EVENT - SECONDS)"
            )
        name = self.event(m.group(1), key, where)
        off = float(m.group(3)) * (-1 if m.group(2) == "-" else 1) if m.group(3) else 0.0
        return TimeRef(name, off)


def _signal(v: Any, key: str, where: str) -> str:
    if not isinstance(v, str) or v not in SIGNALS:
        raise ConfigError(
            f"{where}: scenario key '{key}' is {v!r}, not a signal ({', '.join(SIGNALS)})"
        )
    return v


def _list(v: Any, key: str, where: str) -> list:
    if not isinstance(v, list):
        raise ConfigError(f"{where}: scenario key '{key}' must be a list, got {v!r}")
    return v


def _crossings(v: Any, where: str) -> tuple[Crossing, ...]:
    raw = _mapping(v, "expect.crossings", where)
    names = _Names(raw)
    out = []
    for name, d in raw.items():
        key = f"expect.crossings.{name}"
        if not isinstance(name, str) or not NAME.fullmatch(name) or name in EVENT_NAMES:
            raise ConfigError(
                f"{where}: scenario key '{key}': a crossing's name is a word of letters, digits, "
                f"'_' and '.', not an event of the run ({', '.join(EVENT_NAMES)})"
            )
        d = _mapping(d, key, where)
        _only(d, ("signal", "above", "below", "after"), key, where)
        signal = _signal(d.get("signal"), f"{key}.signal", where)
        sides = [k for k in ("above", "below") if k in d]
        if len(sides) != 1:
            raise ConfigError(f"{where}: scenario key '{key}' needs one of above or below")
        value = d[sides[0]]
        if not _num(value):
            raise ConfigError(
                f"{where}: scenario key '{key}.{sides[0]}' must be a number, got {value!r}"
            )
        after = names.time(d["after"], f"{key}.after", where) if "after" in d else None
        out.append(Crossing(name, signal, sides[0] == "above", float(value), after))
    _no_cycle(out, where)
    return tuple(out)


def _no_cycle(crossings: list[Crossing], where: str) -> None:
    """Crossings that start after each other in a ring could never come: refused, naming one."""
    after = {c.name: c.after.event for c in crossings if c.after is not None}
    for start in after:
        seen, name = [start], after[start]
        while name in after and name not in seen:
            seen.append(name)
            name = after[name]
        if name == start:
            ring = " -> ".join([*seen, start])
            raise ConfigError(
                f"{where}: scenario key 'expect.crossings.{start}.after': the crossings start "
                f"after each other in a ring ({ring}), so none could come"
            )


def _count(v: Any, key: str, where: str) -> tuple[int, int | None]:
    def whole(x: Any, k: str) -> int:
        if isinstance(x, bool) or not isinstance(x, int) or x < 0:
            raise ConfigError(f"{where}: scenario key '{k}' must be an integer >= 0, got {x!r}")
        return x

    if isinstance(v, dict):
        _only(v, ("min", "max"), key, where)
        if not v:
            raise ConfigError(f"{where}: scenario key '{key}' needs min, max or both")
        lo = whole(v.get("min", 0), f"{key}.min")
        hi = None if v.get("max") is None else whole(v["max"], f"{key}.max")
        if hi is not None and lo > hi:
            raise ConfigError(f"{where}: scenario key '{key}': min {lo} is above max {hi}")
        return lo, hi
    n = whole(v, key)
    return n, n


def _surely_after(a: TimeRef, b: TimeRef) -> bool:
    """Whether time ``a`` (``event`` + ``offset``) comes after ``b`` in every run, from what is
    known of every run: ``started`` is t = 0, every event comes at t >= 0, ``finished`` is the
    last and at t > 0."""
    fixed_a, fixed_b = a.event in (None, STARTED), b.event in (None, STARTED)
    x, y = a.offset, b.offset
    if (fixed_a and fixed_b) or a.event == b.event:
        return x > y
    if fixed_b:  # an event at t >= 0 (finished: > 0) plus x against the time y
        return x > y or (a.event == FINISHED and x >= y)
    return a.event == FINISHED and x > y  # finished is at or after every other event


def _ordered(a: TimeRef | None, b: TimeRef | None, key: str, where: str, what: str) -> None:
    """A window whose start surely comes after its end is refused at load, naming it."""
    if a is not None and b is not None and _surely_after(a, b):
        raise ConfigError(
            f"{where}: scenario key '{key}': the window {what} ends before it starts ({a} is "
            f"after {b} in every run)"
        )


def _event_check(d: Any, i: int, names: _Names, where: str) -> EventCheck:
    key = f"expect.events[{i}]"
    d = _mapping(d, key, where)
    timing, counting = ("within", "after", "before", "occurrence"), ("count", "between")
    _only(d, ("event", *timing, *counting), key, where)
    event = names.event(d.get("event"), f"{key}.event", where)
    if any(k in d for k in timing) and any(k in d for k in counting):
        raise ConfigError(
            f"{where}: scenario key '{key}': either a timing ({', '.join(timing)}) or a count "
            "(count, between), not both"
        )
    if "between" in d and "count" not in d:
        raise ConfigError(f"{where}: scenario key '{key}.between' needs a count")
    if "count" in d:
        between = None
        if "between" in d:
            b = d["between"]
            if not isinstance(b, list) or len(b) != 2:
                raise ConfigError(
                    f"{where}: scenario key '{key}.between' must be [FROM, TO], got {b!r}"
                )
            between = tuple(names.time(x, f"{key}.between[{j}]", where) for j, x in enumerate(b))
            _ordered(*between, f"{key}.between", where, f"[{b[0]}, {b[1]}]")
        return EventCheck(event, count=_count(d["count"], f"{key}.count", where), between=between)
    if "within" in d and ("after" in d or "before" in d):
        raise ConfigError(f"{where}: scenario key '{key}': within, or after / before, not both")
    after = before = None
    if "within" in d:
        w = d["within"]
        if not isinstance(w, list) or len(w) != 2:
            raise ConfigError(f"{where}: scenario key '{key}.within' must be [FROM, TO], got {w!r}")
        after, before = (names.time(x, f"{key}.within[{j}]", where) for j, x in enumerate(w))
    if "after" in d:
        after = names.time(d["after"], f"{key}.after", where)
    if "before" in d:
        before = names.time(d["before"], f"{key}.before", where)
    _ordered(after, before, key, where, f"from {after} to {before}")
    occ = d.get("occurrence", 1)
    if isinstance(occ, bool) or not isinstance(occ, int) or occ < 1:
        raise ConfigError(
            f"{where}: scenario key '{key}.occurrence' must be an integer >= 1, got {occ!r}"
        )
    return EventCheck(event, occ, after, before)


def _hold(d: Any, i: int, names: _Names, where: str) -> HoldCheck:
    key = f"expect.holds[{i}]"
    d = _mapping(d, key, where)
    _only(d, ("signal", "min", "max", "from", "to"), key, where)
    signal = _signal(d.get("signal"), f"{key}.signal", where)
    lo, hi = _bounds({k: d[k] for k in ("min", "max") if k in d}, key, where)
    start = names.time(d.get("from", 0.0), f"{key}.from", where)
    end = names.time(d["to"], f"{key}.to", where) if "to" in d else None
    _ordered(start, end, key, where, f"from {start} to {end}")
    return HoldCheck(signal, lo, hi, start, end)


def expectation_from_dict(exp: Any, where: str) -> Expectation:
    """The Expectation of a scenario's ``expect:`` mapping; ConfigError naming a bad key."""
    exp = _mapping(exp or {}, "expect", where)
    _only(exp, EXPECT_KEYS, "expect", where)
    status = exp.get("status")
    if status is not None and status not in STATUSES:
        raise ConfigError(
            f"{where}: scenario key 'expect.status' must be one of {', '.join(STATUSES)}, "
            f"got {status!r}"
        )
    contains = exp.get("failure_contains")
    if contains is not None and not isinstance(contains, str):
        raise ConfigError(f"{where}: scenario key 'expect.failure_contains' must be a string")
    margins = []
    for name, b in _mapping(exp.get("margins") or {}, "expect.margins", where).items():
        if name not in MARGIN_NAMES:
            raise ConfigError(
                f"{where}: scenario key 'expect.margins.{name}': no such margin "
                f"({', '.join(MARGIN_NAMES)})"
            )
        key = f"expect.margins.{name}"
        margins.append(MarginCheck(name, *_bounds(_mapping(b, key, where), key, where)))
    crossings = _crossings(exp.get("crossings") or {}, where)
    names = _Names({c.name: c for c in crossings})
    events = tuple(
        _event_check(d, i, names, where)
        for i, d in enumerate(_list(exp.get("events") or [], "expect.events", where))
    )
    order_list = _list(exp.get("order") or [], "expect.order", where)
    if order_list and len(order_list) < 2:
        raise ConfigError(f"{where}: scenario key 'expect.order' needs two events or more")
    order = (
        (
            OrderCheck(
                tuple(names.event(e, f"expect.order[{j}]", where) for j, e in enumerate(order_list))
            ),
        )
        if order_list
        else ()
    )
    holds = tuple(
        _hold(d, i, names, where)
        for i, d in enumerate(_list(exp.get("holds") or [], "expect.holds", where))
    )
    return Expectation(
        status, contains, tuple(margins), crossings, events, order, holds, dict(exp) or None
    )
