"""Step 2: the velocity PI from the measured response (no new experiment).

Symmetrical optimum (Kessler) on the identified plant K_t/(J s) * 1/(1 + s T_sigma):
the crossover sits a factor ``a`` above the PI's corner and ``a`` below the small time
constants' corner, which gives the phase margin arcsin((a^2 - 1)/(a^2 + 1)); a = 2.414 gives
45 degrees. The crossover is capped below half the first anti-resonance (the two-mass
notch must stay out of the loop's bandwidth):

    w_c = min(1 / (a T_sigma), 0.5 * 2 pi f_anti)
    Tn  = a / w_c                       (= a^2 T_sigma when the cap is not active)
    Kp  such that |C(j w_c) G(j w_c)| = 1 on the fitted response
    Ki  = Kp T_s2 / Tn                  (the drive's per-sample integral gain, model page §4)

The margins are then computed by python-control on the *measured* open loop
L = C(e^{jwT}) G_measured over the coherent band; while the phase margin is below the target
or the gain margin below 6 dB, Kp is lowered by 10 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from ..twin._linear import pi_response
from ._frf import FrequencyResponse, Identification, coherent_band

__all__ = ["VelocityDesign", "design_velocity_pi", "pi_response", "loop_margins"]


@dataclass(frozen=True)
class VelocityDesign:
    Kp_vel: float  # A/(rad/s)
    Ki_vel: float  # A/(rad/s) per velocity sample
    Tn: float  # s
    crossover_hz: float  # designed
    capped_by_anti_resonance: bool
    phase_margin: float  # degrees, on the measured loop
    gain_margin_db: float
    measured_crossover_hz: float
    bandwidth_hz: float  # -3 dB of the closed velocity loop, measured
    reductions: int  # times Kp was lowered to meet the margins


def loop_margins(L: np.ndarray, f: np.ndarray) -> tuple[float, float, float]:
    """(phase margin deg, gain margin dB, crossover Hz) of a measured loop, python-control."""
    gm, pm, _, _, wgc, _ = control.stability_margins(control.frd(L, 2 * np.pi * f))
    gm_db = 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    return float(pm), float(gm_db), float(wgc) / (2 * math.pi)


def closed_loop_bandwidth(L: np.ndarray, f: np.ndarray) -> float:
    """First frequency where |L/(1+L)| falls below 1/sqrt(2) (Hz)."""
    T = np.abs(L / (1 + L))
    below = np.flatnonzero(T < 1 / math.sqrt(2))
    return float(f[below[0]]) if below.size else float(f[-1])


def design_velocity_pi(
    frf: FrequencyResponse,
    ident: Identification,
    *,
    K_t: float,
    T_s2: float,
    phase_margin: float = 45.0,
    anti_resonance_fraction: float = 0.5,
    min_coherence: float = 0.8,
    f_max: float = 2000.0,
) -> VelocityDesign:
    """The PI for the measured axis; see the module docstring."""
    pm_rad = math.radians(phase_margin)
    a = (1 + math.sin(pm_rad)) / math.cos(pm_rad)  # SO: PM = arcsin((a^2-1)/(a^2+1))
    w_so = 1.0 / (a * ident.T_sigma) if ident.T_sigma > 0 else math.inf
    w_cap = anti_resonance_fraction * 2 * math.pi * ident.f_anti
    w_c = min(w_so, w_cap)
    Tn = a / w_c
    f_c = np.array([w_c / (2 * math.pi)])
    G_c = ident.model(f_c, K_t)[0]
    shape = abs(pi_response(1.0, T_s2 / Tn, f_c, T_s2)[0])  # C with Kp = 1
    Kp = 1.0 / (abs(G_c) * shape)
    band = coherent_band(frf, min_coherence, f_max)
    f, G = frf.f[band], frf.G[band]
    reductions = 0
    while True:
        Ki = Kp * T_s2 / Tn
        L = pi_response(Kp, Ki, f, T_s2) * G
        pm, gm_db, f_gc = loop_margins(L, f)
        if (pm >= phase_margin and gm_db >= 6.0) or reductions >= 20:
            break
        Kp *= 0.9
        reductions += 1
    return VelocityDesign(
        Kp_vel=float(Kp),
        Ki_vel=float(Ki),
        Tn=float(Tn),
        crossover_hz=float(f_c[0]),
        capped_by_anti_resonance=w_cap < w_so,
        phase_margin=pm,
        gain_margin_db=gm_db,
        measured_crossover_hz=f_gc,
        bandwidth_hz=closed_loop_bandwidth(L, f),
        reductions=reductions,
    )
