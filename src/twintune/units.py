"""Conversions between SI units (used everywhere inside twintune) and the CNC's display units.

| quantity | SI | CNC | factor |
|---|---|---|---|
| position-loop gain Kp_pos | 1/s | (m/min)/mm | 1 (m/min)/mm = (1/60 m/s)/(1e-3 m) = 16.667 1/s |
| speed | rad/s | rpm | 1 rpm = 2 pi/60 rad/s |
| velocity P gain Kp_vel | A/(rad/s) | mA/rpm | 1 A/(rad/s) = 1000 mA/(9.549 rpm) = 104.72 mA/rpm |
| velocity integral Ki_vel | A/(rad/s)/sample | Tn (ms) | Tn = Kp_vel T_s2 / Ki_vel |

| reversal peak PP2 | rad/s (motor) | rpm | as speed |
| reversal time PP3 | s | ms | 1000 |
| hysteresis f_H | rad/s (motor) | rpm | as speed |
| length | m | mm, um | 1e3, 1e6 |
| feed | m/s | m/min | 60 |
"""

from __future__ import annotations

import math

__all__ = [
    "KP_POS_PER_M_MIN_MM",
    "kp_pos_to_cnc",
    "kp_pos_from_cnc",
    "rad_s_to_rpm",
    "rpm_to_rad_s",
    "kp_vel_to_ma_per_rpm",
    "kp_vel_from_ma_per_rpm",
    "ki_vel_to_tn",
    "tn_to_ki_vel",
]

KP_POS_PER_M_MIN_MM = (1.0 / 60.0) / 1e-3  # 1 (m/min)/mm in 1/s = 16.667


def kp_pos_to_cnc(kp_pos: float) -> float:
    """Position gain from 1/s to (m/min)/mm."""
    return kp_pos / KP_POS_PER_M_MIN_MM


def kp_pos_from_cnc(kv: float) -> float:
    """Position gain from (m/min)/mm to 1/s."""
    return kv * KP_POS_PER_M_MIN_MM


def rad_s_to_rpm(w: float) -> float:
    return w * 60.0 / (2.0 * math.pi)


def rpm_to_rad_s(n: float) -> float:
    return n * 2.0 * math.pi / 60.0


def kp_vel_to_ma_per_rpm(kp_vel: float) -> float:
    """Velocity P gain from A/(rad/s) to mA/rpm."""
    return kp_vel * 1000.0 * rpm_to_rad_s(1.0)


def kp_vel_from_ma_per_rpm(g: float) -> float:
    return g / (1000.0 * rpm_to_rad_s(1.0))


def ki_vel_to_tn(kp_vel: float, ki_vel: float, T_s2: float) -> float:
    """Integral time Tn = Kp_vel T_s2 / Ki_vel (s); infinite without integral action."""
    return math.inf if ki_vel == 0 else kp_vel * T_s2 / ki_vel


def tn_to_ki_vel(kp_vel: float, tn: float, T_s2: float) -> float:
    """The drive's per-sample integral gain for an integral time Tn (s)."""
    return 0.0 if math.isinf(tn) else kp_vel * T_s2 / tn


def parameter_sheet(gains, T_s2: float = 62.5e-6) -> list[tuple[str, float, str, float, str]]:
    """The gains as a CNC parameter sheet: (name, SI value, SI unit, CNC value, CNC unit)."""
    tn = ki_vel_to_tn(gains.Kp_vel, gains.Ki_vel, T_s2)
    return [
        ("Kp_pos", gains.Kp_pos, "1/s", kp_pos_to_cnc(gains.Kp_pos), "(m/min)/mm"),
        ("Kp_vel", gains.Kp_vel, "A/(rad/s)", kp_vel_to_ma_per_rpm(gains.Kp_vel), "mA/rpm"),
        ("Ki_vel", gains.Ki_vel, "A/(rad/s)/sample", tn * 1e3, "ms (integral time Tn)"),
        ("PP2", gains.PP2, "rad/s", rad_s_to_rpm(gains.PP2), "rpm (reversal peak)"),
        ("PP3", gains.PP3, "s", gains.PP3 * 1e3, "ms (reversal peak time)"),
        ("f_H", gains.f_H, "rad/s", rad_s_to_rpm(gains.f_H), "rpm (hysteresis)"),
    ]


__all__ += ["parameter_sheet"]
