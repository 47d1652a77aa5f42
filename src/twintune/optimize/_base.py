"""The shape every optimizer shares: ask/tell objects, a result, and ``minimize``.

An optimizer proposes a batch of points (``ask() -> (n, d)``), is told their costs
(``tell(X, costs)``) and says when it has to stop (``stop() -> list of reasons``). The budget is
counted in objective evaluations, the same way for every method; an optimizer never asks for
more points than the budget has left, so ``nfev`` never exceeds it.

Optimizers know nothing of the twin: they see a cost function of a batch of points.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .. import _validate as val

__all__ = [
    "Optimizer",
    "OptimizeResult",
    "History",
    "as_bounds",
    "minimize",
    "METHODS",
    "register",
    "make_optimizer",
    "check_options",
]

NAN_POLICIES = ("raise", "worst")


def as_bounds(bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    """Bounds as (lower, upper) arrays from an (d, 2) array-like or a (lower, upper) pair."""
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"bounds must be a (d, 2) array of [low, high] pairs, got {bounds!r}"
        ) from None
    if b.ndim == 2 and b.shape[1] == 2:
        lower, upper = b[:, 0].copy(), b[:, 1].copy()
    elif b.ndim == 2 and b.shape[0] == 2 and b.shape[1] != 2:
        lower, upper = b[0].copy(), b[1].copy()
    else:
        raise ValueError(f"bounds must be a (d, 2) array of [low, high] pairs, got shape {b.shape}")
    if lower.size == 0:
        raise ValueError("bounds must have at least one dimension")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError("bounds must be finite")
    bad = np.flatnonzero(~(lower < upper))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"bounds[{i}] must have low < high, got [{float(lower[i])!r}, {float(upper[i])!r}]"
        )
    return lower, upper


@dataclass
class History:
    """What a run went through, one entry per ask/tell round (iteration).

    ``best`` is the best cost found after each iteration, ``nfev`` the evaluations so far;
    ``X`` and ``costs`` hold every evaluated point when the run was asked to record them.
    """

    best: list[float] = field(default_factory=list)
    nfev: list[int] = field(default_factory=list)
    X: list[np.ndarray] | None = None
    costs: list[np.ndarray] | None = None

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Every evaluated point and its cost, in evaluation order."""
        if self.X is None or self.costs is None:
            raise ValueError("this run did not record its points; use record_points=True")
        if not self.X:
            return np.empty((0, 0)), np.empty(0)
        return np.vstack(self.X), np.concatenate(self.costs)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"best": list(self.best), "nfev": list(self.nfev)}
        if self.X is not None and self.costs is not None:
            X, f = self.points()
            out["X"] = X.tolist()
            out["costs"] = f.tolist()
        return out


