"""sim_core: the three-body Mars-aircraft wing-deployment simulator (no ROS imports).

Entry points: :func:`load_config`, :func:`simulate` (one call), :class:`DeploymentRun` (one run
advanced by the caller: the stepping interface for the ROS simulator node),
:func:`sim_core.trim.trim` (deployed glide).
"""

__version__ = "0.2.0"

from ._numba_cache import configure as _configure_numba_cache

_configure_numba_cache()

from .config import Config, ConfigError, load_config  # noqa: E402
from .deployment import DeploymentRun, Event  # noqa: E402
from .model import Model, build_model  # noqa: E402
from .simulation import SimulationResult, end_time, simulate  # noqa: E402

__all__ = [
    "Config",
    "ConfigError",
    "DeploymentRun",
    "Event",
    "Model",
    "SimulationResult",
    "build_model",
    "end_time",
    "load_config",
    "simulate",
]
