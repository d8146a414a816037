"""sim_core: the three-body Mars-aircraft wing-deployment simulator (no ROS imports).

Entry points: :func:`load_config`, :func:`simulate` (one call), :class:`Deployment` (stepping
interface for the ROS simulator node), :func:`sim_core.trim.trim` (deployed glide).
"""

from .config import Config, ConfigError, load_config
from .deployment import Deployment, Event
from .model import Model, build_model
from .simulation import SimulationResult, end_time, simulate

__all__ = [
    "Config",
    "ConfigError",
    "Deployment",
    "Event",
    "Model",
    "SimulationResult",
    "build_model",
    "end_time",
    "load_config",
    "simulate",
]
