"""Peers from well-kept libraries behind the ask/tell interface.

- ``DifferentialEvolution``: ``scipy.optimize.differential_evolution`` through its
  ``vectorized`` hook (one generation per batch);
- ``NelderMead``: ``scipy.optimize.minimize(method='Nelder-Mead')`` from a start point;
- ``CMAES``: pycma's own ask/tell.

scipy's solvers call the objective themselves. To give them the ask/tell shape (and thereby the
executors, the budget accounting and the study store), each runs in a worker thread whose
objective hands the batch to ``ask()`` and waits for ``tell()``: an inversion of control that
changes nothing in the library's algorithm. The library sees a deterministic sequence of costs,
so a seed still fixes the run. When the budget runs out mid-generation, the last batch is cut
to what is left and the library is stopped.

All three search the unit cube (each bound mapped to [0, 1]) so that parameters of very
different scales, as the gains are, get the same step sizes.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from .. import _validate as val
from ._base import Optimizer, register

__all__ = ["DifferentialEvolution", "NelderMead", "CMAES"]


class _Stop(Exception):
    """Raised inside the library's thread to end its run."""


class _InvertedLibrary:
    """Runs ``run(objective)`` in a thread; the objective's calls become ask/tell rounds."""

    def __init__(self, run: Callable[[Callable[[np.ndarray], np.ndarray]], Any]) -> None:
        self._run = run
        self._requests: queue.Queue = queue.Queue(maxsize=1)
        self._replies: queue.Queue = queue.Queue(maxsize=1)
        self._thread: threading.Thread | None = None
        self.finished = False
        self.outcome: Any = None

    def _objective(self, X: np.ndarray) -> np.ndarray:
        self._requests.put(("batch", X))
        kind, f = self._replies.get()
        if kind == "stop":
            raise _Stop
        return f

    def _main(self) -> None:
        try:
            out = self._run(self._objective)
            self._requests.put(("done", out))
        except _Stop:
            self._requests.put(("done", None))
        except BaseException as exc:  # handed to the caller's thread, never swallowed
            self._requests.put(("error", exc))

    def next_batch(self) -> np.ndarray | None:
        """The library's next batch, or None when it has finished on its own."""
        if self.finished:
            return None
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._main, daemon=True, name="twintune-wrapped-optimizer"
            )
            self._thread.start()
        kind, payload = self._requests.get()
        if kind == "batch":
            return payload
        self.finished = True
        if kind == "error":
            raise payload
        self.outcome = payload
        return None

    def reply(self, f: np.ndarray) -> None:
        self._replies.put(("costs", f))

    def close(self) -> None:
        if self._thread is not None and self._thread.is_alive() and not self.finished:
            self._replies.put(("stop", None))
            while True:  # drain until the thread reports it has ended
                kind, _ = self._requests.get()
                if kind != "batch":
                    break
                self._replies.put(("stop", None))
            self._thread.join(timeout=10)
        self.finished = True


