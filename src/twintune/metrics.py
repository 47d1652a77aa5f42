"""Performance indices of a run (model page §5, the paper's Section V).

On position-loop samples t_k = k T_s1 with following error e_k (m):

- maxE = max |e_k| (m)
- ITAE = sum t_k |e_k| T_s1 (m s^2)
- IAE = sum |e_k| T_s1 (m s), ISE = sum e_k^2 T_s1 (m^2 s), RMS = sqrt(ISE / (n T_s1)) (m)
- IAU = sum |i_cmd,j| T_s2 over velocity samples (A s): the control effort

The twin's kernels accumulate the same sums while they run (so a batch allocates no traces);
``from_traces`` computes them from recorded or measured signals, e.g. a CNC's oscilloscope
export, and is what the kernel's sums are tested against.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from .twin import _kernels as k

__all__ = ["Metrics", "BatchMetrics", "from_traces", "METRIC_UNITS", "DISPLAY"]

METRIC_UNITS = {
    "max_error": "m",
    "itae": "m s^2",
    "iae": "m s",
    "ise": "m^2 s",
    "rms_error": "m",
    "iau": "A s",
    "max_current": "A",
    "saturation": "-",
    "aborted": "-",
    "duration": "s",
}

# How the indices are shown to people: (label, scale, unit)
DISPLAY = {
    "max_error": ("maxE", 1e6, "um"),
    "itae": ("ITAE", 1e6, "um s^2"),
    "iae": ("IAE", 1e6, "um s"),
    "ise": ("ISE", 1e12, "um^2 s"),
    "rms_error": ("RMS", 1e6, "um"),
    "iau": ("IAU", 1.0, "A s"),
    "max_current": ("max |i_cmd|", 1.0, "A"),
    "saturation": ("current saturated", 100.0, "%"),
}


@dataclass(frozen=True)
class Metrics:
    """The indices of one run. Units: see ``METRIC_UNITS``.

    ``aborted`` is True when the following-error limit was exceeded or the state became
    non-finite; the sums then cover the ``duration`` that was completed.
    """

    max_error: float
    itae: float
    iae: float
    ise: float
    rms_error: float
    iau: float
    max_current: float
    saturation: float
    aborted: bool
    duration: float

    def to_dict(self) -> dict[str, float | bool]:
        return asdict(self)

    @classmethod
    def from_vector(cls, m: np.ndarray, T_s1: float) -> Metrics:
        b = BatchMetrics.from_matrix(m[None, :], T_s1)
        return b[0]


@dataclass(frozen=True)
class BatchMetrics:
    """The indices of many runs, one array (length n) per index."""

    max_error: np.ndarray
    itae: np.ndarray
    iae: np.ndarray
    ise: np.ndarray
    rms_error: np.ndarray
    iau: np.ndarray
    max_current: np.ndarray
    saturation: np.ndarray
    aborted: np.ndarray
    duration: np.ndarray

    @classmethod
    def from_matrix(cls, m: np.ndarray, T_s1: float) -> BatchMetrics:
        """From the kernels' (n, M_SIZE) metrics matrix."""
        duration = m[:, k.M_N_DONE] * T_s1
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.where(duration > 0, np.sqrt(m[:, k.M_ISE] / np.maximum(duration, 1e-300)), 0.0)
        return cls(
            max_error=m[:, k.M_MAXE].copy(),
            itae=m[:, k.M_ITAE].copy(),
            iae=m[:, k.M_IAE].copy(),
            ise=m[:, k.M_ISE].copy(),
            rms_error=rms,
            iau=m[:, k.M_IAU].copy(),
            max_current=m[:, k.M_MAX_I].copy(),
            saturation=m[:, k.M_SAT].copy(),
            aborted=m[:, k.M_ABORTED] > 0.5,
            duration=duration,
        )

    def __len__(self) -> int:
        return int(self.max_error.size)

    def __getitem__(self, i: int) -> Metrics:
        return Metrics(
            **{
                f.name: (
                    bool(getattr(self, f.name)[i])
                    if f.name == "aborted"
                    else float(getattr(self, f.name)[i])
                )
                for f in fields(self)
            }
        )

    def to_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def from_traces(
    error: np.ndarray,
    T_s1: float,
    current_command: np.ndarray | None = None,
    T_current: float | None = None,
    *,
    I_max: float | None = None,
    aborted: bool = False,
) -> Metrics:
    """Indices from a following-error trace (m, at T_s1) and a current command (A).

    ``current_command`` may be sampled at another period ``T_current`` (default: T_s1), e.g.
    the velocity-loop rate; IAU is its sum of |i| times that period.
    """
    e = np.asarray(error, dtype=float)
    if e.ndim != 1 or e.size == 0:
        raise ValueError(f"error must be a non-empty 1-D array, got shape {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError("error trace has non-finite values")
    ae = np.abs(e)
    t = np.arange(e.size) * T_s1
    duration = e.size * T_s1
    ise = float(np.sum(e * e) * T_s1)
    if current_command is None:
        iau = max_i = sat = 0.0
    else:
        i = np.asarray(current_command, dtype=float)
        if not np.all(np.isfinite(i)):
            raise ValueError("current trace has non-finite values")
        dt_i = T_s1 if T_current is None else T_current
        iau = float(np.sum(np.abs(i)) * dt_i)
        max_i = float(np.max(np.abs(i))) if i.size else 0.0
        sat = float(np.mean(np.abs(i) >= I_max)) if (I_max and i.size) else 0.0
    return Metrics(
        max_error=float(ae.max()),
        itae=float(np.sum(t * ae) * T_s1),
        iae=float(np.sum(ae) * T_s1),
        ise=ise,
        rms_error=float(np.sqrt(ise / duration)),
        iau=iau,
        max_current=max_i,
        saturation=sat,
        aborted=aborted,
        duration=duration,
    )
