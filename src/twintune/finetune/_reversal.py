"""Step 4: reversal-peak compensation (PP2, PP3), measured and refined on the machine.

1. A circular test's axis projection (R = 5 mm at 1 m/min, two periods, from standstill) is
   recorded with the CNC's oscilloscope, without compensation. Its reversals are smooth, so
   the following-error spikes there are the lost motion, not the acceleration. The lost motion
   is the jump of (motor-encoder position - scale position) between motion in one direction
   and in the other: backlash plus the shaft's wind-up by friction.
2. Start values: PP3 a few position cycles, and PP2 such that the extra motor travel of the
   peak, integral of PP2 exp(-t/PP3) dt = PP2 PP3, covers the lost motion:
   PP2 = lost_motion / (r_t PP3).
3. Refinement "watching the peaks": a short coordinate search on the highest following-error
   peak of the test (the reversal spikes, and the start from standstill, where too strong a
   peak overshoots), first on PP2, then on PP3 keeping PP2 PP3 (the compensated travel)
   constant, then both once more in finer steps. Every trial is one run of the test on the
   machine; the number of trials is fixed in advance (22).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..references import M_PER_MIN, Reference, circle
from ..twin import Gains
from ._machine import Machine, ReferenceRun

__all__ = ["ReversalDesign", "tune_reversal", "lost_motion", "reversal_peak"]

PP2_FACTORS = (0.25, 0.5, 0.75, 1.25, 1.5)
PP3_FACTORS = (2.0, 4.0, 8.0, 16.0, 32.0)  # at constant PP2 * PP3
PP2_FINE = (0.7, 0.85, 1.15, 1.3)
PP3_FINE = (0.6, 0.8, 1.25, 1.6)  # at constant PP2 * PP3


@dataclass
class ReversalDesign:
    PP2: float
    PP3: float
    lost_motion: float  # m
    peak_without: float  # m, reversal error peak without compensation
    peak_with: float  # m, with the final PP2, PP3
    trials: list[tuple[float, float, float]] = field(default_factory=list)  # PP2, PP3, peak


def reversal_reference(T_s1: float) -> Reference:
    """The circular test's projection: R = 5 mm at 1 m/min, two periods, three reversals."""
    return circle(radius=5e-3, feed=1.0 * M_PER_MIN, periods=2, rest=0.2, T_s1=T_s1)


def reversal_peak(run: ReferenceRun) -> float:
    """The highest |following error| of the test (m): what the technician watches."""
    return float("inf") if run.aborted else float(np.max(np.abs(run.error)))


def lost_motion(run: ReferenceRun) -> float:
    """Median jump of (motor-encoder - scale) position between the two directions (m)."""
    d = run.x_motor - run.x_scale
    moving = np.abs(run.v_ref) > 0.9 * np.max(np.abs(run.v_ref))  # steady, at feed
    sign = np.sign(run.v_ref)
    # consecutive stretches of steady motion in one direction
    edges = np.flatnonzero(np.diff(moving.astype(int)) != 0) + 1
    stretches = [
        (a, b) for a, b in zip(np.r_[0, edges], np.r_[edges, d.size], strict=True) if moving[a]
    ]
    levels = [(sign[a], float(np.mean(d[a + (b - a) // 2 : b]))) for a, b in stretches]
    jumps = [
        abs(l1 - l0) for (s0, l0), (s1, l1) in zip(levels, levels[1:], strict=False) if s0 != s1
    ]
    if not jumps:
        raise RuntimeError("the reversal test shows no reversal at feed")
    return float(np.median(jumps))


def tune_reversal(
    machine: Machine,
    Kp_pos: float,
    Kp_vel: float,
    Ki_vel: float,
    f_H: float,
    *,
    start_cycles: int = 4,
) -> ReversalDesign:
    d = machine.data
    ref = reversal_reference(d.T_s1)

    def trial(pp2: float, pp3: float) -> tuple[float, ReferenceRun]:
        run = machine.run(
            Gains(Kp_pos=Kp_pos, Kp_vel=Kp_vel, Ki_vel=Ki_vel, PP2=pp2, PP3=pp3, f_H=f_H), ref
        )
        return reversal_peak(run), run

    peak0, run0 = trial(0.0, 0.0)
    lm = lost_motion(run0)
    pp3 = start_cycles * d.T_s1
    pp2 = lm / (d.r_t * pp3)
    best = (trial(pp2, pp3)[0], pp2, pp3)
    trials = [(0.0, 0.0, peak0), (pp2, pp3, best[0])]

    def consider(candidates: list[tuple[float, float]]) -> None:
        nonlocal best
        for c2, c3 in candidates:
            peak = trial(c2, c3)[0]
            trials.append((c2, c3, peak))
            if peak < best[0]:
                best = (peak, c2, c3)

    consider([(best[1] * k, best[2]) for k in PP2_FACTORS])
    area = best[1] * best[2]
    consider([(area / (best[2] * k), best[2] * k) for k in PP3_FACTORS])
    consider([(best[1] * k, best[2]) for k in PP2_FINE])
    area = best[1] * best[2]
    consider([(area / (best[2] * k), best[2] * k) for k in PP3_FINE])

    return ReversalDesign(
        PP2=float(best[1]),
        PP3=float(best[2]),
        lost_motion=lm,
        peak_without=peak0,
        peak_with=float(best[0]),
        trials=trials,
    )