class _LibraryOptimizer(Optimizer):
    """An optimizer whose batches come from a library running in a thread.

    The library's next batch is fetched ahead (``_fetch``), which is how ``stop()`` learns that
    the library has finished on its own (converged) before anything more is asked.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._lib = _InvertedLibrary(self._run_library)
        self._next: np.ndarray | None = None  # the library's next batch, unit cube
        self._asked = 0  # size of the batch the library asked for last

    def _run_library(self, objective: Callable[[np.ndarray], np.ndarray]) -> Any:
        raise NotImplementedError

    def _fetch(self) -> None:
        if self._next is None and not self._lib.finished:
            batch = self._lib.next_batch()
            self._next = None if batch is None else np.atleast_2d(np.asarray(batch, float))

    def _ask(self, max_points: int) -> np.ndarray:
        self._fetch()
        assert self._next is not None  # stop() has checked that the library goes on
        U, self._next = self._next, None
        self._asked = U.shape[0]
        return self._from_unit(np.clip(U, 0.0, 1.0))[:max_points]

    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        if X.shape[0] < self._asked:
            self._lib.close()  # the budget cut the batch short: the run ends here
        else:
            self._lib.reply(f)

    def _stop_reasons(self) -> list[str]:
        if self.nfev >= self.budget:
            return []
        self._fetch()
        if self._lib.finished:
            message = getattr(self._lib.outcome, "message", "finished")
            return [f"{self.method} converged: {message}"]
        return []

    def close(self) -> None:
        self._lib.close()


@register
class DifferentialEvolution(_LibraryOptimizer):
    """``scipy.optimize.differential_evolution``, one generation per batch.

    The population is exactly ``pop_size`` points (a Latin hypercube drawn from the seed), the
    generation is evaluated as one batch (``vectorized=True``, ``updating='deferred'``), and
    no local polish is run. Early stopping by scipy's ``tol``/``atol`` is off by default so
    that every method spends the same budget.

    Parameters
    ----------
    strategy, mutation, recombination, tol, atol
        As in scipy (defaults 'best1bin', (0.5, 1), 0.7, 0, 0).
    """

    method = "de"
    min_pop_size = 5

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        strategy: str = "best1bin",
        mutation: Any = (0.5, 1.0),
        recombination: float = 0.7,
        tol: float = 0.0,
        atol: float = 0.0,
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        self.strategy = strategy
        self.mutation = mutation
        self.recombination = val.real("recombination", recombination, low=0.0, high=1.0)
        self.tol = val.real("tol", tol, low=0.0)
        self.atol = val.real("atol", atol, low=0.0)
        from scipy.stats import qmc

        self._init = qmc.LatinHypercube(d=self.dim, rng=self.rng).random(self.pop_size)

    def _run_library(self, objective):
        from scipy.optimize import differential_evolution

        def fun(U_T: np.ndarray) -> np.ndarray:  # scipy passes (d, S)
            return objective(U_T.T)

        return differential_evolution(
            fun,
            [(0.0, 1.0)] * self.dim,
            strategy=self.strategy,
            maxiter=10**9,
            popsize=1,
            tol=self.tol,
            atol=self.atol,
            mutation=self.mutation,
            recombination=self.recombination,
            rng=self.rng,
            polish=False,
            init=self._init,
            updating="deferred",
            vectorized=True,
            workers=1,
        )


@register
class NelderMead(_LibraryOptimizer):
    """``scipy.optimize.minimize(method='Nelder-Mead')`` with bounds, one point per batch.

    Parameters
    ----------
    x0 : array-like, optional
        Start point in the problem's units (default: the centre of the box).
    initial_step : float
        Edge of the initial simplex as a fraction of each bound's width (0.1).
    adaptive : bool
        scipy's dimension-adapted coefficients (Gao & Han).
    xatol, fatol : float
        scipy's convergence tolerances, in unit-cube coordinates and cost (1e-6, 1e-9).
    """

    method = "nelder-mead"
    default_pop_size = 1

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        x0: Any = None,
        initial_step: float = 0.1,
        adaptive: bool = False,
        xatol: float = 1e-6,
        fatol: float = 1e-9,
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=1 if pop_size is None else pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        if x0 is None:
            self.x0 = np.full(self.dim, 0.5)
        else:
            x = np.asarray(x0, dtype=float).ravel()
            if x.shape != (self.dim,) or not np.all(np.isfinite(x)):
                raise ValueError(f"x0 must be {self.dim} finite numbers, got {x0!r}")
            if np.any(x < self.lower) or np.any(x > self.upper):
                raise ValueError(f"x0 must lie inside the bounds, got {x.tolist()}")
            self.x0 = self._to_unit(x)
        self.initial_step = val.real("initial_step", initial_step, low=0.0, low_open=True, high=1.0)
        self.adaptive = bool(adaptive)
        self.xatol = val.real("xatol", xatol, low=0.0)
        self.fatol = val.real("fatol", fatol, low=0.0)

    def _run_library(self, objective):
        from scipy.optimize import minimize

        simplex = np.tile(self.x0, (self.dim + 1, 1))
        for i in range(self.dim):
            step = self.initial_step if self.x0[i] + self.initial_step <= 1 else -self.initial_step
            simplex[i + 1, i] += step
        return minimize(
            lambda u: float(objective(u[None, :])[0]),
            self.x0,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * self.dim,
            options={
                "initial_simplex": simplex,
                "maxfev": 10**9,
                "maxiter": 10**9,
                "adaptive": self.adaptive,
                "xatol": self.xatol,
                "fatol": self.fatol,
            },
        )


@register
class CMAES(Optimizer):
    """CMA-ES through pycma's ask/tell (``cma.CMAEvolutionStrategy``), on the unit cube.

    pycma's global seeding is not used: its normal deviates come from this optimizer's
    generator (pycma's ``randn`` option), so the run is fixed by ``seed`` and leaves
    ``numpy.random``'s global state alone.

    Parameters
    ----------
    x0 : array-like, optional
        Initial mean in the problem's units (default: the centre of the box).
    sigma0 : float
        Initial step size in unit-cube coordinates (0.3).
    """

    method = "cmaes"
    min_pop_size = 2

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
        x0: Any = None,
        sigma0: float = 0.3,
    ) -> None:
        super().__init__(
            bounds,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            nan_policy=nan_policy,
        )
        if self.dim < 2:
            raise ValueError(
                "cmaes needs at least 2 dimensions (pycma does not search a line); "
                "use 'nelder-mead' or 'de' for one parameter"
            )
        import cma

        m0 = np.full(self.dim, 0.5) if x0 is None else self._to_unit(np.asarray(x0, float))
        if m0.shape != (self.dim,) or np.any(m0 < 0) or np.any(m0 > 1):
            raise ValueError(f"x0 must be {self.dim} numbers inside the bounds, got {x0!r}")
        self.sigma0 = val.real("sigma0", sigma0, low=0.0, low_open=True)
        rng = self.rng
        opts = {
            "bounds": [0.0, 1.0],
            "popsize": self.pop_size,
            "seed": np.nan,  # pycma: do not touch numpy's global generator
            "randn": lambda *shape: rng.standard_normal(shape),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxfevals": np.inf,
            "maxiter": np.inf,
        }
        self.es = cma.CMAEvolutionStrategy(m0, self.sigma0, opts)
        self._solutions: list[np.ndarray] | None = None

    def _ask(self, max_points: int) -> np.ndarray:
        self._solutions = self.es.ask()
        U = np.clip(np.array(self._solutions), 0.0, 1.0)
        return self._from_unit(U)[:max_points]

    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        assert self._solutions is not None
        if X.shape[0] == len(self._solutions):  # a generation cut short by the budget ends it
            self.es.tell(self._solutions, np.where(np.isfinite(f), f, np.finfo(float).max).tolist())
        self._solutions = None

    def _stop_reasons(self) -> list[str]:
        return [f"cmaes: {k}" for k in self.es.stop()] if self.nit else []
