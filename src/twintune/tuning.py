"""The tuning problem: the twin, a reference, bounds, an objective and its constraints.

``TuningProblem.evaluate(X)`` runs the twin's batch kernel on an (n, 6) batch of gain vectors
and returns the costs together with every metric. Called as a function it returns the costs
only, which is all an optimizer sees.

The default objective is the paper's: minimise the maximum following error maxE while keeping
accuracy (ITAE) and control effort (IAU) no worse than those of a reference gain vector (by
default ``paper-ft``) by more than a margin. With ratios to the reference's values

    r_E = maxE / maxE_ref,  r_T = ITAE / ITAE_ref,  r_U = IAU / IAU_ref

the cost of a run that completes is

    J = r_E + w * (min(v_max, max(0, r_T - 1 - m_T)) + min(v_max, max(0, r_U - 1 - m_U)))

(w = ``penalty_weight``, v_max = ``violation_cap``, m_T, m_U the margins). A feasible run
costs r_E, so J = 1 is "as good as the reference". A run that aborts (following-error limit
or divergence) costs

    J_abort = e_max / maxE_ref + 2 w v_max + 1 + (1 - completed fraction)

which is larger than any run that completes can cost (a completed run has maxE <= e_max),
finite, and smaller the longer the run survived.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _validate as val
from .metrics import BatchMetrics, Metrics
from .references import Reference
from .twin import GAIN_NAMES, GAIN_UNITS, Gains, Twin, as_gain_matrix

__all__ = ["Objective", "TuningProblem", "TuningEvaluation", "DEFAULT_BOUNDS", "bounds_table"]

# Default search box for K = [Kp_pos, Kp_vel, Ki_vel, PP2, PP3, f_H] (SI units).
# It contains both paper vectors with room on every side; the upper limits of the loop gains
# are where the loops are far past their stability limits on the default axis.
DEFAULT_BOUNDS = np.array(
    [
        [5.0, 500.0],  # Kp_pos, 1/s          (0.3 .. 30 (m/min)/mm)
        [0.02, 5.0],  # Kp_vel, A/(rad/s)
        [0.0, 0.05],  # Ki_vel, A/(rad/s) per velocity sample (Tn >= Kp_vel T_s2 / 0.05)
        [0.0, 60.0],  # PP2, rad/s           (reversal-peak amplitude)
        [0.0, 0.25],  # PP3, s               (reversal-peak time constant)
        [0.0, 2.0],  # f_H, rad/s           (direction-detector hysteresis)
    ]
)


def bounds_table(bounds: np.ndarray = DEFAULT_BOUNDS) -> list[tuple[str, float, float, str]]:
    """(name, low, high, unit) of each gain's bounds."""
    return [
        (n, float(lo), float(hi), u)
        for n, (lo, hi), u in zip(GAIN_NAMES, bounds, GAIN_UNITS, strict=True)
    ]


@dataclass(frozen=True, kw_only=True)
class Objective:
    """The default objective's settings (see the module's docstring for the formula).

    Attributes
    ----------
    itae_margin, iau_margin : float
        How much worse than the reference gains ITAE and IAU may be before the penalty
        starts, as fractions (0.05 = 5 %).
    penalty_weight : float
        w: cost per unit of relative violation.
    violation_cap : float
        v_max: the largest relative violation that counts, which keeps every penalised cost
        below the abort cost.
    """

    itae_margin: float = 0.05
    iau_margin: float = 0.05
    penalty_weight: float = 10.0
    violation_cap: float = 10.0

    def __post_init__(self) -> None:
        val.real("itae_margin", self.itae_margin, low=0.0)
        val.real("iau_margin", self.iau_margin, low=0.0)
        val.real("penalty_weight", self.penalty_weight, low=0.0)
        val.real("violation_cap", self.violation_cap, low=0.0, low_open=True)


