"""The tuning problem: the twin, a reference, bounds, an objective and its constraints.

``TuningProblem.evaluate(X)`` runs the twin's batch kernel on an (n, 6) batch of gain vectors
and returns the costs together with every metric. Called as a function it returns the costs
only, which is all an optimizer sees.

The default objective is the paper's: minimise the maximum following error maxE while keeping
accuracy (ITAE) and control effort (IAU) no worse than those of a reference gain vector (by
default ``paper-ft``) by more than a margin. With ratios to the reference's values

    r_E = maxE / maxE_ref,  r_T = ITAE / ITAE_ref,  r_U = IAU / IAU_ref

the cost of a run that completes is

    J = r_E + w * (c(r_T - 1 - m_T) + c(r_U - 1 - m_U) + sum over the two loops of
                   c((PM_min - PM) / PM_min) + c((GM_min - GM) / GM_min))

with c(v) = min(v_max, max(0, v)) (w = ``penalty_weight``, v_max = ``violation_cap``, m_T, m_U
the margins). The last terms hold every candidate to a minimum robustness: the phase margin
PM and gain margin GM of the velocity loop and of the position loop, computed on the twin's
linearisation (``twintune.twin.loop_responses``), must reach ``min_phase_margin`` and
``min_gain_margin_db`` (30 deg and 6 dB by default, the textbook minimum; 0 switches them off
and gives the paper's bare objective). Without them the optimizers drive the position loop to
the edge of stability, where the tuning fails on a machine that differs a little from the
twin.

A feasible run costs r_E, so J = 1 is "as good as the reference". A run that aborts
(following-error limit or divergence) costs

    J_abort = e_max / maxE_ref + 6 w v_max + 1 + (1 - completed fraction)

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
from .twin._linear import loop_responses, margins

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
    min_phase_margin : float
        Least phase margin of the velocity and of the position loop (degrees; 0 = no limit).
    min_gain_margin_db : float
        Least gain margin of both loops (dB; 0 = no limit).
    """

    itae_margin: float = 0.05
    iau_margin: float = 0.05
    penalty_weight: float = 10.0
    violation_cap: float = 10.0
    min_phase_margin: float = 30.0
    min_gain_margin_db: float = 6.0

    def __post_init__(self) -> None:
        val.real("itae_margin", self.itae_margin, low=0.0)
        val.real("iau_margin", self.iau_margin, low=0.0)
        val.real("penalty_weight", self.penalty_weight, low=0.0)
        val.real("violation_cap", self.violation_cap, low=0.0, low_open=True)
        val.real("min_phase_margin", self.min_phase_margin, low=0.0, high=90.0)
        val.real("min_gain_margin_db", self.min_gain_margin_db, low=0.0, high=40.0)


@dataclass(frozen=True)
class TuningEvaluation:
    """Costs of a batch, their parts, and every metric of every candidate."""

    costs: np.ndarray
    metrics: BatchMetrics
    ratios: dict[str, np.ndarray]
    feasible: np.ndarray
    margins: dict[str, np.ndarray]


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
        cap = obj.violation_cap

        def c(v: np.ndarray) -> np.ndarray:
            return np.minimum(cap, np.maximum(0.0, v))

        v_t = c(r_t - 1.0 - obj.itae_margin)
        v_u = c(r_u - 1.0 - obj.iau_margin)
        marg = self.loop_margins(G)
        v_m = np.zeros(G.shape[0])
        if obj.min_phase_margin > 0:
            for pm in (marg["velocity_pm"], marg["position_pm"]):
                v_m += c((obj.min_phase_margin - pm) / obj.min_phase_margin)
        if obj.min_gain_margin_db > 0:
            for gm in (marg["velocity_gm_db"], marg["position_gm_db"]):
                v_m += c((obj.min_gain_margin_db - gm) / obj.min_gain_margin_db)
        costs = r_e + obj.penalty_weight * (v_t + v_u + v_m)
        completed = m.duration / self.reference.duration
        abort_cost = (
            self.twin.config.control.e_max / ref.max_error
            + 6 * obj.penalty_weight * cap
            + 1.0
            + (1.0 - completed)
        )
        costs = np.where(m.aborted, abort_cost, costs)
        feasible = ~m.aborted & (v_t == 0) & (v_u == 0) & (v_m == 0)
        return TuningEvaluation(
            costs=costs,
            metrics=m,
            ratios={"max_error": r_e, "itae": r_t, "iau": r_u},
            feasible=feasible,
            margins=marg,
        )

    def evaluate_packed(self, X: Any) -> np.ndarray:
        """(n, 11) rows of [cost, *METRIC_COLUMNS] (aborted as 0/1): what a store records,
        in one array so that executors can return it from any worker."""
        e = self.evaluate(X)
        m = e.metrics
        cols = [
            m.max_error,
            m.itae,
            m.iae,
            m.ise,
            m.rms_error,
            m.iau,
            m.max_current,
            m.saturation,
            m.aborted.astype(float),
            m.duration,
        ]
        return np.column_stack([e.costs, *cols])

    def loop_margins(self, X: Any) -> dict[str, np.ndarray]:
        """Phase (deg) and gain (dB) margins of the velocity and position loops of each row
        of X, on the twin's linearisation."""
        Lv, Lp = loop_responses(self.twin.config, as_gain_matrix(X))
        pv, gv = margins(Lv)
        pp, gp = margins(Lp)
        return {"velocity_pm": pv, "velocity_gm_db": gv, "position_pm": pp, "position_gm_db": gp}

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
