"""Flight software that misbehaves, for the reliability tests (tests/test_reliability.py): each
class releases the left wing at once and then, from ``t_bad`` (0.5 s) on, does one wrong thing.
The tests copy this file into the working directory of the command they run (a user's module is
imported from there: sim_core.sequencers.load_sequencer)."""

from __future__ import annotations

import math
import os
import signal
import sys
import time

from sim_core.interface.sensors import ReleaseCommand
from sim_core.sequencers import FixedDelay, Sequencer

T_BAD = 0.5  # s: when each one goes wrong
SLOW_FIRST_STEP_S = 8.0  # s its first step takes (code compiled on first use, say)


class _LeftAtOnce(Sequencer):
    needs_sensors = False  # visited at every sample time (the default next_action)

    def reset(self, cfg):
        super().reset(cfg)
        self.left = False

    def step(self, frame):
        if frame.t >= T_BAD:
            return self.bad(frame)
        if not self.left:
            self.left = True
            return [ReleaseCommand("left", frame.t)]
        return []

    def bad(self, frame):
        return []


class Boom(_LeftAtOnce):
    def bad(self, frame):
        raise RuntimeError("boom")  # BOOM_LINE


class Chatty(FixedDelay):
    """The paper's schedule, printing 20 kB at every sample (its log fills by megabytes)."""

    needs_sensors = False

    def step(self, frame):
        print(f"t = {frame.t:.3f} " + "x" * 20_000, flush=True)
        return super().step(frame)

    def next_action(self, t):
        return Sequencer.next_action(self, t)  # every sample


class Exits(_LeftAtOnce):
    def bad(self, frame):
        sys.exit(0)  # EXIT_LINE


class ExitsHard(_LeftAtOnce):
    def bad(self, frame):
        os._exit(0)


class KillsItsProcess(_LeftAtOnce):
    """Kills the very process it runs in (nothing can catch it: the process that ran it dies)."""

    def bad(self, frame):
        os.kill(os.getpid(), signal.SIGKILL)


class Interrupts(_LeftAtOnce):
    def bad(self, frame):
        raise KeyboardInterrupt


class ClosesGenerator(_LeftAtOnce):
    def bad(self, frame):
        raise GeneratorExit


class Hang(_LeftAtOnce):
    def bad(self, frame):
        time.sleep(3600.0)  # HANG_LINE
        return []


class FarFuture(_LeftAtOnce):
    def bad(self, frame):
        return [ReleaseCommand("right", 1e12)]


class NotATime(_LeftAtOnce):
    def bad(self, frame):
        return [ReleaseCommand("right", math.nan)]


_compiled: set[str] = set()


class SlowFirstUse(FixedDelay):
    """The paper's schedule, but its very first step in a process takes SLOW_FIRST_STEP_S."""

    def step(self, frame):
        if "step" not in _compiled:
            time.sleep(SLOW_FIRST_STEP_S)
            _compiled.add("step")
        return super().step(frame)


def line_of(marker: str) -> int:
    """The line of this file that carries ``marker`` (the tests check the reported location)."""
    with open(__file__) as fh:
        return next(i for i, line in enumerate(fh, 1) if marker in line and "line_of" not in line)
