"""Which sensor samples belong to which /clock: plain Python, no rclpy.

DDS keeps the order of one topic's messages (reliable, one publisher) but gives none across
topics: the encoder sample stamped t may arrive before or after the /clock of t, and a topic may
still be delivering the previous scenario's samples when the next scenario's clock starts. A
:class:`ClockPairing` turns the two kinds of arrival into one sequence: each /clock of the
current scenario, in order, with the sample of every waited-for topic stamped at exactly its time,
whatever the order in which they came.

Stamps are integer nanoseconds of sim time (``sec * 10**9 + nanosec``), compared exactly: the
simulator stamps a sample and the /clock of its time with the same value.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class ContractError(RuntimeError):
    """The graph broke its own contract (a stamp went back within a scenario: another simulator
    publishes on this ROS domain)."""


class ClockPairing:
    """The clocks of one scenario, each with its samples of the waited-for ``topics``.

    A stream (the clock or a topic) belongs to the current scenario from its first message
    stamped 0: every scenario starts at t = 0, and each stream's messages arrive in order, so what
    a stream delivers before its 0 after :meth:`reset` is the previous scenario's and is dropped.
    """

    def __init__(self, topics: Iterable[str]) -> None:
        self.topics = tuple(topics)
        self.reset()

    def reset(self) -> None:
        """A new scenario: every stream waits for its stamp 0; nothing is kept."""
        self.started = {s: False for s in (None, *self.topics)}  # None: the clock
        self.last = {s: -1 for s in self.started}
        self.clocks: list[int] = []  # clocks received, not yet given out, in order
        self.samples: dict[str, dict[int, Any]] = {s: {} for s in self.topics}

    def _accept(self, stream: str | None, stamp_ns: int) -> bool:
        """Whether a message of ``stream`` stamped ``stamp_ns`` belongs to this scenario."""
        if not self.started[stream]:
            if stamp_ns != 0:
                return False  # the previous scenario's, still queued
            self.started[stream] = True
        elif stamp_ns == self.last[stream]:
            return False  # the same time again: nothing new
        elif stamp_ns < self.last[stream]:
            what = "/clock" if stream is None else stream
            raise ContractError(
                f"{what} went from {self.last[stream] * 1e-9:.9g} s back to {stamp_ns * 1e-9:.9g}"
                " s within a scenario: another simulator publishes on this ROS domain"
            )
        self.last[stream] = stamp_ns
        return True

    def clock(self, stamp_ns: int) -> None:
        """A /clock arrived."""
        if self._accept(None, stamp_ns):
            self.clocks.append(stamp_ns)

    def sample(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """A sample of a waited-for ``topic`` arrived."""
        if self._accept(topic, stamp_ns):
            self.samples[topic][stamp_ns] = msg

    def due(self) -> list[tuple[int, dict[str, Any]]]:
        """Every clock, in order, whose samples are all in: (stamp, {topic: msg}); each is given
        out once, and the samples up to it are dropped. A clock waits for its samples, and every
        later clock waits behind it."""
        out = []
        while self.clocks:
            t = self.clocks[0]
            if any(t not in self.samples[s] for s in self.topics):
                break
            self.clocks.pop(0)
            out.append((t, {s: self.samples[s][t] for s in self.topics}))
            for s in self.topics:
                self.samples[s] = {k: v for k, v in self.samples[s].items() if k > t}
        return out
