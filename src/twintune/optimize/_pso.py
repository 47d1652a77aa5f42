"""Inertia-weight particle swarm optimization (Shi & Eberhart 1998)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import _validate as val
from ._base import Optimizer, register

__all__ = ["ParticleSwarm"]


@register
class ParticleSwarm(Optimizer):
    """Global-best PSO with an inertia weight decreasing linearly over the run.

    Per iteration t of T::

        w = w_start - (w_start - w_end) t / max(1, T - 1)
        V <- w V + c1 r1 (P_best - X) + c2 r2 (g_best - X),  |V| <= v_max (per dimension)
        X <- X + V, clipped to the bounds; the velocity of a clipped coordinate is zeroed

    Parameters
    ----------
    w_start, w_end : float
        Inertia weight at the first and the last iteration (0.9 -> 0.4, Shi & Eberhart).
    c1, c2 : float
        Cognitive and social acceleration coefficients (2.0, 2.0).
    v_max : float
        Velocity limit as a fraction of each bound's width (0.2).
    """

    method = "pso"

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        w_start: float = 0.9,
        w_end: float = 0.4,
        c1: float = 2.0,
        c2: float = 2.0,
        v_max: float = 0.2,
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        self.w_start = val.real("w_start", w_start, low=0.0)
        self.w_end = val.real("w_end", w_end, low=0.0)
        self.c1 = val.real("c1", c1, low=0.0)
        self.c2 = val.real("c2", c2, low=0.0)
        self.v_max = val.real("v_max", v_max, low=0.0, low_open=True) * (self.upper - self.lower)
        self.X = self._uniform(self.pop_size)
        self.V = self.rng.uniform(-1.0, 1.0, (self.pop_size, self.dim)) * self.v_max
        self.P = self.X.copy()
        self.P_cost = np.full(self.pop_size, math.inf)

    def _ask(self, max_points: int) -> np.ndarray:
        return self.X[:max_points]

    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        n = f.size
        better = f < self.P_cost[:n]
        self.P[:n][better] = X[better]
        self.P_cost[:n][better] = f[better]
        g = self.P[int(np.argmin(self.P_cost))]
        w = self.w_start - (self.w_start - self.w_end) * self.nit / max(1, self.iterations - 1)
        r1 = self.rng.random((self.pop_size, self.dim))
        r2 = self.rng.random((self.pop_size, self.dim))
        V = w * self.V + self.c1 * r1 * (self.P - self.X) + self.c2 * r2 * (g - self.X)
        V = np.clip(V, -self.v_max, self.v_max)
        X_new = self.X + V
        clipped = (X_new < self.lower) | (X_new > self.upper)
        V[clipped] = 0.0
        self.X = np.clip(X_new, self.lower, self.upper)
        self.V = V

    def _state(self) -> dict[str, Any]:
        return {"X": self.X, "V": self.V, "P": self.P, "P_cost": self.P_cost}
