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

import contextlib
import contextvars
import dataclasses
import importlib
import math
import os
import re
import signal
import sys
import sysconfig
import traceback
import typing
from abc import ABC, abstractmethod
from typing import Any

from .config import SEQUENCER_NAMES, SEQUENCER_PATTERN, Config, ConfigError, convert_value
from .interface.messages import stamped_time
from .interface.names import NO_ANSWER, WING_NAMES
from .interface.sensors import ReleaseCommand, SensorFrame
from .interrupts import Interrupted, RunTimeout, time_limit

INF = math.inf


class Sequencer(ABC):
    """A release sequencer: ``reset(cfg)`` once, then ``step(frame)`` at every sample time.

    Its parameters come from the configuration's ``flight_software.params`` (so one class serves
    every value, and each value is a configuration of its own, hashed as such): ``reset`` sets
    ``self.params``. A subclass that declares ``Params``, a dataclass whose fields have defaults
    and the types float, int, bool, str or list, gets an instance of it, each key checked (an
    unknown key, a wrong type: ConfigError naming ``flight_software.params.KEY``); one that does
    not gets the mapping as it is (free keys)."""

    needs_sensors: bool = True  # False: step reads only frame.t (the offline loop skips ahead)
    Params: type | None = None  # the dataclass of its flight_software.params (None: free keys)

    def reset(self, cfg: Config) -> None:
        """Start a new run under the configuration ``cfg``."""
        self.cfg = cfg
        self.rate_hz = cfg.sensors.rate_hz
        self.params = sequencer_params(type(self), cfg.flight_software.params)

    @abstractmethod
    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        """The release commands to issue now (each at a time >= frame.t)."""

    def next_action(self, t: float) -> float:
        """The earliest sim time after t at which a command may be issued: by default the next
        sample time (INF when done)."""
        return sample_time(sample_index_after(t, self.rate_hz), self.rate_hz)


def sequencer_params(cls: type, raw: dict[str, Any]) -> Any:
    """``flight_software.params`` as the sequencer class ``cls`` takes them: an instance of its
    ``Params`` dataclass (checked key by key), or the mapping itself when it declares none."""
    params = getattr(cls, "Params", None)
    if params is None:
        return dict(raw)
    if not dataclasses.is_dataclass(params):
        raise ConfigError(f"{cls.__name__}.Params must be a dataclass, got {params!r}")
    hints = typing.get_type_hints(params)
    fields = {f.name: f for f in dataclasses.fields(params)}
    for key in raw:
        if key not in fields:
            have = ", ".join(fields) or "none"
            raise ConfigError(
                f"config key 'flight_software.params.{key}': {cls.__name__} takes no parameter "
                f"'{key}' (its parameters: {have})"
            )
    values = {}
    for name in fields:
        if name in raw:
            key = f"flight_software.params.{name}"
            try:
                values[name] = convert_value(hints[name], raw[name], key)
            except TypeError:  # a field type the configuration does not convert
                raise ConfigError(
                    f"config key '{key}': {cls.__name__}.Params declares it as {hints[name]!r}; "
                    "a parameter is a float, int, bool, str, list or dict"
                ) from None
    try:
        return params(**values)
    except TypeError as exc:  # a field without a default left out
        raise ConfigError(f"config key 'flight_software.params': {cls.__name__}: {exc}") from None
    except BaseException as exc:  # the Params' own checks (__post_init__) refused a value
        if not users_exception(exc):
            raise
        raise ConfigError(
            f"config key 'flight_software.params': {cls.__name__}.Params refused the values: "
            f"{type(exc).__name__}: {exc}"
        ) from None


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
    """The right wing follows the left one as soon as the left is seen far enough out; past the
    timeout, only if the left one cannot be seen at all (``fallback`` sensed), or whatever the
    sensors say (``fallback`` timeout)."""

    needs_sensors = True  # its keys: flight_software.closed_loop (it reads no params)

    def reset(self, cfg: Config) -> None:
        super().reset(cfg)
        p = cfg.flight_software.closed_loop
        self.T_SL = cfg.deployment.T_SL
        self.trigger = math.radians(p.trigger_angle_deg)
        self.margin = p.margin_s
        self.timeout = p.timeout_s
        self.fallback = p.fallback
        self.debounce = p.debounce_samples
        self.left_sent = self.right_sent = False
        self.count = 0
        self.blind_count = 0  # consecutive samples without a valid left encoder or latch switch
        self.trigger_time: float | None = None  # when the right-wing trigger held (s)
        self.reason = ""

    def left_out(self, frame: SensorFrame) -> bool:
        """The left wing is far enough out: its encoder at the trigger angle, or its latch
        switch closed (each only when valid)."""
        enc = frame.encoder_valid[1] and frame.encoder_angle[1] >= self.trigger
        latch = frame.latch_valid[1] and frame.latch_closed[1]
        return bool(enc or latch)

    @staticmethod
    def blind(frame: SensorFrame) -> bool:
        """Nothing says where the left wing is: neither its encoder nor its latch switch valid."""
        return not (frame.encoder_valid[1] or frame.latch_valid[1])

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
            self.blind_count = self.blind_count + 1 if self.blind(frame) else 0
        timed_out = last_sample_at_or_before(t_timeout, self.rate_hz) <= t
        if self.count >= self.debounce:
            self.right_sent, self.trigger_time, self.reason = True, t, "left wing out"
            # the margin after the trigger; fallback timeout: the timeout stays the latest time
            latest = max(t_timeout, t) if self.fallback == "timeout" else math.inf
            out.append(ReleaseCommand("right", min(t + self.margin, latest)))
        elif timed_out and (self.fallback == "timeout" or self.blind_count >= self.debounce):
            self.right_sent = True
            self.reason = "timeout" if self.fallback == "timeout" else "timeout, left wing unseen"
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


