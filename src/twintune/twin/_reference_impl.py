"""A slow, readable implementation of the twin in plain Python, for tests and benchmarks.

It models the same equations as the compiled kernels (``_kernels.py``) but is written the
way the model page reads: a plant object, a drive object and a CNC object, each stepping
itself. Tests check the kernels against it; ``benchmarks/bench_twin.py`` times it as the
plain-Python baseline. Nothing else should use it: it is over a hundred times slower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._config import TwinConfig
from ._parameters import Gains


def _round_to(x: float, q: float) -> float:
    """The nearest multiple of the step q (the sensor's resolution); q = 0: no rounding."""
    return math.floor(x * (1.0 / q) + 0.5) * q if q > 0 else x


@dataclass
class Plant:
    """Two-mass mechanics with backlash and Karnopp friction, and the current lag."""

    cfg: TwinConfig
    theta_M: float = 0.0
    omega_M: float = 0.0
    theta_L: float = 0.0
    omega_L: float = 0.0
    current: float = 0.0

    def shaft_torque(self) -> float:
        a = self.cfg.axis
        delta = self.theta_M - self.theta_L
        half = a.b / 2
        if half <= 0:
            return a.K_S * delta + a.B_S * (self.omega_M - self.omega_L)
        if abs(delta) <= half:
            return 0.0  # inside the gap: no contact
        d = delta - math.copysign(half, delta)
        torque = a.K_S * d + a.B_S * (self.omega_M - self.omega_L)
        # the contact pushes, it never pulls
        return torque if torque * d > 0 else 0.0

    def step(self, current_command: float, h: float) -> None:
        a = self.cfg.axis
        if a.tau_i > 0:
            decay = math.exp(-h / a.tau_i)
            mean_current = current_command + (self.current - current_command) * (a.tau_i / h) * (
                1 - decay
            )
            self.current = current_command + (self.current - current_command) * decay
        else:
            mean_current = self.current = current_command
        ts = self.shaft_torque()
        new_omega_M = self.omega_M + h * (a.K_t * mean_current - ts) / a.J_M
        sticking_band = abs(self.omega_L) < a.v_stick
        if a.F_C > 0 and sticking_band:
            if abs(ts) <= a.F_C:
                new_omega_L = 0.0
            else:
                new_omega_L = self.omega_L + h * (ts - math.copysign(a.F_C, ts)) / a.J_L
        else:
            friction = a.F_V * self.omega_L + (
                math.copysign(a.F_C, self.omega_L) if self.omega_L != 0 else 0.0
            )
            new_omega_L = self.omega_L + h * (ts - friction) / a.J_L
            if a.F_C > 0 and new_omega_L * self.omega_L < 0:
                new_omega_L = 0.0
        self.omega_M, self.omega_L = new_omega_M, new_omega_L
        self.theta_M += h * new_omega_M
        self.theta_L += h * new_omega_L


@dataclass
class Drive:
    """The velocity PI with anti-windup and friction feed-forward, every T_s2."""

    cfg: TwinConfig
    Kp_vel: float
    Ki_vel: float
    integral: float = 0.0
    last_angle: float = 0.0

    def encoder(self, theta: float) -> float:
        counts = self.cfg.sensing.encoder_counts
        return _round_to(theta, 2 * math.pi / counts if counts else 0.0)

    def current_command(self, omega_cmd: float, theta_M: float, direction: int) -> float:
        c = self.cfg
        angle = self.encoder(theta_M)
        omega_meas = (angle - self.last_angle) / c.control.T_s2
        self.last_angle = angle
        err = omega_cmd - omega_meas
        limit = c.axis.I_max
        self.integral = min(limit, max(-limit, self.integral + self.Ki_vel * err))
        i_cmd = self.Kp_vel * err + self.integral + direction * c.F_C_nom / c.axis.K_t
        return min(limit, max(-limit, i_cmd))


@dataclass
class CNC:
    """Position loop with feed-forward, direction detector and reversal peak, every T_s1."""

    cfg: TwinConfig
    gains: Gains
    direction: int = 0
    time_since_reversal: float = math.inf

    def velocity_command(self, x_ref: float, v_ref: float, x_meas: float) -> float:
        c, g = self.cfg, self.gains
        r_t = c.axis.r_t
        w_ref = v_ref / r_t
        if w_ref > g.f_H and self.direction != 1:
            self.direction, self.time_since_reversal = 1, 0.0
        elif w_ref < -g.f_H and self.direction != -1:
            self.direction, self.time_since_reversal = -1, 0.0
        peak = 0.0
        if g.PP3 > 0 and self.direction != 0:
            peak = self.direction * g.PP2 * math.exp(-self.time_since_reversal / g.PP3)
        self.time_since_reversal += c.control.T_s1
        w = (g.Kp_pos * (x_ref - x_meas) + c.control.k_ff * v_ref) / r_t + peak
        return min(c.control.omega_max, max(-c.control.omega_max, w))


def simulate(
    cfg: TwinConfig, gains: Gains, x_ref: np.ndarray, v_ref: np.ndarray, noise: np.ndarray
) -> dict[str, float]:
    """Run the cascade and return the indices of model page §5 (plain Python)."""
    ctl, sen = cfg.control, cfg.sensing
    plant = Plant(cfg, theta_M=x_ref[0] / cfg.axis.r_t, theta_L=x_ref[0] / cfg.axis.r_t)
    drive = Drive(cfg, gains.Kp_vel, gains.Ki_vel)
    drive.last_angle = drive.encoder(plant.theta_M)
    cnc = CNC(cfg, gains)
    h = ctl.T_s2 / cfg.simulation.n_sub
    errors, currents = [], []
    aborted = False
    for k in range(len(x_ref)):
        theta = plant.theta_M if sen.feedback == "motor" else plant.theta_L
        x_meas = _round_to(cfg.axis.r_t * theta + sen.sigma_x * noise[k], sen.q_x)
        e = x_ref[k] - x_meas
        if not abs(e) <= ctl.e_max:
            aborted = True
            break
        errors.append(e)
        w_cmd = cnc.velocity_command(x_ref[k], v_ref[k], x_meas)
        for _ in range(ctl.rate):
            i_cmd = drive.current_command(w_cmd, plant.theta_M, cnc.direction)
            currents.append(i_cmd)
            for _ in range(cfg.simulation.n_sub):
                plant.step(i_cmd, h)
    e = np.array(errors)
    t = np.arange(e.size) * ctl.T_s1
    return {
        "max_error": float(np.max(np.abs(e))) if e.size else 0.0,
        "itae": float(np.sum(t * np.abs(e)) * ctl.T_s1),
        "ise": float(np.sum(e * e) * ctl.T_s1),
        "iau": float(np.sum(np.abs(currents)) * ctl.T_s2),
        "aborted": aborted,
        "n_done": int(e.size),
    }
