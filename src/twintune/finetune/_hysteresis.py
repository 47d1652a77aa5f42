"""Step 5: the direction detector's hysteresis f_H.

The machine's present setting is kept unless the reversal test shows chattering: the
direction flag, applied with the CNC's rule to the programmed speed (switch to -1 below -f_H,
to +1 above +f_H), switching more than once at a reversal. Then f_H is raised just above the
speed ripple that caused it (1.5 times the largest excursion of the programmed speed inside
the chattering reversal), so that each reversal switches once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["HysteresisDecision", "check_hysteresis", "direction_switches"]


@dataclass(frozen=True)
class HysteresisDecision:
    f_H: float
    chattering: bool
    max_switches_per_reversal: int


def direction_switches(w_ref: np.ndarray, f_H: float) -> np.ndarray:
    """Indices where the CNC's direction flag switches for the speed set-point ``w_ref``."""
    out = []
    direction = 0
    for i, w in enumerate(w_ref):
        if w > f_H and direction != 1:
            direction = 1
            out.append(i)
        elif w < -f_H and direction != -1:
            direction = -1
            out.append(i)
    return np.array(out, dtype=int)


def check_hysteresis(
    v_ref: np.ndarray, r_t: float, f_H: float, T_s1: float, window: float = 0.05
) -> HysteresisDecision:
    """Keep ``f_H`` unless switches cluster within ``window`` seconds (chattering)."""
    w_ref = np.asarray(v_ref) / r_t
    sw = direction_switches(w_ref, f_H)
    if sw.size < 2:
        return HysteresisDecision(f_H, False, int(sw.size))
    gap = int(window / T_s1)
    clusters, current = [], [sw[0]]
    for i in sw[1:]:
        if i - current[-1] <= gap:
            current.append(i)
        else:
            clusters.append(current)
            current = [i]
    clusters.append(current)
    worst = max(len(c) for c in clusters)
    if worst <= 1:
        return HysteresisDecision(f_H, False, worst)
    ripple = max(np.max(np.abs(w_ref[c[0] : c[-1] + 1])) for c in clusters if len(c) > 1)
    return HysteresisDecision(float(1.5 * ripple), True, worst)
