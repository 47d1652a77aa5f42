"""The digital twin of the feed-drive axis (realisation notes: docs/model.md)."""

from ._config import CONFIG_PRESETS, ConfigError, TwinConfig
from ._linear import loop_responses, margins, pi_response
from ._parameters import (
    GAIN_NAMES,
    GAIN_PRESETS,
    GAIN_UNITS,
    AxisParameters,
    ControlSettings,
    Gains,
    SensingParameters,
    SimulationSettings,
)
from ._twin import SimulationResult, Traces, Twin, VelocityLoopTraces, as_gain_matrix

__all__ = [
    "AxisParameters",
    "CONFIG_PRESETS",
    "ConfigError",
    "ControlSettings",
    "GAIN_NAMES",
    "GAIN_PRESETS",
    "GAIN_UNITS",
    "Gains",
    "SensingParameters",
    "SimulationResult",
    "SimulationSettings",
    "Traces",
    "Twin",
    "TwinConfig",
    "VelocityLoopTraces",
    "as_gain_matrix",
    "loop_responses",
    "margins",
    "pi_response",
]
