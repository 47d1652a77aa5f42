"""twintune: tune CNC feed-drive servo axes on a digital twin.

The twin (``Twin``) simulates one axis: two-mass mechanics with backlash and friction, the
drive's current and velocity loops and the CNC's position loop with reversal compensation.
"""

from importlib.metadata import PackageNotFoundError, version

from . import metrics, references
from .metrics import BatchMetrics, Metrics
from .references import Reference
from .twin import (
    AxisParameters,
    ConfigError,
    ControlSettings,
    Gains,
    SensingParameters,
    SimulationSettings,
    Twin,
    TwinConfig,
)

try:
    __version__ = version("twintune")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "AxisParameters",
    "BatchMetrics",
    "ConfigError",
    "ControlSettings",
    "Gains",
    "Metrics",
    "Reference",
    "SensingParameters",
    "SimulationSettings",
    "Twin",
    "TwinConfig",
    "__version__",
    "metrics",
    "references",
]