@dataclass
class OptimizeResult:
    """The outcome of a run, as ``scipy.optimize.OptimizeResult`` names it.

    Attributes: ``x`` best point, ``fun`` its cost, ``nfev`` evaluations, ``nit`` ask/tell
    rounds, ``success`` (the run ended for a planned reason: budget or convergence),
    ``status`` ('finished', 'running', 'callback' or 'interrupted'), ``message``, ``history``,
    ``method``, ``seed``, ``wall_time`` (s), ``stop_reasons``.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    success: bool
    message: str
    history: History
    method: str
    seed: Any = None
    wall_time: float = 0.0
    stop_reasons: list[str] = field(default_factory=list)
    status: str = "finished"

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "status": self.status,
            "seed": self.seed,
            "x": None if self.x is None else np.asarray(self.x).tolist(),
            "fun": self.fun,
            "nfev": self.nfev,
            "nit": self.nit,
            "success": self.success,
            "message": self.message,
            "wall_time": self.wall_time,
            "stop_reasons": list(self.stop_reasons),
            "history": self.history.to_dict(),
        }


class Optimizer(ABC):
    """Base of the ask/tell optimizers.

    Parameters
    ----------
    bounds : (d, 2) array-like
        Box of the search; every asked point lies inside it.
    seed : int, numpy.random.Generator or None
        All randomness comes from ``numpy.random.default_rng(seed)``; the same seed gives
        the same run, bit for bit.
    pop_size : int
        Points per ask (the population); methods that evaluate one point at a time ignore it.
    iterations, budget : int, optional
        The length of the run: ``iterations`` ask/tell rounds of ``pop_size`` points, or a
        ``budget`` of evaluations (the last round is cut short to meet it exactly). Give at
        most one; when both are given they must agree.
    nan_policy : {'raise', 'worst'}
        What a NaN cost means: an error (default), or the worst possible cost (+inf).
    """

    method: ClassVar[str] = ""
    default_pop_size: ClassVar[int] = 20
    min_pop_size: ClassVar[int] = 1
    default_iterations: ClassVar[int] = 100

    def __init__(
        self,
        bounds: Any,
        *,
        seed: Any = None,
        pop_size: int | None = None,
        iterations: int | None = None,
        budget: int | None = None,
        nan_policy: str = "raise",
    ) -> None:
        self.lower, self.upper = as_bounds(bounds)
        self.dim = int(self.lower.size)
        self.pop_size, self.budget, self.iterations = self.plan(pop_size, iterations, budget)
        self.nan_policy = val.choice("nan_policy", nan_policy, NAN_POLICIES)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.nfev = 0
        self.nit = 0
        self.best_x: np.ndarray | None = None
        self.best_f = math.inf
        self.n_nan = 0
        self.history = History()
        self._pending: np.ndarray | None = None

    @classmethod
    def plan(
        cls, pop_size: int | None = None, iterations: int | None = None, budget: int | None = None
    ) -> tuple[int, int, int]:
        """(pop_size, budget, iterations) of a run, from the settings given and the defaults."""
        pop = cls.default_pop_size if pop_size is None else pop_size
        pop = val.integer("pop_size", pop, low=cls.min_pop_size)
        if iterations is not None:
            iterations = val.integer("iterations", iterations, low=1)
        if budget is not None:
            budget = val.integer("budget", budget, low=1)
        if budget is None:
            iterations = cls.default_iterations if iterations is None else iterations
            return pop, iterations * pop, iterations
        if iterations is not None and iterations * pop != budget:
            raise ValueError(
                f"budget ({budget}) must equal pop_size * iterations "
                f"({pop} * {iterations} = {pop * iterations}); give one of them"
            )
        return pop, budget, math.ceil(budget / pop)

    # --- the protocol --------------------------------------------------------------------
    @property
    def remaining(self) -> int:
        """Evaluations the budget has left."""
        return self.budget - self.nfev

    def ask(self) -> np.ndarray:
        """The next batch of points, (n, d) with 1 <= n <= ``remaining``, inside the bounds."""
        if self._pending is not None:
            raise RuntimeError("ask() was called twice; tell() the costs of the last batch first")
        reasons = self.stop()
        if reasons:
            raise RuntimeError(f"the optimizer has stopped: {'; '.join(reasons)}")
        X = np.array(self._ask(self.remaining), dtype=float)
        if X.ndim != 2 or X.shape[1] != self.dim or not 1 <= X.shape[0] <= self.remaining:
            raise AssertionError(f"{type(self).__name__}._ask returned shape {X.shape}")
        np.clip(X, self.lower, self.upper, out=X)
        self._pending = X
        return X.copy()

    def tell(self, X: Any, costs: Any) -> None:
        """The costs of the points the last ``ask()`` returned."""
        if self._pending is None:
            raise RuntimeError("tell() needs a batch from ask() first")
        X = np.asarray(X, dtype=float)
        if X.shape != self._pending.shape or not np.array_equal(X, self._pending):
            raise ValueError("tell() must be given the points the last ask() returned")
        f = self._check_costs(costs, X.shape[0])
        self._pending = None
        self.nfev += f.size
        i = int(np.argmin(f))
        if f[i] < self.best_f:
            self.best_f = float(f[i])
            self.best_x = X[i].copy()
        self._tell(X, f)
        self.nit += 1
        self.history.best.append(self.best_f)
        self.history.nfev.append(self.nfev)
        if self.history.X is not None and self.history.costs is not None:
            self.history.X.append(X.copy())
            self.history.costs.append(f.copy())

    def _check_costs(self, costs: Any, n: int) -> np.ndarray:
        try:
            f = np.asarray(costs, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"the objective must return numbers, got {costs!r:.80}") from None
        if f.ndim == 2 and f.shape[1] == 1:
            f = f[:, 0]
        if f.shape != (n,):
            raise ValueError(
                f"the objective returned shape {f.shape} for a batch of {n} points; expected ({n},)"
            )
        nan = np.isnan(f)
        if nan.any():
            if self.nan_policy == "raise":
                raise ValueError(
                    f"the objective returned NaN for {int(nan.sum())} of {n} points; return a "
                    "finite penalty instead, or use nan_policy='worst' to treat NaN as +inf"
                )
            self.n_nan += int(nan.sum())
            f = np.where(nan, math.inf, f)
        return f.copy()

    def stop(self) -> list[str]:
        """The reasons that fired (empty while the run should go on)."""
        reasons = []
        if self.nfev >= self.budget:
            reasons.append(f"budget of {self.budget} evaluations used")
        reasons += self._stop_reasons()
        return reasons

    def result(
        self, wall_time: float = 0.0, interrupted: str | None = None, status: str | None = None
    ) -> OptimizeResult:
        """The run so far; ``interrupted`` names why it ended early, if it did."""
        reasons = [interrupted] if interrupted else self.stop()
        if status is None:
            status = "finished" if reasons else "running"
        message = "; ".join(reasons) if reasons else "not finished"
        if self.n_nan:
            message += f"; {self.n_nan} NaN costs treated as +inf"
        return OptimizeResult(
            x=None if self.best_x is None else self.best_x.copy(),
            fun=self.best_f,
            nfev=self.nfev,
            nit=self.nit,
            success=bool(reasons) and interrupted is None,
            message=message,
            history=self.history,
            method=self.method,
            seed=self.seed if not isinstance(self.seed, np.random.Generator) else None,
            wall_time=wall_time,
            stop_reasons=reasons,
            status=status,
        )

    def state_dict(self) -> dict[str, Any] | None:
        """The optimizer's full state after the last ``tell`` (JSON-ready), for checkpoints.

        None for methods whose state lives inside a wrapped library; their runs are resumed
        by replaying them from the seed.
        """
        state = self._state()
        if state is None:
            return None
        common = {
            "nfev": self.nfev,
            "nit": self.nit,
            "best_f": self.best_f,
            "best_x": None if self.best_x is None else self.best_x.tolist(),
            "rng": self.rng.bit_generator.state,
        }
        return common | {
            k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in state.items()
        }

    def _state(self) -> dict[str, Any] | None:
        """The method's own state variables; None where a library holds them."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release what the optimizer holds (threads of wrapped libraries)."""

    # --- what a method implements --------------------------------------------------------
    @abstractmethod
    def _ask(self, max_points: int) -> np.ndarray:
        """Propose at most ``max_points`` points."""

    @abstractmethod
    def _tell(self, X: np.ndarray, f: np.ndarray) -> None:
        """Take the costs (NaN already handled) of the points of the last ``_ask``."""

    def _stop_reasons(self) -> list[str]:
        """Method-specific reasons to stop (convergence)."""
        return []

    # --- helpers for subclasses ---------------------------------------------------------
    def _uniform(self, n: int) -> np.ndarray:
        """n points uniform in the box (one ``rng.random`` call, C order)."""
        return self.lower + self.rng.random((n, self.dim)) * (self.upper - self.lower)

    def _to_unit(self, X: np.ndarray) -> np.ndarray:
        return (X - self.lower) / (self.upper - self.lower)

    def _from_unit(self, U: np.ndarray) -> np.ndarray:
        return self.lower + U * (self.upper - self.lower)


