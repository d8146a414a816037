"""A release sequencer of one's own that takes parameters (docs/fsil.md, "Parameters for a
user's sequencer"): the left wing at t = 0, the right wing ``margin_s`` after the left encoder
first reads ``trigger_deg``. One class serves every value; each value is a configuration::

    sequencer: threshold_sequencer:Threshold          # this file in the working directory
    config: {flight_software.params: {trigger_deg: 120.0, margin_s: 0.1}}

``Params`` types and checks the keys: an unknown key or a value of the wrong type is refused
before anything runs (exit 2, naming ``flight_software.params.KEY``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_core.interface.sensors import ReleaseCommand, SensorFrame
from sim_core.sequencers import INF, Sequencer


@dataclass(frozen=True)
class ThresholdParams:
    trigger_deg: float = 150.0  # deg the left encoder must read before the right wing goes
    margin_s: float = 0.05  # s from that sample to the right wing's release


class Threshold(Sequencer):
    Params = ThresholdParams
    needs_sensors = True

    def reset(self, cfg) -> None:
        super().reset(cfg)  # sets self.params, a ThresholdParams
        self.left = self.right = False

    def step(self, frame: SensorFrame) -> list[ReleaseCommand]:
        if not self.left:
            self.left = True
            return [ReleaseCommand("left", frame.t)]
        angle = math.degrees(frame.encoder_angle[1])
        if not self.right and frame.encoder_valid[1] and angle >= self.params.trigger_deg:
            self.right = True
            return [ReleaseCommand("right", frame.t + self.params.margin_s)]
        return []

    def next_action(self, t: float) -> float:
        return INF if self.right else super().next_action(t)
