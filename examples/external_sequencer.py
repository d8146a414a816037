"""A flight-software release sequencer in its own process: the decision logic alone.

It imports nothing of marsdeploy's simulator: the client package ``marsdeploy_fsw`` (plain rclpy,
ros2_ws/src/marsdeploy_fsw) speaks the graph's contract for it (the scenario, the ready answer,
the scenario marks, the lockstep grant, and the wait for the sensor samples stamped at each
clock). Run a suite with it in place of the shipped sequencer:

    mars-deploy fsil examples/fsil_suite.yaml --sequencer-cmd "python examples/external_sequencer.py"

The logic: the left wing at the scenario's T_SL; the right wing at T_SR, but never into a left
wing still held short of its lock: if the left encoder reads less than GUARD_DEG at T_SR, the
right wing waits for it (a left encoder without data does not hold the right wing back). Each
release is logged with the left encoder's reading at that sample.
"""

from __future__ import annotations

import math

from marsdeploy_fsw import FlightSoftware, run

GUARD_DEG = 150.0  # deg: the left wing far enough out (the shipped closed_loop's trigger angle)
EPS_S = 1e-9  # s: a stamp's nanoseconds in seconds may fall a rounding below the time it is


class GuardedDelay(FlightSoftware):
    sensors = ("encoders",)  # sensor_msgs/JointState: position [right, left] in rad

    def step(self, t, samples):
        left_deg = math.degrees(samples["encoders"].position[1])  # NaN: no data
        out = []
        if "left" not in self.released and t >= self.scenario.T_SL - EPS_S:
            out.append("left")
        held = left_deg < GUARD_DEG  # False for NaN: an unseen wing does not hold it back
        if "right" not in self.released and t >= self.scenario.T_SR - EPS_S and not held:
            out.append("right")
        for wing in out:
            self.log.info(f"{wing} wing at t = {t:.3f} s: left encoder {left_deg:.1f} deg")
        return out

    def next_action(self, t):
        """Nothing can happen before T_SL, then before T_SR: the simulator runs up to them."""
        if "left" not in self.released:
            return max(self.scenario.T_SL, t + 1e-6)
        return max(self.scenario.T_SR, t + 1e-6)


if __name__ == "__main__":
    run(GuardedDelay())
