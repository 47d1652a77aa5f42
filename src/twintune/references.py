"""Reference trajectories for one axis, sampled at the position-loop rate (model page §6).

A ``Reference`` holds the position ``x`` (m) and velocity ``v`` (m/s) at t_k = k T_s1.
Velocities are computed analytically from the same description as the positions (they feed
the velocity feed-forward), never by differencing, except for CSV files that carry no velocity.

Builders:

- ``default()``: the paper-length reference, 2**17 samples = 32.768 s (see ``default`` for its
  composition);
- ``circle()``: one axis of an ISO 230-4 circular test, x = R (1 - cos(w t)), w = F/R;
- ``point_to_point()``: jerk-limited (double-S) moves with dwells;
- ``reversal_test()``: back-and-forth jerk-limited moves without dwell, the test for lost motion;
- ``hold()``: standstill at one position;
- ``from_csv()``: time, position[, velocity] as exported from a CNC oscilloscope.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _validate as val

__all__ = [
    "Reference",
    "ReferenceError",
    "default",
    "circle",
    "point_to_point",
    "reversal_test",
    "hold",
    "from_csv",
    "read_csv_columns",
    "by_name",
    "NAMES",
    "M_PER_MIN",
]

M_PER_MIN = 1.0 / 60.0  # 1 m/min in m/s
DEFAULT_T_S1 = 250e-6
DEFAULT_SAMPLES = 2**17


class ReferenceError(ValueError):
    """A reference that cannot be built or read; the message says what and why."""


@dataclass(frozen=True)
class Reference:
    """Position and velocity set-points at the position-loop rate.

    Attributes
    ----------
    name : str
        What the reference is (for reports).
    x : ndarray
        Position set-point (m) at t_k = k T_s1.
    v : ndarray
        Velocity set-point (m/s) at the same instants.
    T_s1 : float
        Position-loop sampling time (s).
    """

    name: str
    x: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    T_s1: float = DEFAULT_T_S1

    def __post_init__(self) -> None:
        x = np.ascontiguousarray(self.x, dtype=np.float64)
        v = np.ascontiguousarray(self.v, dtype=np.float64)
        if x.ndim != 1 or v.shape != x.shape:
            raise ReferenceError(
                f"reference {self.name!r}: x and v must be 1-D of equal length, "
                f"got shapes {x.shape} and {v.shape}"
            )
        if x.size < 2:
            raise ReferenceError(f"reference {self.name!r} needs at least 2 samples, got {x.size}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ReferenceError(f"reference {self.name!r} has non-finite values")
        val.real("T_s1", self.T_s1, low=0.0, low_open=True)
        x.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "v", v)

    @property
    def n(self) -> int:
        """Number of position samples."""
        return int(self.x.size)

    @property
    def t(self) -> np.ndarray:
        """Sample instants t_k = k T_s1 (s)."""
        return np.arange(self.n) * self.T_s1

    @property
    def duration(self) -> float:
        """n T_s1 (s)."""
        return self.n * self.T_s1

    @property
    def reversals(self) -> np.ndarray:
        """Indices where the velocity set-point changes sign (through or from zero)."""
        s = np.sign(self.v)
        nz = np.flatnonzero(s)
        if nz.size < 2:
            return np.empty(0, dtype=int)
        flips = np.flatnonzero(s[nz][1:] != s[nz][:-1])
        return nz[flips + 1]

    def head(self, duration: float) -> Reference:
        """The first ``duration`` seconds (for quick runs and tests)."""
        n = int(round(duration / self.T_s1))
        if not 2 <= n <= self.n:
            raise ReferenceError(
                f"head duration must be between {2 * self.T_s1:g} and {self.duration:g} s, "
                f"got {duration!r}"
            )
        return Reference(f"{self.name}[:{duration:g}s]", self.x[:n], self.v[:n], self.T_s1)


# --- piecewise construction ---------------------------------------------------------------
# A piece is (duration, f) with f(t_local) -> (x, v) relative to the piece's start position.
Piece = tuple[float, Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]]


def _rest(duration: float) -> Piece:
    return duration, lambda t: (np.zeros_like(t), np.zeros_like(t))


def _circle_piece(radius: float, feed: float, periods: float) -> Piece:
    w = feed / radius
    duration = periods * 2 * math.pi / w
    return duration, lambda t: (radius * (1 - np.cos(w * t)), radius * w * np.sin(w * t))


def _double_s(
    distance: float, v_max: float, a_max: float, j_max: float
) -> list[tuple[float, float]]:
    """Segments (duration, jerk) of a rest-to-rest double-S move (Biagiotti & Melchiorri).

    The cruise speed is lowered (by bisection) when the move is too short to reach v_max.
    """
    sign = 1.0 if distance >= 0 else -1.0
    length = abs(distance)
    if length == 0.0:
        return []

    def phases(v: float) -> tuple[float, float]:
        if v * j_max >= a_max**2:
            tj = a_max / j_max
            return tj, v / a_max + tj
        tj = math.sqrt(v / j_max)
        return tj, 2 * tj

    v = v_max
    tj, ta = phases(v)
    if v * ta > length:
        lo, hi = 0.0, v_max
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            _, ta_mid = phases(mid)
            if mid * ta_mid > length:
                hi = mid
            else:
                lo = mid
        v = lo
        tj, ta = phases(v)
    tv = max(0.0, length / v - ta)
    j = sign * j_max
    const = ta - 2 * tj
    return [(tj, j), (const, 0.0), (tj, -j), (tv, 0.0), (tj, -j), (const, 0.0), (tj, j)]


def _jerk_piece(segments: Sequence[tuple[float, float]]) -> Piece:
    """A piece whose jerk is piecewise constant; x and v are exact at every sample."""
    segments = [(d, j) for d, j in segments if d > 0.0]
    starts = [0.0]
    states = [(0.0, 0.0, 0.0)]  # x, v, a at each segment start
    for d, j in segments:
        x0, v0, a0 = states[-1]
        states.append(
            (x0 + v0 * d + a0 * d * d / 2 + j * d**3 / 6, v0 + a0 * d + j * d * d / 2, a0 + j * d)
        )
        starts.append(starts[-1] + d)
    duration = starts[-1]
    t0 = np.array(starts[:-1])
    jerks = np.array([j for _, j in segments])
    s = np.array(states[:-1])
    x_end, _, _ = states[-1]

    def f(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(t0) - 1)
        dt = t - t0[idx]
        x0, v0, a0, j = s[idx, 0], s[idx, 1], s[idx, 2], jerks[idx]
        x = x0 + v0 * dt + a0 * dt * dt / 2 + j * dt**3 / 6
        v = v0 + a0 * dt + j * dt * dt / 2
        done = t >= duration
        return np.where(done, x_end, x), np.where(done, 0.0, v)

    return duration, f


def _compose(
    name: str, pieces: Sequence[Piece], T_s1: float, n: int | None = None, x0: float = 0.0
) -> Reference:
    """Sample consecutive pieces on the grid k T_s1; the last position is held to fill ``n``."""
    total = sum(d for d, _ in pieces)
    if n is None:
        n = int(math.ceil(total / T_s1)) + 1
    t = np.arange(n) * T_s1
    x = np.full(n, np.nan)
    v = np.zeros(n)
    start = 0.0
    pos = x0
    for duration, f in pieces:
        end = start + duration
        mask = (t >= start) & (t < end)
        if mask.any():
            xp, vp = f(t[mask] - start)
            x[mask] = pos + xp
            v[mask] = vp
        pos += f(np.array([duration]))[0][0]
        start = end
    tail = t >= start
    x[tail] = pos
    v[tail] = 0.0
    return Reference(name, x, v, T_s1)


# --- public builders ----------------------------------------------------------------------
def default(T_s1: float = DEFAULT_T_S1, n: int = DEFAULT_SAMPLES) -> Reference:
    """The default reference: 2**17 samples of 250 us = 32.768 s (the paper's 32.76 s).

    The paper's Fig. 3 is not given in numbers; this composition exercises what the tuned
    parameters act on (model page §6):

    1. rest 0.5 s;
    2. circle-test projections x = R (1 - cos(F t / R)), R = 5 mm, at 1, 2 and 4 m/min for
       2, 3 and 4 periods (smooth reversals at several feeds, peak acceleration 0.89 m/s^2);
    3. jerk-limited moves of +10 mm and -10 mm, alternating, programmed at 6 m/min with
       a_max = 1 m/s^2 and j_max = 50 m/s^3, each after a 0.3 s dwell (reversal from
       standstill), as many as fit while leaving at least 0.5 s;
    4. rest to the end, back at x = 0.
    """
    val.real("T_s1", T_s1, low=0.0, low_open=True)
    val.integer("n", n, low=2)
    pieces: list[Piece] = [_rest(0.5)]
    for feed, periods in ((1.0, 2), (2.0, 3), (4.0, 4)):
        pieces.append(_circle_piece(5e-3, feed * M_PER_MIN, periods))
    used = sum(d for d, _ in pieces)
    move_plus = _jerk_piece(_double_s(10e-3, 6 * M_PER_MIN, 1.0, 50.0))
    move_minus = _jerk_piece(_double_s(-10e-3, 6 * M_PER_MIN, 1.0, 50.0))
    cycle = 2 * (0.3 + move_plus[0])
    n_cycles = max(0, int((n * T_s1 - used - 0.5) // cycle))
    for _ in range(n_cycles):
        pieces += [_rest(0.3), move_plus, _rest(0.3), move_minus]
    return _compose("default", pieces, T_s1, n)


def circle(
    radius: float = 5e-3,
    feed: float = 1.0 * M_PER_MIN,
    periods: float = 2.0,
    *,
    rest: float = 0.25,
    T_s1: float = DEFAULT_T_S1,
) -> Reference:
    """One axis of a circular test: x = R (1 - cos(w t)), w = feed / R, between rests.

    Parameters: radius R (m), feed F (m/s), number of periods, rest before and after (s).
    """
    val.real("radius", radius, low=0.0, low_open=True)
    val.real("feed", feed, low=0.0, low_open=True)
    val.real("periods", periods, low=0.0, low_open=True)
    val.real("rest", rest, low=0.0)
    return _compose(
        f"circle R={radius * 1e3:g} mm F={feed / M_PER_MIN:g} m/min",
        [_rest(rest), _circle_piece(radius, feed, periods), _rest(rest)],
        T_s1,
    )


def point_to_point(
    distance: float = 10e-3,
    feed: float = 6 * M_PER_MIN,
    *,
    a_max: float = 1.0,
    j_max: float = 50.0,
    dwell: float = 0.3,
    moves: int = 4,
    T_s1: float = DEFAULT_T_S1,
) -> Reference:
    """Jerk-limited moves of alternating sign, each after a dwell, and a final dwell.

    Parameters: distance (m), feed = programmed speed (m/s), a_max (m/s^2), j_max (m/s^3),
    dwell (s), number of moves.
    """
    val.real("distance", distance, low=0.0, low_open=True)
    val.real("feed", feed, low=0.0, low_open=True)
    val.real("a_max", a_max, low=0.0, low_open=True)
    val.real("j_max", j_max, low=0.0, low_open=True)
    val.real("dwell", dwell, low=0.0)
    val.integer("moves", moves, low=1)
    pieces: list[Piece] = []
    for k in range(moves):
        sign = 1.0 if k % 2 == 0 else -1.0
        pieces += [_rest(dwell), _jerk_piece(_double_s(sign * distance, feed, a_max, j_max))]
    pieces.append(_rest(dwell))
    return _compose(f"point-to-point {distance * 1e3:g} mm", pieces, T_s1)


def reversal_test(
    distance: float = 2e-3,
    feed: float = 1.0 * M_PER_MIN,
    *,
    cycles: int = 3,
    a_max: float = 1.0,
    j_max: float = 50.0,
    rest: float = 0.25,
    T_s1: float = DEFAULT_T_S1,
) -> Reference:
    """Back-and-forth moves at ``feed`` that reverse without dwell: the lost-motion test."""
    val.real("distance", distance, low=0.0, low_open=True)
    val.real("feed", feed, low=0.0, low_open=True)
    val.integer("cycles", cycles, low=1)
    val.real("rest", rest, low=0.0)
    pieces: list[Piece] = [_rest(rest)]
    for _ in range(cycles):
        pieces.append(_jerk_piece(_double_s(distance, feed, a_max, j_max)))
        pieces.append(_jerk_piece(_double_s(-distance, feed, a_max, j_max)))
    pieces.append(_rest(rest))
    return _compose(
        f"reversal test {distance * 1e3:g} mm at {feed / M_PER_MIN:g} m/min", pieces, T_s1
    )


def hold(duration: float = 1.0, position: float = 0.0, *, T_s1: float = DEFAULT_T_S1) -> Reference:
    """Standstill at ``position`` (m) for ``duration`` (s)."""
    val.real("duration", duration, low=0.0, low_open=True)
    n = max(2, int(round(duration / T_s1)))
    return Reference("hold", np.full(n, float(position)), np.zeros(n), T_s1)


def read_csv_columns(
    path: str | Path,
    aliases: dict[str, tuple[str, ...]],
    required: tuple[str, ...],
    *,
    what: str = "CSV",
) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV file, by name, with errors that name the file, row and column.

    A header row is optional: with one, each column of ``aliases`` is found by any of its
    names (case-insensitive); without one, the columns are taken in the order of ``aliases``.
    The first column must be time, strictly increasing. Returns the columns found.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except FileNotFoundError:
        raise ReferenceError(f"{what} file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReferenceError(f"cannot read {what} file {str(path)!r}: {exc}") from None
    if not rows:
        raise ReferenceError(f"{path}: the file is empty")

    def is_number(s: str) -> bool:
        try:
            float(s)
            return True
        except ValueError:
            return False

    header = None
    if not all(is_number(c) for c in rows[0]):
        header = [c.strip().lower() for c in rows[0]]
        rows = rows[1:]
    cols: dict[str, int] = {}
    if header is None:
        width = len(rows[0]) if rows else 0
        cols = {key: i for i, key in enumerate(aliases) if i < width}
    else:
        for key, names in aliases.items():
            for i, h in enumerate(header):
                if h in names:
                    cols[key] = i
                    break
    for key in required:
        if key not in cols:
            found = f"the header has {header}" if header else f"it has {len(cols)} columns"
            raise ReferenceError(
                f"{path}: missing column {key!r}; {found}, expected one of {list(aliases[key])}"
            )
    need = max(cols.values()) + 1
    if len(rows) < 2:
        raise ReferenceError(f"{path}: needs at least 2 data rows, got {len(rows)}")
    data = np.empty((len(rows), len(cols)))
    keys = list(cols)
    for r, row in enumerate(rows):
        line = r + 1 + (header is not None)
        if len(row) < need:
            raise ReferenceError(f"{path}: row {line} has {len(row)} columns, expected {need}")
        for c, key in enumerate(keys):
            cell = row[cols[key]].strip()
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise ReferenceError(
                    f"{path}: row {line}, column {key!r}: {cell!r} is not a number"
                ) from None
    if not np.all(np.isfinite(data)):
        r = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise ReferenceError(
            f"{path}: row {r + 1 + (header is not None)} has a NaN or infinite value"
        )
    out = {key: data[:, c] for c, key in enumerate(keys)}
    dt = np.diff(out[keys[0]])
    if np.any(dt <= 0):
        r = int(np.flatnonzero(dt <= 0)[0]) + 2 + (header is not None)
        raise ReferenceError(f"{path}: time must increase strictly; it does not at row {r}")
    return out


def from_csv(path: str | Path, *, T_s1: float = DEFAULT_T_S1) -> Reference:
    """Read time (s), position (m)[, velocity (m/s)] from a CSV file and resample to T_s1.

    A header row is optional; with one, the columns are found by name (``time``/``t``,
    ``position``/``x``, ``velocity``/``v``), without one they are taken in that order.
    Without a velocity column the velocity is the central difference of the resampled
    position. Errors name the file, the row or column, and what is wrong.
    """
    aliases = {
        "time": ("time", "t", "time_s", "t_s"),
        "position": ("position", "x", "pos", "position_m", "x_m"),
        "velocity": ("velocity", "v", "vel", "velocity_m_s"),
    }
    cols = read_csv_columns(path, aliases, ("time", "position"), what="reference")
    t, x = cols["time"], cols["position"]
    n = int(math.floor((t[-1] - t[0]) / T_s1 + 1e-9)) + 1
    if n < 2:
        raise ReferenceError(
            f"{path}: spans {t[-1] - t[0]:g} s, shorter than two samples of {T_s1:g} s"
        )
    tk = t[0] + np.arange(n) * T_s1
    xk = np.interp(tk, t, x)
    vk = np.interp(tk, t, cols["velocity"]) if "velocity" in cols else np.gradient(xk, T_s1)
    return Reference(f"csv:{Path(path).name}", xk, vk, T_s1)


NAMES: dict[str, Callable[..., Reference]] = {
    "default": default,
    "circle": circle,
    "point-to-point": point_to_point,
    "reversal": reversal_test,
    "hold": hold,
}


def by_name(name: str, *, T_s1: float = DEFAULT_T_S1) -> Reference:
    """A built-in reference by name, or a CSV file by path (anything ending in .csv)."""
    if name.lower().endswith(".csv"):
        return from_csv(name, T_s1=T_s1)
    if name not in NAMES:
        raise ReferenceError(
            f"unknown reference {name!r}; allowed: {', '.join(NAMES)} or a path to a .csv file"
        )
    return NAMES[name](T_s1=T_s1)
