"""The one release-sequencer interface (docs/fsil.md, "Sequencer interface").

A :class:`Sequencer` sees only sensor samples and time and emits release commands; the same class
runs in the offline loop (``sim_core.flight``) and in the graph's sequencer node. ``step`` is
called at every sensor sample time (``frame.t`` is now); ``next_action(t)`` is the earliest sim
time it may issue a command after t (the graph's lockstep heartbeat; the offline loop skips to it
when the sequencer needs no sensors).

* :class:`FixedDelay` ("fixed"): the left wing at ``deployment.T_SL``, the right at ``T_SR``, at
  exactly those times (issued at the last sample at or before each).
* :class:`ClosedLoop` ("closed_loop"): the left wing at T_SL; the right wing ``margin_s`` after
  the left wing is seen far enough out (its encoder at ``trigger_angle_deg``, or its latch switch
  closed), on ``debounce_samples`` consecutive valid samples; at T_SL + ``timeout_s`` at the
  latest.
* ``module:Class``: a user's own subclass, built with no arguments and then ``reset(cfg)``.
"""

from __future__ import annotations

import importlib
import math
import re
from abc import ABC, abstractmethod

from .config import SEQUENCER_NAMES, SEQUENCER_PATTERN, Config, ConfigError
from .interface.sensors import ReleaseCommand, SensorFrame

INF = math.inf


class Sequencer(ABC):
    """A release sequencer: ``reset(cfg)`` once, then ``step(frame)`` at every sample time."""

    needs_sensors: bool = True  # False: step reads only frame.t (the offline loop skips ahead)

    def reset(self, cfg: Config) -> None:
        """Start a new run under the configuration ``cfg``."""
        self.cfg = cfg
        self.rate_hz = cfg.sensors.rate_hz

    @abstractmethod
    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        """The release commands to issue now (each at a time >= frame.t)."""

    def next_action(self, t: float) -> float:
        """The earliest sim time after t at which a command may be issued: by default the next
        sample time (INF when done)."""
        return sample_time(sample_index_after(t, self.rate_hz), self.rate_hz)


def sample_time(k: int, rate_hz: float) -> float:
    """The k-th sensor sample time, s (k / rate_hz: the grid starts at t = 0)."""
    return k / rate_hz


def sample_index_after(t: float, rate_hz: float) -> int:
    """The index of the first sample time strictly after t."""
    k = math.floor(t * rate_hz)
    while sample_time(k, rate_hz) <= t:
        k += 1
    while k > 0 and sample_time(k - 1, rate_hz) > t:
        k -= 1
    return k


def last_sample_at_or_before(t: float, rate_hz: float) -> float:
    """The last sample time <= t."""
    return sample_time(sample_index_after(t, rate_hz) - 1, rate_hz)


class FixedDelay(Sequencer):
    """Today's schedule: the left wing at T_SL, the right wing at T_SR, exact times."""

    needs_sensors = False

    def reset(self, cfg: Config) -> None:
        super().reset(cfg)
        d = cfg.deployment
        self.pending = sorted([(d.T_SL, "left"), (d.T_SR, "right")])

    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        out = []
        # issued at the last sample at or before each release time, for that exact time
        while (
            self.pending and last_sample_at_or_before(self.pending[0][0], self.rate_hz) <= frame.t
        ):
            t_rel, wing = self.pending.pop(0)
            out.append(ReleaseCommand(wing, max(t_rel, frame.t)))
        return out

    def next_action(self, t: float) -> float:
        if not self.pending:
            return INF
        return max(last_sample_at_or_before(self.pending[0][0], self.rate_hz), t)


class ClosedLoop(Sequencer):
    """The right wing follows the left one as soon as the left is seen far enough out."""

    needs_sensors = True

    def reset(self, cfg: Config) -> None:
        super().reset(cfg)
        p = cfg.flight_software.closed_loop
        self.T_SL = cfg.deployment.T_SL
        self.trigger = math.radians(p.trigger_angle_deg)
        self.margin = p.margin_s
        self.timeout = p.timeout_s
        self.debounce = p.debounce_samples
        self.left_sent = self.right_sent = False
        self.count = 0
        self.trigger_time: float | None = None  # when the right-wing trigger held (s)
        self.reason = ""

    def left_out(self, frame: SensorFrame) -> bool:
        """The left wing is far enough out: its encoder at the trigger angle, or its latch
        switch closed (each only when valid)."""
        enc = frame.encoder_valid[1] and frame.encoder_angle[1] >= self.trigger
        latch = frame.latch_valid[1] and frame.latch_closed[1]
        return bool(enc or latch)

    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        t = frame.t
        out = []
        if not self.left_sent and last_sample_at_or_before(self.T_SL, self.rate_hz) <= t:
            self.left_sent = True
            out.append(ReleaseCommand("left", max(self.T_SL, t)))
        if not self.left_sent or self.right_sent:
            return out
        t_timeout = self.T_SL + self.timeout
        if t >= self.T_SL:
            self.count = self.count + 1 if self.left_out(frame) else 0
        if self.count >= self.debounce:
            self.right_sent, self.trigger_time, self.reason = True, t, "left wing out"
            out.append(ReleaseCommand("right", min(t + self.margin, max(t_timeout, t))))
        elif last_sample_at_or_before(t_timeout, self.rate_hz) <= t:
            self.right_sent, self.reason = True, "timeout"
            out.append(ReleaseCommand("right", max(t_timeout, t)))
        return out

    def next_action(self, t: float) -> float:
        if self.left_sent and self.right_sent:
            return INF
        return super().next_action(t)


BUILTIN = {"fixed": FixedDelay, "closed_loop": ClosedLoop}


def reads_sensors(spec: str) -> bool:
    """Whether the sequencer a ``flight_software.sequencer`` string names reads the sensors,
    known without importing a user's module: a built-in's ``needs_sensors``, True for
    "module:Class" (the simulator node then publishes the sensors from t = 0 for it)."""
    return BUILTIN[spec].needs_sensors if spec in BUILTIN else True


def load_sequencer(spec: str) -> Sequencer:
    """The sequencer a ``flight_software.sequencer`` string names: "fixed", "closed_loop" or
    "module:Class" (imported; a Sequencer subclass built with no arguments). Not yet reset."""
    if spec in BUILTIN:
        return BUILTIN[spec]()
    if spec in SEQUENCER_NAMES or not re.match(SEQUENCER_PATTERN, spec):
        raise ConfigError(
            f"config key 'flight_software.sequencer' must be fixed, closed_loop or module:Class, "
            f"got {spec!r}"
        )
    mod_name, cls_name = spec.split(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(
            f"config key 'flight_software.sequencer': cannot import module '{mod_name}': {exc}"
        ) from None
    cls = getattr(mod, cls_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Sequencer)):
        raise ConfigError(
            f"config key 'flight_software.sequencer': '{spec}' is not a sim_core.sequencers."
            "Sequencer subclass"
        )
    return cls()
