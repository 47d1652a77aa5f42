"""Step 3: the position gain, from the closed velocity loop, checked by a step test.

The position loop's open loop, from the measured plant and the designed PI, is

    L_p(jw) = Kp_pos * T_v(jw) / (jw) * exp(-jw T_s1 / 2),    T_v = L_v / (1 + L_v)

(the CNC samples and holds the velocity command for T_s1). Kp_pos is the largest gain with a
position-loop phase margin of at least ``phase_margin`` (76 degrees: about critical damping,
no overshoot), rounded *down* to the CNC's 0.5 (m/min)/mm steps, as a technician enters it.
A step test on the machine then checks for overshoot; if there is any beyond the
measurement's resolution, the gain goes down one step and the test is repeated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..references import Reference
from ..twin import Gains
from ..twin._linear import pi_response
from ..units import kp_pos_from_cnc, kp_pos_to_cnc
from ._frf import FrequencyResponse, coherent_band
from ._machine import Machine
from ._velocity import loop_margins

__all__ = ["PositionDesign", "design_position_gain", "step_reference", "step_overshoot"]

CNC_STEP = 0.5  # (m/min)/mm


@dataclass(frozen=True)
class PositionDesign:
    Kp_pos: float  # 1/s
    Kp_pos_cnc: float  # (m/min)/mm
    phase_margin: float  # degrees, predicted for the rounded gain
    limit_from_margin: float  # 1/s, before rounding
    overshoot: float  # m, measured on the final step test
    step_tests: int


def step_reference(step: float, T_s1: float, *, rest: float = 0.05, hold: float = 0.4) -> Reference:
    """A position step of ``step`` (m) without feed-forward (zero velocity set-point)."""
    n0, n1 = int(round(rest / T_s1)), int(round(hold / T_s1))
    x = np.concatenate([np.zeros(n0), np.full(n1, step)])
    return Reference(f"step {step * 1e6:g} um", x, np.zeros_like(x), T_s1)


def step_overshoot(x: np.ndarray, target: float) -> float:
    """How far the measured position went past the target (m, >= 0)."""
    return float(max(0.0, np.max(x) - target))


def position_phase_margin(
    kp: float,
    frf: FrequencyResponse,
    Kp_vel: float,
    Ki_vel: float,
    T_s1: float,
    T_s2: float,
    band: np.ndarray,
) -> float:
    f = frf.f[band]
    Lv = pi_response(Kp_vel, Ki_vel, f, T_s2) * frf.G[band]
    Tv = Lv / (1 + Lv)
    s = 2j * np.pi * f
    Lp = kp * Tv / s * np.exp(-s * T_s1 / 2)
    return loop_margins(Lp, f)[0]


def design_position_gain(
    machine: Machine,
    frf: FrequencyResponse,
    Kp_vel: float,
    Ki_vel: float,
    *,
    phase_margin: float = 76.0,
    step: float = 100e-6,
    max_step_tests: int = 4,
    min_coherence: float = 0.8,
    tolerance: float | None = None,
) -> PositionDesign:
    d = machine.data
    band = coherent_band(frf, min_coherence, 2000.0)
    lo, hi = 1.0, 2000.0  # 1/s: bisection on the margin (it falls as the gain grows)
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        pm = position_phase_margin(mid, frf, Kp_vel, Ki_vel, d.T_s1, d.T_s2, band)
        lo, hi = (mid, hi) if pm >= phase_margin else (lo, mid)
    limit = lo
    kv = max(CNC_STEP, math.floor(kp_pos_to_cnc(limit) / CNC_STEP + 1e-9) * CNC_STEP)
    # the scale resolves 10 nm with 50 nm noise: 1 % of the step is what a person would see
    tol = 0.01 * step if tolerance is None else tolerance
    ref = step_reference(step, d.T_s1)
    tests = 0
    while True:
        kp = kp_pos_from_cnc(kv)
        run = machine.run(
            Gains(Kp_pos=kp, Kp_vel=Kp_vel, Ki_vel=Ki_vel, PP2=0.0, PP3=0.0, f_H=d.f_H), ref
        )
        tests += 1
        over = step_overshoot(run.x_scale, step)
        if (over <= tol and not run.aborted) or tests >= max_step_tests or kv <= CNC_STEP:
            break
        kv -= CNC_STEP
    pm = position_phase_margin(kp, frf, Kp_vel, Ki_vel, d.T_s1, d.T_s2, band)
    return PositionDesign(
        Kp_pos=kp,
        Kp_pos_cnc=kv,
        phase_margin=pm,
        limit_from_margin=limit,
        overshoot=over,
        step_tests=tests,
    )
