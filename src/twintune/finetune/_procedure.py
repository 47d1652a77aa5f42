"""The Fine Tune procedure: the five steps in order, each logged with what it measured and
what it decided, on a ``Machine`` (for the twin: ``TwinMachine``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from .. import _validate as val
from ..twin import Gains, Twin
from ..units import kp_pos_to_cnc
from ._frf import FrequencyResponse, Identification, identify, measure_frf
from ._hysteresis import check_hysteresis
from ._machine import Machine, TwinMachine
from ._position import PositionDesign, design_position_gain
from ._reversal import ReversalDesign, reversal_reference, tune_reversal
from ._velocity import VelocityDesign, design_velocity_pi

__all__ = ["FineTuneSettings", "FineTuneResult", "StepLog", "fine_tune"]


@dataclass(frozen=True, kw_only=True)
class FineTuneSettings:
    """How the technician runs the procedure (SI units).

    Attributes
    ----------
    Kp_vel_start, Ki_vel_start : float
        Cautious velocity gains that hold the speed offset during the Bode test.
    speed_offset : float
        Motor speed held during the Bode test (rad/s); the test never crosses zero.
    prbs_amplitude : float
        Injected current (A).
    prbs_order, prbs_periods : int
        PRBS of 2**order - 1 samples at T_s2, averaged over this many periods.
    velocity_phase_margin : float
        Minimum phase margin of the velocity loop (degrees).
    anti_resonance_fraction : float
        The velocity crossover stays below this fraction of the anti-resonance.
    position_phase_margin : float
        Phase margin of the position loop for no overshoot (degrees).
    """

    Kp_vel_start: float = 0.1
    Ki_vel_start: float = 0.0005
    speed_offset: float = 30.0
    prbs_amplitude: float = 0.4
    prbs_order: int = 12
    prbs_periods: int = 16
    velocity_phase_margin: float = 45.0
    anti_resonance_fraction: float = 0.5
    position_phase_margin: float = 76.0

    def __post_init__(self) -> None:
        val.real("Kp_vel_start", self.Kp_vel_start, low=0.0, low_open=True)
        val.real("Ki_vel_start", self.Ki_vel_start, low=0.0)
        val.real("speed_offset", self.speed_offset, low=0.0, low_open=True)
        val.real("prbs_amplitude", self.prbs_amplitude, low=0.0, low_open=True)
        val.integer("prbs_order", self.prbs_order, low=6, high=18)
        val.integer("prbs_periods", self.prbs_periods, low=2)
        val.real("velocity_phase_margin", self.velocity_phase_margin, low=0.0, high=89.0)
        val.real(
            "anti_resonance_fraction",
            self.anti_resonance_fraction,
            low=0.0,
            low_open=True,
            high=1.0,
        )
        val.real("position_phase_margin", self.position_phase_margin, low=0.0, high=89.0)


@dataclass
class StepLog:
    """One step of the procedure: what it measured, what it decided, what it cost."""

    name: str
    measured: dict[str, Any]
    decided: dict[str, Any]
    experiments: int


@dataclass
class FineTuneResult:
    gains: Gains
    steps: list[StepLog]
    frf: FrequencyResponse
    identification: Identification
    velocity: VelocityDesign
    position: PositionDesign
    reversal: ReversalDesign
    experiments: int
    wall_time: float
    seed: int
    settings: FineTuneSettings = field(default_factory=FineTuneSettings)

    def to_dict(self) -> dict[str, Any]:
        return {
            "gains": {
                k: getattr(self.gains, k)
                for k in ("Kp_pos", "Kp_vel", "Ki_vel", "PP2", "PP3", "f_H")
            },
            "experiments": self.experiments,
            "wall_time_s": self.wall_time,
            "seed": self.seed,
            "margins": {
                "velocity_phase_margin_deg": self.velocity.phase_margin,
                "velocity_gain_margin_db": self.velocity.gain_margin_db,
                "velocity_crossover_hz": self.velocity.measured_crossover_hz,
                "velocity_bandwidth_hz": self.velocity.bandwidth_hz,
                "position_phase_margin_deg": self.position.phase_margin,
            },
            "identified": {
                "J_total": self.identification.J_total,
                "f_anti_hz": self.identification.f_anti,
                "f_res_hz": self.identification.f_res,
                "J_L_over_J_M": self.identification.J_ratio,
                "T_current_s": self.identification.T_current,
                "lost_motion_m": self.reversal.lost_motion,
            },
            "steps": [
                {
                    "name": s.name,
                    "measured": s.measured,
                    "decided": s.decided,
                    "experiments": s.experiments,
                }
                for s in self.steps
            ],
        }


def fine_tune(
    machine: Machine | Twin, settings: FineTuneSettings | None = None, *, seed: int = 0
) -> FineTuneResult:
    """Run Fine Tune on a machine (a ``Twin`` is wrapped in a ``TwinMachine`` first).

    Deterministic for a given seed; the number of experiments is bounded (one Bode test, at
    most 4 step tests and 14 reversal runs) and reported.
    """
    s = settings or FineTuneSettings()
    if isinstance(machine, Twin):
        machine = TwinMachine(machine, seed=seed)
    d = machine.data
    t0 = time.perf_counter()
    steps: list[StepLog] = []
    n0 = machine.experiments

    def log(name: str, measured: dict, decided: dict) -> None:
        nonlocal n0
        steps.append(StepLog(name, measured, decided, machine.experiments - n0))
        n0 = machine.experiments

    frf = measure_frf(
        machine,
        Kp_vel=s.Kp_vel_start,
        Ki_vel=s.Ki_vel_start,
        speed_offset=s.speed_offset,
        amplitude=s.prbs_amplitude,
        order=s.prbs_order,
        periods=s.prbs_periods,
    )
    ident = identify(frf, d.K_t)
    log(
        "1 velocity-loop frequency response (PRBS around a speed offset)",
        {
            "lowest speed during the test (rad/s)": frf.min_speed,
            "total inertia (kg m^2)": ident.J_total,
            "anti-resonance (Hz)": ident.f_anti,
            "resonance (Hz)": ident.f_res,
            "J_L/J_M": ident.J_ratio,
            "current-loop time constant (s)": ident.T_current,
            "fit error (rms, log)": ident.fit_rms,
        },
        {},
    )

    vel = design_velocity_pi(
        frf,
        ident,
        K_t=d.K_t,
        T_s2=d.T_s2,
        phase_margin=s.velocity_phase_margin,
        anti_resonance_fraction=s.anti_resonance_fraction,
    )
    log(
        "2 velocity PI (symmetrical optimum, crossover below half the anti-resonance)",
        {
            "phase margin (deg)": vel.phase_margin,
            "gain margin (dB)": vel.gain_margin_db,
            "crossover (Hz)": vel.measured_crossover_hz,
            "closed-loop bandwidth (Hz)": vel.bandwidth_hz,
        },
        {
            "Kp_vel (A/(rad/s))": vel.Kp_vel,
            "Tn (s)": vel.Tn,
            "Ki_vel (per sample)": vel.Ki_vel,
            "crossover capped by the anti-resonance": vel.capped_by_anti_resonance,
        },
    )

    pos = design_position_gain(
        machine, frf, vel.Kp_vel, vel.Ki_vel, phase_margin=s.position_phase_margin
    )
    log(
        "3 position gain (well damped, rounded down to 0.5 (m/min)/mm)",
        {
            "gain for the margin (1/s)": pos.limit_from_margin,
            "step overshoot (m)": pos.overshoot,
            "position phase margin (deg)": pos.phase_margin,
        },
        {"Kp_pos (1/s)": pos.Kp_pos, "Kp_pos ((m/min)/mm)": kp_pos_to_cnc(pos.Kp_pos)},
    )

    rev = tune_reversal(machine, pos.Kp_pos, vel.Kp_vel, vel.Ki_vel, d.f_H)
    log(
        "4 reversal compensation (lost motion, then watching the peaks)",
        {
            "lost motion (m)": rev.lost_motion,
            "reversal peak without (m)": rev.peak_without,
            "reversal peak with (m)": rev.peak_with,
            "trials": len(rev.trials),
        },
        {"PP2 (rad/s)": rev.PP2, "PP3 (s)": rev.PP3},
    )

    hyst = check_hysteresis(reversal_reference(d.T_s1).v, d.r_t, d.f_H, d.T_s1)
    log(
        "5 hysteresis f_H (kept unless the reversal test chatters)",
        {
            "direction switches per reversal (max)": hyst.max_switches_per_reversal,
            "chattering": hyst.chattering,
        },
        {"f_H (rad/s)": hyst.f_H},
    )

    gains = Gains(
        Kp_pos=pos.Kp_pos,
        Kp_vel=vel.Kp_vel,
        Ki_vel=vel.Ki_vel,
        PP2=rev.PP2,
        PP3=rev.PP3,
        f_H=hyst.f_H,
    )
    return FineTuneResult(
        gains=gains,
        steps=steps,
        frf=frf,
        identification=ident,
        velocity=vel,
        position=pos,
        reversal=rev,
        experiments=machine.experiments,
        wall_time=time.perf_counter() - t0,
        seed=seed,
        settings=s,
    )
