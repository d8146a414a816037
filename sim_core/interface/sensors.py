"""What the flight software sees and says, as plain data: one sensor sample and a release command.

The same :class:`SensorFrame` is built offline by ``sim_core.sensors.SensorModel`` and, in the
graph, from the sensor topics of ``contract`` (``IMU``, ``ENCODERS``, ``LATCH``, ``PRESSURE_*``);
a ``sim_core.sequencers.Sequencer`` turns frames into :class:`ReleaseCommand`. Axes are body A's
(origin at A's CG, X forward, Y right, Z down: FRD, as the rest of the model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

NAN = math.nan


@dataclass
class SensorFrame:
    """One sample of every sensor at sim time ``t`` (s). Invalid channels hold NaN."""

    t: float
    # accelerometer: non-gravitational force on A / m_A, m/s^2, A's axes (FRD)
    imu_specific_force: tuple[float, float, float] = (NAN, NAN, NAN)
    imu_angular_rate: tuple[float, float, float] = (NAN, NAN, NAN)  # rad/s, A's axes
    imu_valid: bool = False
    encoder_angle: tuple[float, float] = (NAN, NAN)  # rad, [right, left]; 0 folded, pi aligned
    encoder_valid: tuple[bool, bool] = (False, False)
    latch_closed: tuple[bool, bool] = (False, False)  # [right, left]
    latch_valid: tuple[bool, bool] = (False, False)
    static_pressure_Pa: float = NAN
    dynamic_pressure_Pa: float = NAN
    pressure_valid: bool = False
    extra: dict = field(default_factory=dict)  # room for a user's own channels


def time_frame(t: float) -> SensorFrame:
    """A frame carrying only the time (every channel invalid): what a sequencer that needs no
    sensors is given."""
    return SensorFrame(t)


@dataclass(frozen=True)
class ReleaseCommand:
    """Release ``wing`` ("right" or "left") at sim time ``t`` (s), ``t`` >= the time of the frame
    it was issued at."""

    wing: str
    t: float