@dataclass(frozen=True)
class TuningEvaluation:
    """Costs of a batch, their parts, and every metric of every candidate."""

    costs: np.ndarray
    metrics: BatchMetrics
    ratios: dict[str, np.ndarray]
    feasible: np.ndarray


@dataclass(eq=False)
class TuningProblem:
    """Tune K on the twin over one reference.

    Parameters
    ----------
    twin : Twin
    reference : Reference
    bounds : (6, 2) array, optional
        The search box in SI units (default ``DEFAULT_BOUNDS``).
    objective : Objective, optional
    reference_gains : Gains or str, optional
        What the constraints compare against (default: 'paper-ft'; the study passes the
        Fine Tune result).
    """

    twin: Twin
    reference: Reference
    bounds: np.ndarray = field(default_factory=lambda: DEFAULT_BOUNDS.copy())
    objective: Objective = field(default_factory=Objective)
    reference_gains: Gains | str = "paper-ft"
    seed: int | None = None

    def __post_init__(self) -> None:
        from .optimize import as_bounds

        lower, upper = as_bounds(self.bounds)
        if lower.size != 6:
            raise ValueError(
                f"bounds must have 6 rows, one per gain {list(GAIN_NAMES)}, got {lower.size}"
            )
        if np.any(lower < 0):
            i = int(np.flatnonzero(lower < 0)[0])
            raise ValueError(
                f"the lower bound of {GAIN_NAMES[i]} must be >= 0, got {float(lower[i])!r}"
            )
        self.bounds = np.column_stack([lower, upper])
        if isinstance(self.reference_gains, str):
            self.reference_gains = Gains.parse(self.reference_gains)
        ref = self.twin.simulate(self.reference_gains, self.reference, seed=self.seed).metrics
        if ref.aborted:
            raise ValueError(
                "the reference gains abort on this twin and reference; give "
                "reference gains that run (for the constraints' scale)"
            )
        self.reference_metrics: Metrics = ref

    @property
    def dim(self) -> int:
        return 6

    def evaluate(self, X: Any) -> TuningEvaluation:
        """Costs and metrics of an (n, 6) batch of gain vectors (SI units)."""
        G = as_gain_matrix(X)
        m = self.twin.evaluate(G, self.reference, seed=self.seed)
        ref, obj = self.reference_metrics, self.objective
        r_e = m.max_error / ref.max_error
        r_t = m.itae / ref.itae
        r_u = m.iau / ref.iau
        v_t = np.minimum(obj.violation_cap, np.maximum(0.0, r_t - 1.0 - obj.itae_margin))
        v_u = np.minimum(obj.violation_cap, np.maximum(0.0, r_u - 1.0 - obj.iau_margin))
        costs = r_e + obj.penalty_weight * (v_t + v_u)
        completed = m.duration / self.reference.duration
        abort_cost = (
            self.twin.config.control.e_max / ref.max_error
            + 2 * obj.penalty_weight * obj.violation_cap
            + 1.0
            + (1.0 - completed)
        )
        costs = np.where(m.aborted, abort_cost, costs)
        feasible = ~m.aborted & (v_t == 0) & (v_u == 0)
        return TuningEvaluation(
            costs=costs,
            metrics=m,
            ratios={"max_error": r_e, "itae": r_t, "iau": r_u},
            feasible=feasible,
        )

    def __call__(self, X: Any) -> np.ndarray:
        return self.evaluate(X).costs

    def touching_bounds(self, x: Any, rtol: float = 1e-3) -> list[str]:
        """Which bounds the point x touches (within ``rtol`` of each bound's width)."""
        x = np.asarray(x, dtype=float).ravel()
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        tol = rtol * (hi - lo)
        out = []
        for i, name in enumerate(GAIN_NAMES):
            if x[i] <= lo[i] + tol[i]:
                out.append(f"{name} at its lower bound {lo[i]:g}")
            elif x[i] >= hi[i] - tol[i]:
                out.append(f"{name} at its upper bound {hi[i]:g}")
        return out