METHODS: dict[str, type[Optimizer]] = {}


def register(cls: type[Optimizer]) -> type[Optimizer]:
    METHODS[cls.method] = cls
    return cls


def check_options(method: str, options: dict[str, Any]) -> type[Optimizer]:
    """The optimizer class of ``method``, after checking that it takes every option named."""
    import inspect

    if method not in METHODS:
        raise ValueError(
            f"method must be one of {', '.join(repr(m) for m in METHODS)}, got {method!r}"
        )
    cls = METHODS[method]
    params = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "bounds")]
    unknown = [k for k in options if k not in params]
    if unknown:
        raise ValueError(
            f"{method} has no option {unknown[0]!r}; allowed options: {', '.join(params)}"
        )
    return cls


def make_optimizer(method: str, bounds: Any, **kwargs: Any) -> Optimizer:
    """An optimizer by method name; unknown options are errors that list the allowed ones."""
    return check_options(method, kwargs)(bounds, **kwargs)


def _as_batch_fun(fun: Callable, vectorized: bool) -> Callable[[np.ndarray], np.ndarray]:
    if vectorized:
        return fun

    def batch(X: np.ndarray) -> np.ndarray:
        out = []
        for x in X:
            v = fun(x)
            try:
                out.append(float(v))
            except (TypeError, ValueError):
                raise ValueError(
                    f"the objective must return one number per point, got {v!r:.80}"
                ) from None
        return np.array(out)

    return batch


