"""Indices from a real CNC's recording: time, reference, actual position, current.

A CNC oscilloscope exports one row per sample; the file needs columns ``time`` (s),
``reference`` (commanded position, m), ``position`` (actual position from the scale, m) and
``current`` (the current command, A), found by name in a header or taken in that order. The
following error is reference - position; the indices are those of the twin
(``twintune.metrics.from_traces``), on the file's own sampling period.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..metrics import Metrics, from_traces
from ..references import ReferenceError, read_csv_columns

__all__ = ["MeasuredRun", "read_measured"]

ALIASES = {
    "time": ("time", "t", "time_s", "t_s"),
    "reference": ("reference", "x_ref", "ref", "command", "commanded_position"),
    "position": ("position", "x", "actual", "actual_position", "pos"),
    "current": ("current", "i", "i_cmd", "current_a", "torque_current"),
}


@dataclass(frozen=True)
class MeasuredRun:
    """A recording and its indices (SI units)."""

    name: str
    t: np.ndarray
    reference: np.ndarray
    position: np.ndarray
    current: np.ndarray
    period: float
    metrics: Metrics

    @property
    def error(self) -> np.ndarray:
        return self.reference - self.position


def read_measured(path: str | Path, *, rel_jitter: float = 0.01) -> MeasuredRun:
    """Read a recording; its sampling must be uniform to ``rel_jitter`` (1 %)."""
    cols = read_csv_columns(path, ALIASES, tuple(ALIASES), what="measurement")
    t = cols["time"]
    dt = np.diff(t)
    period = float(np.median(dt))
    worst = float(np.max(np.abs(dt - period)))
    if worst > rel_jitter * period:
        raise ReferenceError(
            f"{path}: the sampling is not uniform (period {period:g} s, a step is off by "
            f"{worst:g} s); export the oscilloscope at a fixed period"
        )
    err = cols["reference"] - cols["position"]
    m = from_traces(err, period, cols["current"], period)
    return MeasuredRun(
        Path(path).name, t - t[0], cols["reference"], cols["position"], cols["current"], period, m
    )
