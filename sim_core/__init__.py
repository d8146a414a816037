"""sim_core: the three-body Mars-aircraft wing-deployment simulator (no ROS imports).

Entry points: :func:`load_config`, :func:`simulate` (one call), :class:`DeploymentRun` (one run
advanced by the caller: the stepping interface for the ROS simulator node),
:func:`sim_core.trim.trim` (deployed glide).
"""

__version__ = "0.2.0"

from ._numba_cache import configure as _configure_numba_cache

_configure_numba_cache()

from typing import TYPE_CHECKING  # noqa: E402

# The entry points, imported when first named (PEP 562): a process that needs only the
# interface or the configuration (the recorder node, a tool reading a recording) does not import
# numba and the kernels with them.
_EXPORTS = {
    "Config": "config",
    "ConfigError": "config",
    "load_config": "config",
    "DeploymentRun": "deployment",
    "Event": "deployment",
    "Model": "model",
    "build_model": "model",
    "SimulationResult": "simulation",
    "end_time": "simulation",
    "simulate": "simulation",
}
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

if TYPE_CHECKING:
    from .config import Config, ConfigError, load_config
    from .deployment import DeploymentRun, Event
    from .model import Model, build_model
    from .simulation import SimulationResult, end_time, simulate


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sim_core' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
