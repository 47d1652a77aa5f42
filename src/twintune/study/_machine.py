"""The "machine": a plant that differs from the nominal twin the way a real axis does.

The paper validates the tuned gains on the physical axis. Here the validation plant is the twin
with its *true* parameters moved by configurable amounts, while the drive's settings stay
what they were (its friction feed-forward still uses the twin's nominal friction):

- load inertia, Coulomb friction and backlash off by a relative amount each;
- viscous friction the twin leaves out;
- a slower closed current loop;
- measurement noise drawn with another seed.

``MachineDeviation`` holds the amounts; ``machine_config`` applies them to a twin
configuration. The defaults are the kind of mismatch an identification leaves on a ball-screw
axis (a few to tens of percent); every one is a key of ``[machine]`` in a study file.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import _validate as val
from ..twin import ConfigError, TwinConfig

__all__ = ["MachineDeviation", "machine_config"]


@dataclass(frozen=True, kw_only=True)
class MachineDeviation:
    """How the machine differs from the twin.

    Attributes
    ----------
    J_L_rel : float
        Relative change of the load inertia (0.10 = 10 % heavier).
    F_C_rel : float
        Relative change of the Coulomb friction.
    b_lin_rel : float
        Relative change of the backlash.
    F_V : float
        Viscous friction of the machine (N m s/rad), absent from the twin.
    tau_i_factor : float
        The machine's closed current loop is this many times slower.
    noise_seed_offset : int
        The machine's measurement noise uses the twin's seed plus this.
    """

    J_L_rel: float = 0.10
    F_C_rel: float = 0.20
    b_lin_rel: float = 0.25
    F_V: float = 1e-3
    tau_i_factor: float = 1.5
    noise_seed_offset: int = 1

    def __post_init__(self) -> None:
        val.real("machine.J_L_rel", self.J_L_rel, low=-0.9, high=10.0)
        val.real("machine.F_C_rel", self.F_C_rel, low=-1.0, high=10.0)
        val.real("machine.b_lin_rel", self.b_lin_rel, low=-1.0, high=10.0)
        val.real("machine.F_V", self.F_V, low=0.0)
        val.real("machine.tau_i_factor", self.tau_i_factor, low=0.0, low_open=True, high=100.0)
        val.integer("machine.noise_seed_offset", self.noise_seed_offset, low=1)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MachineDeviation:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(
                f"unknown key 'machine.{unknown[0]}'; allowed keys in [machine]: "
                f"{', '.join(sorted(names))}"
            )
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            raise ConfigError(str(exc)) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> MachineDeviation:
        """The ``[machine]`` table of a TOML file (other tables are ignored)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"machine file {str(path)!r} does not exist") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read it: {exc}") from None
        table = data.get("machine", {})
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [machine] must be a table, got {table!r}")
        try:
            return cls.from_dict(table)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None


def machine_config(twin: TwinConfig, dev: MachineDeviation) -> TwinConfig:
    """The machine's configuration: the twin's with the true plant moved by ``dev``.

    The drive keeps the twin's friction estimate for its feed-forward, as it was commissioned.
    """
    a = twin.axis
    control = twin.control
    if control.friction_ff and control.F_C_nom is None:
        control = control.replace(F_C_nom=a.F_C)  # the drive was set up on the nominal axis
    return twin.replace(
        axis=a.replace(
            J_L=a.J_L * (1 + dev.J_L_rel),
            F_C=a.F_C * (1 + dev.F_C_rel),
            b_lin=a.b_lin * (1 + dev.b_lin_rel),
            F_V=a.F_V + dev.F_V,
            tau_i=a.tau_i * dev.tau_i_factor,
        ),
        sensing=twin.sensing.replace(seed=twin.sensing.seed + dev.noise_seed_offset),
        control=control,
    )