def minimize(
    fun: Callable,
    bounds: Any,
    method: str = "gwo",
    *,
    seed: Any = None,
    budget: int | None = None,
    pop_size: int | None = None,
    iterations: int | None = None,
    vectorized: bool = False,
    executor: Any = None,
    callback: Callable[[OptimizeResult], Any] | None = None,
    record_points: bool = False,
    nan_policy: str = "raise",
    catch_interrupt: bool = False,
    on_tell: Callable[[Optimizer], None] | None = None,
    **options: Any,
) -> OptimizeResult:
    """Minimize ``fun`` over the box ``bounds`` with one of the methods in ``METHODS``.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> float`` for one point, or with ``vectorized=True`` ``fun(X) -> (n,)`` for
        an (n, d) batch.
    bounds : (d, 2) array-like
    method : str
        'gwo', 'pso', 'de', 'cmaes', 'random', 'nelder-mead' (see ``METHODS``).
    seed, budget, pop_size, iterations, nan_policy
        As for ``Optimizer``; default length: ``pop_size`` x 100 iterations.
    executor : str or Executor, optional
        Where the batches run: 'local' (default, in this process), 'processes', 'dask', 'ray',
        or an ``Executor``. The result for a given seed does not depend on it.
    callback : callable, optional
        ``callback(intermediate_result)`` after each iteration; returning True (or raising
        ``StopIteration``) stops the run.
    record_points : bool
        Keep every evaluated point and cost in ``result.history``.
    catch_interrupt : bool
        Turn a Ctrl-C (KeyboardInterrupt) into the end of the run: the batch in flight is
        dropped and the result so far returned with ``status='interrupted'``.
    on_tell : callable, optional
        ``on_tell(optimizer)`` after every tell, before the callback (checkpoints use it).
    **options
        Method-specific settings (e.g. ``variant`` for GWO); unknown names are errors.

    Returns
    -------
    OptimizeResult
    """
    from .executors import make_executor

    opt = make_optimizer(
        method,
        bounds,
        seed=seed,
        budget=budget,
        pop_size=pop_size,
        iterations=iterations,
        nan_policy=nan_policy,
        **options,
    )
    if record_points:
        opt.history.X, opt.history.costs = [], []
    batch_fun = _as_batch_fun(fun, vectorized)
    own_executor = not hasattr(executor, "evaluate")
    ex = make_executor(executor) if own_executor else executor
    t0 = time.perf_counter()
    interrupted = status = None
    try:
        while not opt.stop():
            X = opt.ask()
            opt.tell(X, ex.evaluate(batch_fun, X))
            if on_tell is not None:
                on_tell(opt)
            if callback is not None:
                try:
                    stop = callback(opt.result(time.perf_counter() - t0))
                except StopIteration:
                    stop = True
                if stop:
                    interrupted, status = "stopped by the callback", "callback"
                    break
    except KeyboardInterrupt:
        if not catch_interrupt:
            raise
        interrupted, status = "interrupted by the user (Ctrl-C)", "interrupted"
    finally:
        opt.close()
        if own_executor:
            ex.close()
    return opt.result(time.perf_counter() - t0, interrupted, status)
