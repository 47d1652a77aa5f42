"""The digital twin: one feed-drive axis with its CNC position loop and drive velocity loop."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import metrics as _metrics
from ..references import Reference
from . import _kernels as k
from ._config import TwinConfig
from ._parameters import GAIN_NAMES, Gains

__all__ = ["Twin", "Traces", "SimulationResult", "VelocityLoopTraces", "as_gain_matrix"]


@dataclass(frozen=True)
class Traces:
    """Signals of one run at the position-loop rate (SI units).

    ``t`` (s), ``x_ref``/``x`` reference and true table position (m), ``v_ref`` (m/s),
    ``error`` the measured following error e_x (m), ``w_M``/``w_L`` motor and load speed and
    ``w_cmd`` the velocity command (rad/s, motor side), ``i_cmd``/``i`` commanded and actual
    current (A), ``x_motor`` the table position the motor encoder reads (r_t theta_M,
    quantized; m). After an abort the arrays stop at the last completed sample.
    """

    t: np.ndarray
    x_ref: np.ndarray
    v_ref: np.ndarray
    x: np.ndarray
    error: np.ndarray
    w_M: np.ndarray
    w_L: np.ndarray
    w_cmd: np.ndarray
    i_cmd: np.ndarray
    i: np.ndarray
    x_motor: np.ndarray


@dataclass(frozen=True)
class SimulationResult:
    """What ``Twin.simulate`` returns: the indices and the traces of one run."""

    gains: Gains
    metrics: _metrics.Metrics
    traces: Traces
    reference_name: str


@dataclass(frozen=True)
class VelocityLoopTraces:
    """Signals of the closed velocity loop at the velocity-loop rate (SI units)."""

    t: np.ndarray
    w_cmd: np.ndarray
    w_meas: np.ndarray
    w_M: np.ndarray
    w_L: np.ndarray
    i_cmd: np.ndarray
    i: np.ndarray
    theta_M: np.ndarray
    theta_L: np.ndarray
    completed: bool


def as_gain_matrix(K: Any) -> np.ndarray:
    """Validate gain vectors: a ``Gains``, one vector of 6, or an (n, 6) array -> (n, 6)."""
    if isinstance(K, Gains):
        return K.to_array()[None, :]
    arr = np.asarray(K, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ValueError(
            f"gains must have shape (n, 6) in the order {list(GAIN_NAMES)}, got shape {np.shape(K)}"
        )
    if not np.all(np.isfinite(arr)):
        row = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise ValueError(f"gain vector {row} has non-finite values: {arr[row].tolist()}")
    if np.any(arr < 0):
        row, col = map(int, np.argwhere(arr < 0)[0])
        raise ValueError(
            f"{GAIN_NAMES[col]} must be >= 0, got {float(arr[row, col])!r} (gain vector {row})"
        )
    return np.ascontiguousarray(arr)


@dataclass(eq=False)
class Twin:
    """The digital twin of the axis (model page §1–5).

    Parameters
    ----------
    config : TwinConfig, optional
        Axis, sensing, control and simulation settings; default: the paper's Table I.

    Examples
    --------
    >>> import twintune as tt
    >>> twin = tt.Twin()
    >>> ref = tt.references.default()
    >>> res = twin.simulate(tt.Gains.preset("paper-ft"), ref)
    >>> m = twin.evaluate(np.array([[66.67, 0.29, 0.008, 0.718, 0.008, 0.1288]]), ref)
    """

    config: TwinConfig = field(default_factory=TwinConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.config, TwinConfig):
            raise TypeError(f"config must be a TwinConfig, got {type(self.config).__name__}")
        self._p = self._pack(self.config.simulation.n_sub)
        self._noise_cache: dict[tuple[int, int], np.ndarray] = {}

    # --- construction -------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> Twin:
        return cls(TwinConfig.from_toml(path))

    @classmethod
    def preset(cls, name: str = "paper") -> Twin:
        return cls(TwinConfig.preset(name))

    def with_config(self, **sections: Any) -> Twin:
        """A twin whose configuration has some sections or fields changed."""
        return Twin(self.config.replace(**sections))

    def _pack(self, n_sub: int) -> np.ndarray:
        c = self.config
        a, s, ctl = c.axis, c.sensing, c.control
        h = ctl.T_s2 / n_sub
        p = np.zeros(k.P_SIZE)
        p[k.P_INV_JM] = 1.0 / a.J_M
        p[k.P_INV_JL] = 1.0 / a.J_L
        p[k.P_KS] = a.K_S
        p[k.P_BS] = a.B_S
        p[k.P_HALF_GAP] = a.b / 2
        p[k.P_FC] = a.F_C
        p[k.P_FV] = a.F_V
        p[k.P_VSTICK] = a.v_stick
        p[k.P_KT] = a.K_t
        if a.tau_i > 0:
            p[k.P_DECAY_I] = math.exp(-h / a.tau_i)
            p[k.P_MEAN_I] = a.tau_i / h * (1 - math.exp(-h / a.tau_i))
        p[k.P_IMAX] = a.I_max
        p[k.P_RT] = a.r_t
        p[k.P_QX] = s.q_x
        p[k.P_SIGX] = s.sigma_x
        p[k.P_QTH] = 2 * math.pi / s.encoder_counts if s.encoder_counts > 0 else 0.0
        p[k.P_INV_QX] = 1.0 / s.q_x if s.q_x > 0 else 0.0
        p[k.P_INV_QTH] = 1.0 / p[k.P_QTH] if s.encoder_counts > 0 else 0.0
        p[k.P_FB_MOTOR] = 1.0 if s.feedback == "motor" else 0.0
        p[k.P_KFF] = ctl.k_ff
        p[k.P_WMAX] = ctl.omega_max
        p[k.P_EMAX] = ctl.e_max
        p[k.P_IFF] = c.F_C_nom / a.K_t
        p[k.P_TS1] = ctl.T_s1
        p[k.P_TS2] = ctl.T_s2
        p[k.P_H] = h
        p[k.P_RATE] = ctl.rate
        p[k.P_NSUB] = n_sub
        return p

    # --- common random numbers ----------------------------------------------------------
    def noise(self, n: int, seed: int | None = None) -> np.ndarray:
        """Standard-normal scale noise for ``n`` position samples, the same for every call.

        Every candidate evaluated with one seed sees the same realization (common random
        numbers), which makes the tuning objective deterministic.
        """
        seed = self.config.sensing.seed if seed is None else int(seed)
        key = (seed, n)
        if key not in self._noise_cache:
            if len(self._noise_cache) > 8:
                self._noise_cache.clear()
            arr = np.random.default_rng(seed).standard_normal(n)
            arr.setflags(write=False)
            self._noise_cache[key] = arr
        return self._noise_cache[key]

    def _check_reference(self, reference: Reference) -> None:
        if not isinstance(reference, Reference):
            raise TypeError(
                f"reference must be a twintune Reference, got {type(reference).__name__}"
            )
        T_s1 = self.config.control.T_s1
        if abs(reference.T_s1 - T_s1) > 1e-12 * T_s1:
            raise ValueError(
                f"reference is sampled at {reference.T_s1!r} s but the twin's "
                f"position loop runs at control.T_s1 = {T_s1!r} s"
            )

    # --- the full cascade ---------------------------------------------------------------
    def simulate(
        self, gains: Gains | Any, reference: Reference, *, seed: int | None = None
    ) -> SimulationResult:
        """Run one gain vector on ``reference`` and return its metrics and traces."""
        self._check_reference(reference)
        G = as_gain_matrix(gains)
        if G.shape[0] != 1:
            raise ValueError(f"simulate takes one gain vector, got {G.shape[0]}; use evaluate")
        n = reference.n
        traces = np.zeros((k.T_SIZE, n))
        m = np.zeros(k.M_SIZE)
        k.cascade(self._p, G[0], reference.x, reference.v, self.noise(n, seed), m, True, traces)
        T_s1 = self.config.control.T_s1
        metrics = _metrics.Metrics.from_vector(m, T_s1)
        done = int(m[k.M_N_DONE])
        tr = Traces(
            t=reference.t[:done],
            x_ref=reference.x[:done].copy(),
            v_ref=reference.v[:done].copy(),
            x=traces[k.T_X, :done],
            error=traces[k.T_E, :done],
            w_M=traces[k.T_WM, :done],
            w_L=traces[k.T_WL, :done],
            w_cmd=traces[k.T_WCMD, :done],
            i_cmd=traces[k.T_ICMD, :done],
            i=traces[k.T_I, :done],
            x_motor=traces[k.T_XM, :done],
        )
        return SimulationResult(Gains.from_array(G[0]), metrics, tr, reference.name)

    def evaluate(
        self, K: Any, reference: Reference, *, seed: int | None = None, parallel: bool = True
    ) -> _metrics.BatchMetrics:
        """Metrics of many gain vectors (rows of an (n, 6) array) on one reference.

        No traces are allocated; with ``parallel`` the candidates run on all cores
        (numba threads). The metrics are identical to ``simulate``'s for the same gains.
        """
        self._check_reference(reference)
        G = as_gain_matrix(K)
        out = np.zeros((G.shape[0], k.M_SIZE))
        noise = self.noise(reference.n, seed)
        kernel = k.cascade_batch if (parallel and G.shape[0] > 1) else k.cascade_serial
        kernel(self._p, G, reference.x, reference.v, noise, out)
        return _metrics.BatchMetrics.from_matrix(out, self.config.control.T_s1)

    # --- parts of the axis, for identification and acceptance tests ---------------------
    def plant_response(
        self, torque: Any, dt: float, *, state: Any = None, n_sub: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The open plant: motor torque (N m, held over each ``dt``) in, speeds out.

        Returns motor and load speed (rad/s) at the end of each sample. ``state`` is the
        initial [theta_M, omega_M, theta_L, omega_L] (default: at rest, gap centred). The
        physics step is at most T_s2/n_sub and divides ``dt`` exactly.
        """
        w_M, w_L, _ = self.plant_states(torque, dt, state=state, n_sub=n_sub)
        return w_M, w_L

    def plant_states(
        self, torque: Any, dt: float, *, state: Any = None, n_sub: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Like ``plant_response``, also returning the (n, 4) state after each sample."""
        torque = np.ascontiguousarray(torque, dtype=np.float64)
        if torque.ndim != 1 or not np.all(np.isfinite(torque)):
            raise ValueError("torque must be a 1-D array of finite values")
        if not (isinstance(dt, (int, float)) and dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive time step in s, got {dt!r}")
        n_sub = self.config.simulation.n_sub if n_sub is None else n_sub
        h_max = self.config.control.T_s2 / n_sub
        steps = max(1, int(math.ceil(dt / h_max - 1e-9)))
        p = self._pack(1).copy()
        p[k.P_H] = dt / steps
        x0 = np.zeros(4) if state is None else np.array(state, dtype=np.float64).ravel()
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ValueError("state must be 4 finite values [theta_M, omega_M, theta_L, omega_L]")
        out = np.zeros((torque.size, 4))
        k.plant(p, torque, steps, x0, out)
        return out[:, 1], out[:, 3], out

    def velocity_loop_response(
        self, w_cmd: Any, Kp_vel: float, Ki_vel: float, *, i_inject: Any = None, f_H: float = 0.128
    ) -> VelocityLoopTraces:
        """The drive's closed velocity loop alone, at the velocity-loop rate T_s2.

        ``w_cmd`` is the speed command (rad/s) per velocity sample; ``i_inject`` an optional
        current (A) added to the PI output, the excitation point of a drive's Bode test.
        """
        w = np.ascontiguousarray(w_cmd, dtype=np.float64)
        if w.ndim != 1 or not np.all(np.isfinite(w)):
            raise ValueError("w_cmd must be a 1-D array of finite speeds in rad/s")
        inj = (
            np.zeros_like(w)
            if i_inject is None
            else np.ascontiguousarray(i_inject, dtype=np.float64)
        )
        if inj.shape != w.shape or not np.all(np.isfinite(inj)):
            raise ValueError(
                f"i_inject must be finite and as long as w_cmd ({w.size}), got shape {inj.shape}"
            )
        for name, value in (("Kp_vel", Kp_vel), ("Ki_vel", Ki_vel), ("f_H", f_H)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        out = np.zeros((w.size, 7))
        done = k.velocity_loop(self._p, float(Kp_vel), float(Ki_vel), float(f_H), w, inj, out)
        t = np.arange(done) * self.config.control.T_s2
        return VelocityLoopTraces(
            t=t,
            w_cmd=w[:done].copy(),
            w_meas=out[:done, 0],
            w_M=out[:done, 1],
            w_L=out[:done, 2],
            i_cmd=out[:done, 3],
            i=out[:done, 4],
            theta_M=out[:done, 5],
            theta_L=out[:done, 6],
            completed=done == w.size,
        )