def _import_module(mod_name: str):
    """Import a user's sequencer module the one way every command does: the working directory
    first, then ``PYTHONPATH`` and the installed packages (as ``python -m`` would)."""
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.insert(0, cwd)
    return importlib.import_module(mod_name)


def load_sequencer(spec: str) -> Sequencer:
    """The sequencer a ``flight_software.sequencer`` string names: "fixed", "closed_loop" or
    "module:Class" (imported from the working directory, ``PYTHONPATH`` or the installed
    packages; a Sequencer subclass built with no arguments). Not yet reset. A bad name, a module
    that does not import or a class that is missing or not a Sequencer is a ConfigError naming
    ``flight_software.sequencer``; an exception inside the module's import is a SequencerError
    (the user's code failed, with its file and line)."""
    key = "config key 'flight_software.sequencer'"
    if spec in BUILTIN:
        return BUILTIN[spec]()
    if spec in SEQUENCER_NAMES or not re.match(SEQUENCER_PATTERN, spec):
        raise ConfigError(f"{key} must be fixed, closed_loop or module:Class, got {spec!r}")
    mod_name, cls_name = spec.split(":")
    try:
        with _no_process_exit():
            mod = _import_module(mod_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and mod_name.startswith(exc.name):  # the module itself
            raise ConfigError(
                f"{key}: no module named '{mod_name}' (looked in the working directory "
                f"{os.getcwd()}, PYTHONPATH and the installed packages)"
            ) from None
        raise SequencerError(spec, "import", exc) from None
    except BaseException as exc:  # the user's module raised (or exited) while importing
        if not users_exception(exc):
            raise
        raise SequencerError(spec, "import", exc) from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise ConfigError(f"{key}: module '{mod_name}' ({mod.__file__}) has no '{cls_name}'")
    if not (isinstance(cls, type) and issubclass(cls, Sequencer)):
        raise ConfigError(
            f"{key}: '{spec}' is a {type(cls).__name__}, not a sim_core.sequencers.Sequencer "
            "subclass"
        )
    try:
        with _no_process_exit():
            return cls()
    except BaseException as exc:
        if not users_exception(exc):
            raise
        raise SequencerError(spec, "__init__", exc) from None


def users_exception(exc: BaseException) -> bool:
    """Whether an exception that came out of the user's flight software is its own failure:
    every exception it raises, and every way it may try to end the process or the loop
    (``sys.exit``: SystemExit, KeyboardInterrupt, GeneratorExit), which a flight loop must report
    as the flight software's error, never take as the run's end (an exit 0 with no verdict). Not
    the user's: a SequencerError (already reported), a stop signal of this process
    (:class:`sim_core.interrupts.Interrupted`, which the commands and the graph's nodes raise),
    the run's own time limit running out (:class:`sim_core.interrupts.RunTimeout`),
    and a plain KeyboardInterrupt while Python's own SIGINT handler is installed (Ctrl-C in an
    interactive session that called the library directly)."""
    if isinstance(exc, (SequencerError, Interrupted, RunTimeout)):
        return False
    interactive = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    return not (type(exc) is KeyboardInterrupt and interactive)


# ---- a sequencer that misbehaves -----------------------------------------------------------------
_LIBRARY_DIRS = tuple(
    os.path.realpath(p)
    for p in {sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib")}
)


def is_library_file(filename: str) -> bool:
    """Whether a source file belongs to Python's own library or an installed package (not to
    the user's code or an editable checkout of ours)."""
    return os.path.realpath(filename).startswith(_LIBRARY_DIRS)


_INTERRUPTS_FILE = sys.modules[Interrupted.__module__].__file__


def code_location(tb) -> str:
    """``file:line in function`` of the innermost frame of a traceback that is not in Python's
    own library or an installed package (the user's code, or ours), else the innermost frame."""
    # the stand-ins (os._exit's in _no_process_exit, the time limit's handler) are where they
    # raised, not where the user's code was
    frames = [
        f
        for f in traceback.extract_tb(tb)
        if not (f.filename == __file__ and f.name == "refused")
        and not (f.filename == _INTERRUPTS_FILE and f.name == "expire")
    ]
    if not frames:
        return "?"
    mine = [f for f in frames if not is_library_file(f.filename)]
    f = (mine or frames)[-1]
    return f"{f.filename}:{f.lineno} in {f.name}"


class SequencerError(RuntimeError):
    """The flight software failed: one of its methods raised, or it issued a command that cannot
    be carried out. Not a physical outcome: a scenario that meets one is an error, never a
    verdict. ``to_dict()`` is what the graph and the reports carry."""

    def __init__(
        self,
        spec: str,
        method: str,
        exc: BaseException | None = None,
        message: str | None = None,
        t: float | None = None,
    ):
        self.spec, self.method, self.t = spec, method, t
        if exc is not None:
            self.type = type(exc).__name__
            self.message = str(exc)
            self.where = code_location(exc.__traceback__)
            self.traceback = "".join(traceback.format_exception(exc)).rstrip()
        else:
            self.type, self.message, self.where, self.traceback = "InvalidCommand", message, "", ""
        what = f"{self.type}: {self.message}" if self.message else self.type
        super().__init__(self._summary(what, ""))

    def _summary(self, what: str, stuck: str) -> str:
        """The one-line text: the sequencer, the method, the time, ``what`` happened and where
        (``stuck``: the words before the location)."""
        at = "" if self.t is None else f" at t = {self.t:.6g} s"
        loc = f" ({stuck}{self.where})" if self.where else ""
        return f"flight software '{self.spec}' {self.method}{at}: {what}{loc}"

    kind = "flight_software"  # names.ERROR_KINDS

    @classmethod
    def timed_out(
        cls, spec: str, exc: BaseException, method: str, t: float | None
    ) -> SequencerError:
        """A call that took longer than its limit (``exc``: the RunTimeout, raised where the call
        was): a ``no_answer`` error naming the innermost frame of the user's code then."""
        err = cls(spec, method, exc, t=t)
        err.kind, err.type = NO_ANSWER, "NoAnswer"
        err.message = f"no answer within {exc} of wall time"
        err.args = (err._summary(err.message, "stuck at "),)
        return err

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "sequencer": self.spec,
            "method": self.method,
            "t": self.t,
            "type": self.type,
            "message": self.message,
            "where": self.where,
            "traceback": self.traceback,
            "text": str(self),
        }


def check_command(cmd, t_now: float, max_time_s: float, spec: str) -> ReleaseCommand:
    """A sequencer's command, checked: a ReleaseCommand for a known wing at a finite time no
    earlier than ``t_now`` (the frame it answers, s; 1e-9 s of rounding allowed) and no later
    than ``max_time_s`` (``flight_software.max_time_s``: the latest a run goes on for a command
    it has not had). Anything else is a SequencerError naming it."""

    def bad(text: str) -> SequencerError:
        return SequencerError(spec, "step", message=text, t=t_now)

    if not isinstance(cmd, ReleaseCommand):
        raise bad(f"step returned {cmd!r}, not a ReleaseCommand")
    if cmd.wing not in WING_NAMES:
        raise bad(f"release command for unknown wing {cmd.wing!r} (wings: right, left)")
    t = cmd.t
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        raise bad(f"release command for the {cmd.wing} wing at t = {t!r}: not a finite time")
    if t < t_now - 1e-9:
        raise bad(
            f"release command for the {cmd.wing} wing at t = {t:.6g} s, before the frame it "
            f"answers (t = {t_now:.6g} s)"
        )
    if t > max_time_s:
        raise bad(
            f"release command for the {cmd.wing} wing at t = {t:.6g} s, after "
            f"flight_software.max_time_s = {max_time_s:g} s"
        )
    return ReleaseCommand(cmd.wing, stamped_time(float(max(t, t_now))))  # as the wire has it


class ProcessExitError(SystemExit):
    """The flight software called ``os._exit`` (raised in its place while it runs)."""


@contextlib.contextmanager
def _no_process_exit():
    """While the user's code runs, ``os._exit`` raises ProcessExitError instead of ending the
    process without a word (an exit 0 that a caller would take for a pass); it is the user's
    error then (users_exception), reported as any other."""
    real = os._exit

    def refused(code: int = 0) -> None:
        raise ProcessExitError(
            f"os._exit({code}) called: the flight software may not end the process"
        )

    os._exit = refused
    try:
        yield
    finally:
        os._exit = real


# The wall time each call of the flight software may take (s; None: no limit), while
# :func:`answer_limit` is active: ``simulate --timeout`` and a scenario's ``timeout:``
_ANSWER_LIMIT: contextvars.ContextVar[float | None] = contextvars.ContextVar(
    "answer_limit", default=None
)


@contextlib.contextmanager
def answer_limit(seconds: float | None):
    """While active, every call into the flight software that takes longer than ``seconds`` of
    wall time is a ``no_answer`` SequencerError naming where it was (the run's own work, a first
    compilation say, is not counted)."""
    token = _ANSWER_LIMIT.set(seconds)
    try:
        yield
    finally:
        _ANSWER_LIMIT.reset(token)


class GuardedSequencer:
    """A sequencer as both flight loops drive it (``sim_core.flight`` and the graph's sequencer
    node): every call's exception becomes a SequencerError with the user's file and line, every
    command is checked (:func:`check_command`), a repeated command for a wing is dropped, and a
    ``next_action`` that is not a time after ``t`` is an error."""

    def __init__(self, seq: Sequencer, spec: str):
        self.seq, self.spec = seq, spec
        self.needs_sensors = bool(getattr(seq, "needs_sensors", True))
        self.sent: set[str] = set()
        self.max_time_s = math.inf

    def _call(self, method: str, t: float | None, *args):
        try:
            with _no_process_exit(), time_limit(_ANSWER_LIMIT.get()):
                return getattr(self.seq, method)(*args)
        except RunTimeout as exc:
            raise SequencerError.timed_out(self.spec, exc, method, t) from None
        except BaseException as exc:  # sys.exit and KeyboardInterrupt too (users_exception)
            if not users_exception(exc):
                raise
            raise SequencerError(self.spec, method, exc, t=t) from None

    def reset(self, cfg: Config) -> None:
        self.sent = set()
        self.max_time_s = cfg.flight_software.max_time_s
        self._call("reset", None, cfg)

    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        """The new commands of this frame (checked; repeats dropped)."""
        out = self._call("step", frame.t, frame)
        try:
            cmds = list(out or [])
        except TypeError:
            raise SequencerError(
                self.spec, "step", message=f"step returned {out!r}, not a list", t=frame.t
            ) from None
        new = []
        for c in cmds:
            c = check_command(c, frame.t, self.max_time_s, self.spec)
            if c.wing not in self.sent:
                self.sent.add(c.wing)
                new.append(c)
        return new

    def next_action(self, t: float) -> float:
        nxt = self._call("next_action", t, t)
        ok = isinstance(nxt, (int, float)) and not isinstance(nxt, bool) and not math.isnan(nxt)
        if not ok or nxt < t:
            raise SequencerError(
                self.spec, "next_action", message=f"returned {nxt!r}, not a time >= {t:g}", t=t
            )
        return float(nxt)


def check_sequencer(cfg: Config) -> Sequencer:
    """The configured sequencer, loaded (:func:`load_sequencer`) and its
    ``flight_software.params`` checked against its ``Params``: a bad name, module, class or
    parameter is a ConfigError naming the key (exit 2 before any run), an exception of the
    user's module a SequencerError. Not yet reset."""
    seq = load_sequencer(cfg.flight_software.sequencer)
    sequencer_params(type(seq), cfg.flight_software.params)
    return seq


def load_guarded(spec: str) -> GuardedSequencer:
    """:func:`load_sequencer` wrapped in a :class:`GuardedSequencer` (not yet reset)."""
    return GuardedSequencer(load_sequencer(spec), spec)
