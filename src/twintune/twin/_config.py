"""The whole twin configuration, its presets, and its TOML form.

``TwinConfig`` groups the sections ``[axis]``, ``[sensing]``, ``[control]`` and
``[simulation]``; ``twintune config show`` prints exactly what ``TwinConfig.to_toml`` writes and
``TwinConfig.from_toml`` reads it back. Unknown sections or keys are errors, never ignored.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from ._parameters import AxisParameters, ControlSettings, SensingParameters, SimulationSettings

__all__ = ["TwinConfig", "CONFIG_PRESETS", "ConfigError"]


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message names the key."""


_SECTIONS = {
    "axis": AxisParameters,
    "sensing": SensingParameters,
    "control": ControlSettings,
    "simulation": SimulationSettings,
}


@dataclass(frozen=True, kw_only=True)
class TwinConfig:
    """Everything the twin needs besides the tuned gains."""

    axis: AxisParameters = field(default_factory=AxisParameters)
    sensing: SensingParameters = field(default_factory=SensingParameters)
    control: ControlSettings = field(default_factory=ControlSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")

    @property
    def F_C_nom(self) -> float:
        """The drive's friction estimate used by the feed-forward (N m), 0 when it is off."""
        if not self.control.friction_ff:
            return 0.0
        return self.axis.F_C if self.control.F_C_nom is None else self.control.F_C_nom

    # --- presets ------------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str) -> TwinConfig:
        """A named configuration; 'paper' is Table I with the model page's defaults."""
        if name not in CONFIG_PRESETS:
            allowed = ", ".join(sorted(CONFIG_PRESETS))
            raise ConfigError(f"unknown configuration preset {name!r}; allowed: {allowed}")
        return CONFIG_PRESETS[name]()

    def replace(self, **sections: Any) -> TwinConfig:
        """A copy with whole sections, or single fields as ``axis={"J_L": 8e-4}``, changed."""
        new: dict[str, Any] = {}
        for name, value in sections.items():
            if name not in _SECTIONS:
                raise ConfigError(f"unknown section {name!r}; allowed: {', '.join(_SECTIONS)}")
            if isinstance(value, dict):
                value = getattr(self, name).replace(**value)
            new[name] = value
        return dataclasses.replace(self, **new)

    # --- dict / TOML --------------------------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for name in _SECTIONS:
            # TOML has no null: an unset optional value is simply left out.
            out[name] = {k: v for k, v in getattr(self, name).to_dict().items() if v is not None}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TwinConfig:
        if not isinstance(data, dict):
            raise ConfigError(f"a configuration must be a table of sections, got {data!r}")
        unknown = sorted(set(data) - set(_SECTIONS))
        if unknown:
            raise ConfigError(
                f"unknown section [{unknown[0]}]; allowed sections: {', '.join(_SECTIONS)}"
            )
        kwargs = {}
        for name, section_cls in _SECTIONS.items():
            values = data.get(name, {})
            if not isinstance(values, dict):
                raise ConfigError(f"[{name}] must be a table of keys, got {values!r}")
            try:
                kwargs[name] = section_cls.from_dict(values)
            except ConfigError:
                raise
            except (TypeError, ValueError) as exc:
                raise ConfigError(str(exc)) from None
        return cls(**kwargs)

    def to_toml(self) -> str:
        """The configuration as TOML, with every key's unit and meaning as a comment."""
        lines = [
            "# twintune configuration: the digital twin of one feed-drive axis.",
            "# Units are SI; see docs/model.md for the model.",
            "",
        ]
        data = self.to_dict()
        for name, section_cls in _SECTIONS.items():
            lines.append(f"[{name}]")
            described = {n: (u, d) for n, u, d in section_cls.describe()}
            for key, value in data[name].items():
                unit, doc = described[key]
                rendered = tomli_w.dumps({key: value}).strip()
                lines.append(f"{rendered:<34} # {doc} ({unit})")
            for key, (unit, doc) in described.items():
                if key not in data[name]:
                    lines.append(f"# {key} = ...{'':<24} # {doc} ({unit})")
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def from_toml(cls, path: str | Path) -> TwinConfig:
        """Read a configuration file; errors name the file, the key and what is allowed."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"configuration file {str(path)!r} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read configuration file {str(path)!r}: {exc}") from None
        return cls.from_toml_string(text, source=str(path))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>") -> TwinConfig:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml(), encoding="utf-8")


CONFIG_PRESETS = {"paper": TwinConfig}
