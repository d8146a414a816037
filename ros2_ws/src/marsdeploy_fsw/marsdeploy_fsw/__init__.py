"""marsdeploy_fsw: a client for flight software in its own process (``mars-deploy fsil
--sequencer-cmd``). Plain rclpy and the standard library; nothing of marsdeploy.

:class:`FlightSoftware` is the user's decision logic, :func:`run` its node; :mod:`.contract` the
topics, types and QoS it speaks; :mod:`.pairing` how each /clock gets its sensor samples.
"""

from .client import FlightSoftware, Scenario, run
from .pairing import ClockPairing, ContractError

__all__ = ["ClockPairing", "ContractError", "FlightSoftware", "Scenario", "run"]
