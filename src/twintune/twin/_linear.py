"""The twin's linearisation: frequency responses of its loops, and their stability margins.

Without backlash and friction (the gap closed, the load sliding), the axis is linear:

    P(s)   = K_t / (J_M s) (s^2 + 2 D1 w01 s + w01^2) / (s^2 + 2 D2 w02 s + w02^2)   eq. (3)
             / (1 + s tau_i) exp(-s T_s2 / 2)    current lag, and the half sample by which
                                                  the held current command and the speed by
                                                  backward difference lag the sample instant
                                                  (measured: tests/twin/test_linear.py)
    H4(s)  = (2 D1 w01 s + w01^2) / (s^2 + 2 D1 w01 s + w01^2)                    eq. (4)
    C(z)   = Kp_vel + Ki_vel / (1 - z^-1),  z = exp(s T_s2)        the drive's discrete PI

    velocity loop    L_v = C P
    position loop    L_p = Kp_pos T_v / s exp(-s T_s1 / 2) [H4 with the linear scale]
                     with T_v = L_v / (1 + L_v)

``margins`` computes phase and gain margins of many loops at once (vectorised over
candidates), so that the tuning objective can hold every candidate to a minimum robustness.
"""

from __future__ import annotations

import numpy as np

from ._config import TwinConfig

__all__ = ["pi_response", "loop_responses", "margins", "MARGIN_FREQUENCIES"]

# Log-spaced grid from 0.5 Hz to just below the velocity loop's Nyquist frequency.
MARGIN_FREQUENCIES = np.logspace(np.log10(0.5), np.log10(7900.0), 1200)


def pi_response(
    Kp: float | np.ndarray, Ki: float | np.ndarray, f: np.ndarray, T_s2: float
) -> np.ndarray:
    """The drive's discrete PI, C(z) = Kp + Ki / (1 - z^-1), at z = exp(j 2 pi f T_s2)."""
    z = np.exp(2j * np.pi * np.asarray(f) * T_s2)
    Kp = np.asarray(Kp, dtype=float)[..., None]  # scalars give (len(f),), arrays (n, len(f))
    Ki = np.asarray(Ki, dtype=float)[..., None]
    return Kp + Ki / (1.0 - 1.0 / z)


def loop_responses(
    config: TwinConfig, K: np.ndarray, f: np.ndarray = MARGIN_FREQUENCIES
) -> tuple[np.ndarray, np.ndarray]:
    """Open velocity and position loops, (n, len(f)) each, for the gain vectors K (n, 6)."""
    a, c = config.axis, config.control
    K = np.atleast_2d(np.asarray(K, dtype=float))
    s = 2j * np.pi * np.asarray(f)
    w1, w2 = a.omega_01, a.omega_02
    plant = (
        a.K_t
        / (a.J_M * s)
        * (s**2 + 2 * a.D_1 * w1 * s + w1**2)
        / (s**2 + 2 * a.D_2 * w2 * s + w2**2)
        / (1 + s * a.tau_i)
        * np.exp(-s * c.T_s2 / 2)
    )
    Lv = pi_response(K[:, 1], K[:, 2], f, c.T_s2) * plant[None, :]
    Tv = Lv / (1.0 + Lv)
    Lp = K[:, 0:1] * Tv / s[None, :] * np.exp(-s * c.T_s1 / 2)[None, :]
    if config.sensing.feedback == "load":
        Lp = Lp * ((2 * a.D_1 * w1 * s + w1**2) / (s**2 + 2 * a.D_1 * w1 * s + w1**2))[None, :]
    return Lv, Lp


def margins(L: np.ndarray, f: np.ndarray = MARGIN_FREQUENCIES) -> tuple[np.ndarray, np.ndarray]:
    """Phase margin (deg) and gain margin (dB) of each row of L, the worst over all crossings.

    A loop that never crosses 0 dB has an infinite phase margin; one whose phase never crosses
    -180 deg (mod 360) has an infinite gain margin. Values between grid points are
    interpolated linearly in log-frequency.
    """
    L = np.atleast_2d(L)
    mag = np.log(np.maximum(np.abs(L), 1e-300))  # 0 at the gain crossover; finite for L = 0
    phase = np.unwrap(np.angle(L), axis=1)
    n = L.shape[0]
    pm = np.full(n, np.inf)
    gm = np.full(n, np.inf)
    # gain crossings: mag changes sign between neighbours
    i, j = np.nonzero(np.sign(mag[:, :-1]) != np.sign(mag[:, 1:]))
    if i.size:
        w = mag[i, j] / (mag[i, j] - mag[i, j + 1])
        ph = phase[i, j] + w * (phase[i, j + 1] - phase[i, j])
        pm_cross = np.degrees(ph) % 360.0 - 180.0  # python-control's convention
        np.minimum.at(pm, i, pm_cross)
    # phase crossings of -180 deg + k 360 deg
    shifted = (phase + np.pi) / (2 * np.pi)  # integer at a -180 crossing
    k0, k1 = np.floor(shifted[:, :-1]), np.floor(shifted[:, 1:])
    i, j = np.nonzero(k0 != k1)
    if i.size:
        target = np.maximum(k0[i, j], k1[i, j])
        w = (target - shifted[i, j]) / (shifted[i, j + 1] - shifted[i, j])
        m = mag[i, j] + w * (mag[i, j + 1] - mag[i, j])
        np.minimum.at(gm, i, -20.0 / np.log(10.0) * m)
    return pm, gm
