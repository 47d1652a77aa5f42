"""Step 1: the velocity loop's frequency response, measured as a drive's Bode tool does.

The drive holds a speed offset with cautious gains, so that the axis never crosses zero speed
(the friction stays on one side and the backlash stays closed), and a periodic PRBS current is
added at the current-command injection point. From whole periods of the recording, averaged,

    G(jw) = S_u,w / S_u,i          (plant: current command -> measured speed)
    coherence = |S_u,w|^2 / (S_uu S_ww)

with u the injected current, i the total current command and w the measured speed
(``scipy.signal.csd``/``welch``, boxcar window, one period per segment). Using the injection as
the instrument removes the feedback's bias from the estimate.

The measured response is then fitted (``scipy.optimize.least_squares``, complex log error) by

    G(s) = K_t / (J s) * (w02/w01)^2 (s^2 + 2 D1 w01 s + w01^2) / (s^2 + 2 D2 w02 s + w02^2)
           * exp(-s T_d) / (1 + s T_i)

whose parameters are the total inertia J, the anti-resonance w01 and resonance w02 of eq. (1),
their dampings, the closed current loop's time constant T_i and a delay T_d of sampling and
measurement. Peak-picking on the measured magnitude gives the start values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from ._machine import Machine

__all__ = ["FrequencyResponse", "Identification", "measure_frf", "identify"]


@dataclass(frozen=True)
class FrequencyResponse:
    """Measured plant response G(jw) = speed / current command, with coherence."""

    f: np.ndarray  # Hz
    G: np.ndarray  # complex, (rad/s)/A
    coherence: np.ndarray
    speed_offset: float  # rad/s
    amplitude: float  # A, of the PRBS
    min_speed: float  # lowest measured speed during the test (rad/s)


@dataclass(frozen=True)
class Identification:
    """What the fit of the measured response says about the axis."""

    J_total: float  # kg m^2
    f_anti: float  # Hz, anti-resonance (omega_01 / 2 pi)
    f_res: float  # Hz, resonance (omega_02 / 2 pi)
    D_anti: float
    D_res: float
    T_current: float  # s, time constant of the closed current loop
    T_delay: float  # s, delay of sampling and speed measurement
    J_ratio: float  # J_L / J_M = (f_res / f_anti)^2 - 1
    fit_rms: float  # RMS of the complex log error over the fitted band

    @property
    def T_sigma(self) -> float:
        """Sum of the small time constants (s): what the symmetrical optimum designs for."""
        return self.T_current + self.T_delay

    def model(self, f: np.ndarray, K_t: float) -> np.ndarray:
        p = [
            self.J_total,
            self.f_anti,
            self.f_res,
            self.D_anti,
            self.D_res,
            self.T_current,
            self.T_delay,
        ]
        return _model(np.array(p), np.asarray(f), K_t)


def _model(p: np.ndarray, f: np.ndarray, K_t: float) -> np.ndarray:
    J, fa, fr, Da, Dr, Ti, Td = p
    s = 2j * np.pi * f
    wa, wr = 2 * np.pi * fa, 2 * np.pi * fr
    two_mass = (wr / wa) ** 2 * (s**2 + 2 * Da * wa * s + wa**2) / (s**2 + 2 * Dr * wr * s + wr**2)
    return K_t / (J * s) * two_mass * np.exp(-s * Td) / (1 + s * Ti)


def measure_frf(
    machine: Machine,
    *,
    Kp_vel: float,
    Ki_vel: float,
    speed_offset: float,
    amplitude: float,
    order: int = 12,
    periods: int = 16,
) -> FrequencyResponse:
    """Run the PRBS test on the machine (one experiment) and estimate G and the coherence."""
    d = machine.data
    n_per = 2**order - 1
    prbs = signal.max_len_seq(order)[0] * 2.0 - 1.0
    settle = int(round(1.0 / d.T_s2))  # 1 s: ramp to the offset, then hold
    ramp = settle // 2
    w_cmd = np.full(settle + (periods + 1) * n_per, float(speed_offset))
    w_cmd[:ramp] = np.linspace(0.0, speed_offset, ramp)
    u = np.zeros_like(w_cmd)
    u[settle:] = amplitude * np.tile(prbs, periods + 1)
    rec = machine.velocity_test(w_cmd, Kp_vel, Ki_vel, u)
    if not rec.completed:
        raise RuntimeError("the velocity-loop test diverged; lower the initial velocity gains")
    start = settle + n_per  # the first period lets the loop reach its periodic steady state
    uu, ii, ww = rec.i_inject[start:], rec.i_cmd[start:], rec.w_meas[start:]
    fs = 1.0 / d.T_s2
    kw = {"fs": fs, "window": "boxcar", "nperseg": n_per, "noverlap": 0, "detrend": False}
    f, S_ui = signal.csd(uu, ii, **kw)
    _, S_uw = signal.csd(uu, ww, **kw)
    _, S_uu = signal.welch(uu, **kw)
    _, S_ww = signal.welch(ww, **kw)
    keep = f > 0
    G = S_uw[keep] / S_ui[keep]
    coh = np.abs(S_uw[keep]) ** 2 / (S_uu[keep] * S_ww[keep])
    return FrequencyResponse(
        f=f[keep],
        G=G,
        coherence=np.clip(coh, 0.0, 1.0),
        speed_offset=float(speed_offset),
        amplitude=float(amplitude),
        min_speed=float(np.min(ww)),
    )


def coherent_band(
    frf: FrequencyResponse, min_coherence: float = 0.8, f_max: float = np.inf
) -> np.ndarray:
    """Mask of the lines from the lowest up to the first whose coherence falls below the
    threshold (and at most ``f_max``): the band in which the measurement can be trusted."""
    low = np.flatnonzero(frf.coherence < min_coherence)
    top = int(low[0]) if low.size else frf.f.size
    return (np.arange(frf.f.size) < top) & (frf.f <= f_max)


def identify(
    frf: FrequencyResponse, K_t: float, *, f_max: float = 1000.0, min_coherence: float = 0.8
) -> Identification:
    """Fit the two-mass model to the measured response."""
    band = coherent_band(frf, min_coherence, f_max)

    if band.sum() < 20:
        raise RuntimeError(
            f"only {int(band.sum())} frequency lines below {f_max:g} Hz have coherence >= "
            f"{min_coherence}; raise the PRBS amplitude or the number of periods"
        )
    f, G = frf.f[band], frf.G[band]
    # start values: rigid-body inertia from the lowest lines; notch and peak of |G| w / rigid
    low = f < min(20.0, f[0] * 6)
    J0 = float(np.median(K_t / (2 * np.pi * f[low] * np.abs(G[low]))))
    shape = np.abs(G) * 2 * np.pi * f * J0 / K_t
    i_anti = int(np.argmin(shape))
    i_res = i_anti + int(np.argmax(shape[i_anti:]))
    fa0, fr0 = float(f[i_anti]), float(max(f[i_res], f[i_anti] * 1.05))
    phase_low = np.unwrap(np.angle(G[low])) + np.pi / 2
    T0 = float(max(0.0, -np.median(phase_low / (2 * np.pi * f[low]))))
    p0 = np.array([J0, fa0, fr0, 0.1, 0.1, T0 / 2, T0 / 2])

    def residual(p: np.ndarray) -> np.ndarray:
        r = np.log(_model(p, f, K_t) / G)
        return np.concatenate([r.real, r.imag])

    lower = [J0 / 10, fa0 / 3, fa0, 1e-3, 1e-3, 0.0, 0.0]
    upper = [J0 * 10, fr0 * 1.5, fr0 * 3, 2.0, 2.0, 5e-3, 5e-3]
    p0 = np.clip(p0, np.array(lower) * 1.0001, np.array(upper) * 0.9999)
    sol = optimize.least_squares(residual, p0, bounds=(lower, upper), x_scale="jac")
    J, fa, fr, Da, Dr, Ti, Td = sol.x
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    return Identification(
        J_total=float(J),
        f_anti=float(fa),
        f_res=float(fr),
        D_anti=float(Da),
        D_res=float(Dr),
        T_current=float(Ti),
        T_delay=float(Td),
        J_ratio=float(max(0.0, (fr / fa) ** 2 - 1.0)),
        fit_rms=rms,
    )
