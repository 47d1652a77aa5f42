"""The Grey Wolf Optimizer (Mirjalili et al. 2014; the paper's Section III, Table II)."""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from .. import _validate as val
from ._base import Optimizer, register

__all__ = ["GreyWolf"]


@register
class GreyWolf(Optimizer):
    """Grey Wolf Optimizer, the whole pack evaluated as one batch per iteration.

    Each iteration t = 0 .. T-1 (T = ``iterations``): the pack is evaluated, the leaders
    alpha, beta, delta are updated while scanning it in order, then every wolf moves, eqs.
    (8)-(18)::

        a = 2 - 2 t / T
        A_l = 2 a r1 - a,   C_l = 2 r2          (fresh r1, r2 per wolf, dimension and leader)
        D_l = |C_l X_l - X|,   X_l' = X_l - A_l D_l,   X <- (X_a' + X_b' + X_d') / 3

    and is clipped to the bounds. The random numbers are drawn in the order of Mirjalili's
    reference code (wolf, then dimension, then r1, r2 for alpha, beta, delta), so this batch
    form gives exactly the reference's trajectory for the same generator.

    Parameters
    ----------
    variant : {'reference', 'demoting'}
        'reference' (default) updates the leaders as the reference code does: a wolf better
        than alpha replaces alpha only, one between alpha and beta replaces beta, and so on
        (the old alpha is *not* passed down). 'demoting' passes the old alpha down to beta and
        beta to delta when a better wolf appears, so the leaders are always the three best
        points found.
    Other parameters as for ``Optimizer``; defaults are the paper's 20 wolves x 100 iterations.
    """

    method = "gwo"
    min_pop_size = 1

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        variant: str = "reference",
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        self.variant = val.choice("variant", variant, ("reference", "demoting"))
        self.positions = self._uniform(self.pop_size)
        self.leaders = np.zeros((3, self.dim))
        self.leader_costs = np.full(3, math.inf)

    def _ask(self, max_points: int) -> np.ndarray:
        return self.positions[:max_points]  # ``ask`` clips them to the bounds

    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        n = X.shape[0]
        _update_leaders(X, f, self.leaders, self.leader_costs, self.variant == "demoting")
        # the reference clips at evaluation time and moves from the clipped positions
        self.positions[:n] = X
        if n < self.pop_size:
            np.clip(self.positions, self.lower, self.upper, out=self.positions)
        a = 2.0 - self.nit * (2.0 / self.iterations)
        r = self.rng.random((self.pop_size, self.dim, 6))
        _move_pack(self.positions, self.leaders, r, a)

    def _state(self) -> dict[str, Any]:
        return {
            "positions": self.positions,
            "leaders": self.leaders,
            "leader_costs": self.leader_costs,
        }


# The pack's update is a few dozen operations on a (20, 6) array; as numpy calls their
# overhead would dominate the optimizer's cost, so the two steps are compiled.
@nb.njit(cache=True)
def _update_leaders(X, f, L, s, demoting):  # pragma: no cover - compiled
    """Scan the evaluated pack in order and update the leaders (costs s, positions L)."""
    for i in range(f.shape[0]):
        fx = f[i]
        if not fx < s[2]:
            continue  # leader costs stay ordered, so this wolf changes nothing
        if demoting:
            if fx < s[0]:
                s[2] = s[1]
                L[2, :] = L[1, :]
                s[1] = s[0]
                L[1, :] = L[0, :]
                s[0] = fx
                L[0, :] = X[i, :]
            elif fx < s[1]:
                s[2] = s[1]
                L[2, :] = L[1, :]
                s[1] = fx
                L[1, :] = X[i, :]
            else:
                s[2] = fx
                L[2, :] = X[i, :]
        else:  # Mirjalili's GWO.m: three independent tests, no demotion
            if fx < s[0]:
                s[0] = fx
                L[0, :] = X[i, :]
            if s[0] < fx < s[1]:
                s[1] = fx
                L[1, :] = X[i, :]
            if s[0] < fx and s[1] < fx < s[2]:
                s[2] = fx
                L[2, :] = X[i, :]


@nb.njit(cache=True)
def _move_pack(P, L, r, a):  # pragma: no cover - compiled
    """Eqs. (10)-(18) for every wolf and dimension; r[i, j] = r1, r2 for alpha, beta, delta."""
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            x = P[i, j]
            total = 0.0
            for k in range(3):
                A = 2.0 * a * r[i, j, 2 * k] - a
                C = 2.0 * r[i, j, 2 * k + 1]
                total = total + (L[k, j] - A * abs(C * L[k, j] - x))
            P[i, j] = total / 3.0
