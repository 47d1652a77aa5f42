"""Typed, immutable parameters of the digital twin (realisation notes: ``docs/model.md``).

Every parameter is a field of a frozen, keyword-only dataclass with its unit and meaning in
the field's metadata; ``__post_init__`` validates each value and raises ``ValueError`` naming
the parameter, the value and the allowed range. Quantities derived from others (shaft
stiffness, travel per radian, ...) are properties, computed, never stored.

The true plant (``AxisParameters``) and the controller's settings (``ControlSettings``) are
separate objects: the drive's friction feed-forward uses its own estimate ``F_C_nom``, not the
plant's ``F_C``, which is what makes a digital twin differ from the machine it stands for.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .. import _validate as v

__all__ = [
    "AxisParameters",
    "SensingParameters",
    "ControlSettings",
    "SimulationSettings",
    "Gains",
    "GAIN_NAMES",
    "GAIN_UNITS",
    "GAIN_PRESETS",
]


def _p(
    default: Any,
    unit: str,
    doc: str,
    *,
    kind: str = "real",
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    choices: tuple[str, ...] = (),
) -> Any:
    """A dataclass field carrying its unit, its meaning and its validation rule."""
    meta = {
        "unit": unit,
        "doc": doc,
        "kind": kind,
        "low": low,
        "high": high,
        "low_open": low_open,
        "choices": choices,
    }
    return field(default=default, metadata=meta)


class _Validated:
    """Mixin: validates every field from its metadata, and offers dict round-trips."""

    section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            m = f.metadata
            name = f"{self.section}.{f.name}" if self.section else f.name
            value = getattr(self, f.name)
            if m["kind"] == "real":
                value = v.real(name, value, low=m["low"], high=m["high"], low_open=m["low_open"])
            elif m["kind"] == "int":
                value = v.integer(name, value, low=m["low"], high=m["high"])
            elif m["kind"] == "choice":
                value = v.choice(name, value, m["choices"])
            elif m["kind"] == "bool":
                value = v.boolean(name, value)
            elif m["kind"] == "optional_real":
                if value is not None:
                    value = v.real(
                        name, value, low=m["low"], high=m["high"], low_open=m["low_open"]
                    )
            object.__setattr__(self, f.name, value)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; overridden where a section has them."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - names)
        if unknown:
            allowed = ", ".join(sorted(names))
            key = f"{cls.section}.{unknown[0]}" if cls.section else unknown[0]
            raise ValueError(f"unknown key {key!r}; allowed keys in [{cls.section}]: {allowed}")
        return cls(**data)

    @classmethod
    def describe(cls) -> list[tuple[str, str, str]]:
        """(name, unit, meaning) of every field, for documentation and ``config show``."""
        return [(f.name, f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(cls)]  # type: ignore[arg-type]

    def replace(self, **changes: Any):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


@dataclass(frozen=True, kw_only=True)
class AxisParameters(_Validated):
    """The true plant: two-mass mechanics, transmission and the drive's current loop.

    Defaults are the paper's Table I and the model page §1–2. All inertias, torques and
    frictions are referred to the motor shaft.
    """

    section: ClassVar[str] = "axis"

    J_M: float = _p(2.9e-4, "kg m^2", "motor inertia", low=0.0, low_open=True)
    J_L: float = _p(
        4.2e-4, "kg m^2", "load inertia referred to the motor shaft", low=0.0, low_open=True
    )
    f_01: float = _p(
        70.0, "Hz", "omega_01/2pi, eq. (1): omega_01 = sqrt(K/J_L)", low=0.0, low_open=True
    )
    D_1: float = _p(0.15, "-", "damping, eq. (2): D_1 = B/(2 omega_01 J_L)", low=0.0)
    K_t: float = _p(0.74, "N m/A", "motor torque constant", low=0.0, low_open=True)
    F_C: float = _p(0.625, "N m", "Coulomb friction torque on the load, eq. (5)", low=0.0)
    F_V: float = _p(0.0, "N m s/rad", "viscous friction on the load, eq. (5)", low=0.0)
    v_stick: float = _p(
        1e-3, "rad/s", "Karnopp stick band on the load speed", low=0.0, low_open=True
    )
    b_lin: float = _p(12.2e-6, "m", "backlash (total gap) at the table", low=0.0)
    K_H: float = _p(
        0.010 / (2 * math.pi),
        "m/rad",
        "spindle constant (table travel per screw radian)",
        low=0.0,
        low_open=True,
    )
    NP121: int = _p(3, "rev", "motor revolutions of the gear", kind="int", low=1)
    NP122: int = _p(2, "rev", "screw revolutions for NP121 motor revolutions", kind="int", low=1)
    NP123: float = _p(0.02, "m", "feed for NP121 motor revolutions", low=0.0, low_open=True)
    tau_i: float = _p(0.2e-3, "s", "time constant of the closed current loop (0 = ideal)", low=0.0)
    I_max: float = _p(20.0, "A", "current limit of the drive", low=0.0, low_open=True)

    def _check(self) -> None:
        r_gear = self.K_H * self.NP122 / self.NP121
        r_feed = self.NP123 / (2 * math.pi * self.NP121)
        if abs(r_gear - r_feed) > 1e-6 * r_gear:
            feed = 2 * math.pi * self.K_H * self.NP122
            raise ValueError(
                f"axis.NP123 must equal 2*pi*K_H*NP122 = {feed:.6g} m "
                f"(the feed of NP121 motor revolutions), got {self.NP123!r}"
            )

    # --- derived quantities (model page §1) -------------------------------------------
    @property
    def r_t(self) -> float:
        """Table travel per motor radian (m/rad): K_H * NP122 / NP121."""
        return self.K_H * self.NP122 / self.NP121

    @property
    def omega_01(self) -> float:
        """Anti-resonance of the motor-speed response, eq. (1) (rad/s)."""
        return 2 * math.pi * self.f_01

    @property
    def K_S(self) -> float:
        """Shaft torsional stiffness K = omega_01^2 J_L (N m/rad)."""
        return self.omega_01**2 * self.J_L

    @property
    def B_S(self) -> float:
        """Shaft torsional damping B = 2 D_1 omega_01 J_L (N m s/rad)."""
        return 2 * self.D_1 * self.omega_01 * self.J_L

    @property
    def omega_02(self) -> float:
        """Resonance of the motor-speed response, eq. (1): omega_01 sqrt(1 + J_L/J_M) (rad/s)."""
        return self.omega_01 * math.sqrt(1 + self.J_L / self.J_M)

    @property
    def D_2(self) -> float:
        """Damping of the resonance, eq. (2): D_1 sqrt(1 + J_L/J_M)."""
        return self.D_1 * math.sqrt(1 + self.J_L / self.J_M)

    @property
    def b(self) -> float:
        """Backlash (total gap) at the motor shaft (rad): b_lin / r_t."""
        return self.b_lin / self.r_t

    @property
    def J_total(self) -> float:
        """Total inertia J_M + J_L (kg m^2)."""
        return self.J_M + self.J_L

    @property
    def NP1(self) -> float:
        """Reduced load inertia J_L/J_M in percent (Table I: 144.61 %)."""
        return 100.0 * self.J_L / self.J_M


@dataclass(frozen=True, kw_only=True)
class SensingParameters(_Validated):
    """Position and speed measurement (model page §3)."""

    section: ClassVar[str] = "sensing"

    feedback: str = _p(
        "load",
        "-",
        "position feedback: 'load' (linear scale) or 'motor' (encoder)",
        kind="choice",
        choices=("load", "motor"),
    )
    q_x: float = _p(10e-9, "m", "linear-scale quantization step (0 = none)", low=0.0)
    sigma_x: float = _p(0.05e-6, "m", "standard deviation of the position noise", low=0.0)
    encoder_counts: int = _p(
        2**20, "counts/rev", "motor encoder resolution (0 = ideal)", kind="int", low=0
    )
    seed: int = _p(
        0, "-", "seed of the measurement noise (common random numbers)", kind="int", low=0
    )


@dataclass(frozen=True, kw_only=True)
class ControlSettings(_Validated):
    """Machine settings of the CNC and the drive that are not tuned (model page §4)."""

    section: ClassVar[str] = "control"

    T_s1: float = _p(250e-6, "s", "position-loop sampling time", low=0.0, low_open=True)
    T_s2: float = _p(62.5e-6, "s", "velocity-loop sampling time", low=0.0, low_open=True)
    k_ff: float = _p(
        1.0, "-", "velocity feed-forward fraction (Fagor FFGAIN/100)", low=0.0, high=2.0
    )
    omega_max: float = _p(314.0, "rad/s", "limit of the velocity command", low=0.0, low_open=True)
    e_max: float = _p(
        5e-3, "m", "following-error limit (the run aborts beyond it)", low=0.0, low_open=True
    )
    friction_ff: bool = _p(True, "-", "drive's Coulomb friction feed-forward on/off", kind="bool")
    F_C_nom: float | None = _p(
        None,
        "N m",
        "drive's friction estimate for the feed-forward (unset = the axis's F_C)",
        kind="optional_real",
        low=0.0,
    )

    def _check(self) -> None:
        ratio = self.T_s1 / self.T_s2
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control.T_s1 must be a whole multiple of control.T_s2 = {self.T_s2!r}, "
                f"got {self.T_s1!r} (ratio {ratio:.6g})"
            )

    @property
    def rate(self) -> int:
        """Velocity samples per position sample, T_s1 / T_s2."""
        return int(round(self.T_s1 / self.T_s2))


@dataclass(frozen=True, kw_only=True)
class SimulationSettings(_Validated):
    """Numerical settings of the simulation (model page §2, integration)."""

    section: ClassVar[str] = "simulation"

    n_sub: int = _p(
        1,
        "-",
        "physics sub-steps per velocity-loop sample, h = T_s2/n_sub; "
        "the default is the smallest that is within 1 % of 4*n_sub",
        kind="int",
        low=1,
        high=1024,
    )


GAIN_NAMES: tuple[str, ...] = ("Kp_pos", "Kp_vel", "Ki_vel", "PP2", "PP3", "f_H")
GAIN_UNITS: tuple[str, ...] = (
    "1/s",
    "A/(rad/s)",
    "A/(rad/s) per velocity sample",
    "rad/s",
    "s",
    "rad/s",
)


@dataclass(frozen=True, kw_only=True)
class Gains(_Validated):
    """The tuned vector K of eq. (7): [Kp_pos, Kp_vel, Ki_vel, PP2, PP3, f_H]."""

    section: ClassVar[str] = "gains"

    Kp_pos: float = _p(
        66.67, "1/s", "position-loop proportional gain (16.667 1/s = 1 (m/min)/mm)", low=0.0
    )
    Kp_vel: float = _p(0.29, "A/(rad/s)", "velocity-loop proportional gain", low=0.0)
    Ki_vel: float = _p(
        0.008,
        "A/(rad/s) per sample",
        "velocity-loop integral gain per velocity sample (Tn = Kp_vel T_s2 / Ki_vel)",
        low=0.0,
    )
    PP2: float = _p(0.718, "rad/s", "reversal-peak amplitude, eq. (6)", low=0.0)
    PP3: float = _p(0.008, "s", "reversal-peak time constant, eq. (6) (0 = off)", low=0.0)
    f_H: float = _p(0.1288, "rad/s", "hysteresis of the direction detector", low=0.0)

    def to_array(self) -> np.ndarray:
        """The vector K in the order of eq. (7), as float64."""
        return np.array([getattr(self, n) for n in GAIN_NAMES], dtype=np.float64)

    @classmethod
    def from_array(cls, values: Any) -> Gains:
        arr = np.asarray(values, dtype=float).ravel()
        if arr.shape != (6,):
            raise ValueError(f"a gain vector needs 6 values {list(GAIN_NAMES)}, got {arr.size}")
        return cls(**{n: float(x) for n, x in zip(GAIN_NAMES, arr, strict=True)})

    @classmethod
    def preset(cls, name: str) -> Gains:
        """A named gain vector: 'paper-ft' or 'paper-gwo' (the paper's Section V)."""
        if name not in GAIN_PRESETS:
            allowed = ", ".join(sorted(GAIN_PRESETS))
            raise ValueError(f"unknown gain preset {name!r}; allowed: {allowed}")
        return cls.from_array(GAIN_PRESETS[name])

    @classmethod
    def parse(cls, text: str) -> Gains:
        """A preset name or six comma-separated numbers in the order of K."""
        text = text.strip()
        if text in GAIN_PRESETS:
            return cls.preset(text)
        parts = [s for s in text.split(",")]
        if len(parts) != 6:
            allowed = ", ".join(sorted(GAIN_PRESETS))
            raise ValueError(
                f"gains must be a preset ({allowed}) or six comma-separated numbers "
                f"{','.join(GAIN_NAMES)}, got {text!r}"
            )
        try:
            values = [float(s) for s in parts]
        except ValueError:
            raise ValueError(f"gains must be six numbers, got {text!r}") from None
        return cls.from_array(values)


# The paper's vectors (Section V), in the order of eq. (7).
GAIN_PRESETS: dict[str, tuple[float, ...]] = {
    "paper-ft": (66.67, 0.29, 0.008, 0.718, 0.008, 0.1288),
    "paper-gwo": (75.00, 0.2632, 0.0012, 0.4368, 0.04393, 0.00231),
}
