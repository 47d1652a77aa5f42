"""Latin-hypercube random search: the baseline every method must beat."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import qmc

from ._base import Optimizer, register

__all__ = ["RandomSearch"]


@register
class RandomSearch(Optimizer):
    """The whole budget as one Latin hypercube (``scipy.stats.qmc``), asked in batches.

    Parameters
    ----------
    scramble : bool
        Randomise the points inside their strata (True) or use the strata centres.
    """

    method = "random"

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        scramble: bool = True,
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        engine = qmc.LatinHypercube(d=self.dim, scramble=bool(scramble), rng=self.rng)
        self._points = self._from_unit(engine.random(self.budget))

    def _ask(self, max_points: int) -> np.ndarray:
        return self._points[self.nfev : self.nfev + min(self.pop_size, max_points)]

    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        pass

    def _state(self) -> dict[str, Any]:
        return {}
