"""The release actuators (docs/fsil.md, "Actuator and faults"): from a release command to the
time each hinge is actually freed.

A command for a wing at time t frees it at t + ``actuators.latency_s`` + a uniform draw in
[0, ``actuators.jitter_s``] (seeded: stream 1 of ``sensors.seed``), plus ``late_s`` for a wing
whose fault is ``late``; a ``stuck`` wing never releases; with ``faults.both_at_once`` the first
command frees both hinges at once. A ``weak_spring`` fault is a property of the model (its
T_deploy scaled in ``model.build_model``), not of the command.
"""

from __future__ import annotations

from .config import Config
from .interface.names import WING_NAMES
from .interface.sensors import ReleaseCommand
from .sensors import sensor_rng


class ReleaseActuator:
    """Applies latency, jitter and the release faults to each command, once per wing."""

    def __init__(self, cfg: Config, seed: int | None = None):
        self.cfg = cfg
        self.seed = cfg.sensors.seed if seed is None else seed
        self.rng = None  # made at the first jittered command (none without jitter)
        self.commanded: set[str] = set()

    def _fault(self, wing: str):
        return getattr(self.cfg.faults, f"release_{wing}")

    def command(self, cmd: ReleaseCommand) -> list[tuple[str, float]]:
        """The (wing, effective release time) pairs a command causes; later repeats of a
        command for the same wing cause nothing."""
        if cmd.wing not in WING_NAMES:
            raise ValueError(f"release command for unknown wing {cmd.wing!r}")
        wings = list(WING_NAMES) if self.cfg.faults.both_at_once else [cmd.wing]
        wings = [w for w in wings if w not in self.commanded]
        if not wings:
            return []
        a = self.cfg.actuators
        # with jitter, one draw per command whatever the faults, so the stream stays aligned
        jitter = 0.0
        if a.jitter_s > 0:
            if self.rng is None:
                self.rng = sensor_rng(self.seed, 1)
            jitter = float(self.rng.uniform(0.0, 1.0)) * a.jitter_s
        out = []
        for w in sorted(wings, key=lambda w: w != cmd.wing):
            self.commanded.add(w)
            f = self._fault(w)
            if f.kind == "stuck":
                continue
            t = cmd.t + a.latency_s + jitter + (f.late_s if f.kind == "late" else 0.0)
            out.append((w, t))
        return out
