"""How a command ends on a signal: SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in the
main thread (once: a second signal does not cut short the stopping of what the first one
interrupts), so every command stops what it started, keeps or writes what has finished, and exits
128 + the signal number."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


class Interrupted(KeyboardInterrupt):
    """A signal reached the command: ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class RunTimeout(BaseException):
    """The wall-clock time a run was given ran out (:func:`time_limit`); a BaseException, so that
    the user's ``except Exception`` cannot take it. ``seconds``: the limit."""

    def __init__(self, seconds: float):
        super().__init__(f"{seconds:g} s")
        self.seconds = seconds


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """While active (in the main thread; with ``seconds`` None, or elsewhere, it does nothing):
    RunTimeout is raised in the main thread once ``seconds`` of wall time have passed, wherever
    it is (a flight software stuck in its step: the traceback says where)."""
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(_signum: int, _frame) -> None:
        raise RunTimeout(seconds)

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def exit_code_of(exc: BaseException) -> int:
    """128 + the signal number of an interruption (130 for a plain KeyboardInterrupt)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


@contextlib.contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """While active (in the main thread; elsewhere it does nothing), the first of SIGNALS raises
    :class:`Interrupted` and later ones are ignored; the previous handlers come back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def interrupt(signum: int, _frame) -> None:
        if fired:  # the first one is being handled: let the stopping finish
            return
        fired.append(signum)
        raise Interrupted(signum)

    previous = {s: signal.signal(s, interrupt) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
