"""One tuning run of one method on the twin: the optimizer, the executor and the problem tied
together, with progress reports and a result that can be written as results.json."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..metrics import Metrics
from ..optimize import OptimizeResult, check_options, minimize
from ..optimize.executors import Executor, make_executor
from ..tuning import TuningProblem
from ..twin import GAIN_NAMES, GAIN_UNITS, Gains

__all__ = ["TuningRun", "Progress", "tune", "improvement", "write_results"]


@dataclass(frozen=True)
class Progress:
    """What a run reports after each iteration."""

    method: str
    seed: int | None
    nfev: int
    budget: int
    best_cost: float
    best_max_error: float  # m, of the best point so far (re-simulated when it changes)
    elapsed: float


def improvement(new: float, old: float) -> float:
    """Improvement of ``new`` over ``old`` in percent (positive = smaller = better)."""
    return 100.0 * (old - new) / old if old else float("nan")


@dataclass
class TuningRun:
    """The outcome of ``tune``: the optimizer's result and the twin's view of its best point."""

    method: str
    seed: int | None
    gains: Gains
    cost: float
    metrics: Metrics
    reference_gains: Gains
    reference_metrics: Metrics
    result: OptimizeResult
    touching_bounds: list[str]
    best_max_error_history: list[float]
    executor: str
    settings: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def improvements(self) -> dict[str, float]:
        """Improvement over the reference gains in percent, as the paper reports it."""
        return {
            k: improvement(getattr(self.metrics, k), getattr(self.reference_metrics, k))
            for k in ("max_error", "itae", "iau")
        }

    def to_dict(self) -> dict[str, Any]:
        r = self.result
        return {
            "method": self.method,
            "seed": self.seed,
            "settings": self.settings,
            "executor": self.executor,
            "interrupted": self.interrupted,
            "message": r.message,
            "best_gains": {n: getattr(self.gains, n) for n in GAIN_NAMES},
            "gain_units": dict(zip(GAIN_NAMES, GAIN_UNITS, strict=True)),
            "best_cost": self.cost,
            "metrics": self.metrics.to_dict(),
            "reference_gains": {n: getattr(self.reference_gains, n) for n in GAIN_NAMES},
            "reference_metrics": self.reference_metrics.to_dict(),
            "improvement_percent": self.improvements,
            "touching_bounds": self.touching_bounds,
            "nfev": r.nfev,
            "nit": r.nit,
            "wall_time_s": r.wall_time,
            "evaluations_per_s": r.nfev / r.wall_time if r.wall_time > 0 else None,
            "history": {
                "best_cost": r.history.best,
                "nfev": r.history.nfev,
                "best_max_error": self.best_max_error_history,
            },
        }


def tune(
    problem: TuningProblem,
    method: str = "gwo",
    *,
    seed: int | None = 1,
    pop_size: int | None = None,
    iterations: int | None = None,
    budget: int | None = None,
    executor: str | Executor | None = None,
    executor_options: dict[str, Any] | None = None,
    options: dict[str, Any] | None = None,
    progress: Callable[[Progress], None] | None = None,
    catch_interrupt: bool = False,
) -> TuningRun:
    """Tune the problem's gains with ``method``; the defaults are the paper's 20 x 100 GWO.

    ``progress`` is called after every iteration. With ``catch_interrupt`` a Ctrl-C ends the
    run after the batch in flight and returns what was found so far (``interrupted=True``).
    """
    options = dict(options or {})
    if method == "finetune":
        return _fine_tune_run(problem, seed=seed, options=options, progress=progress)
    if method == "nelder-mead" and "x0" not in options:
        options["x0"] = problem.reference_gains.to_array()  # the technician's start point
    own = not isinstance(executor, Executor)
    ex = make_executor(executor, **(executor_options or {})) if own else executor
    best_x: np.ndarray | None = None
    best_e = float("nan")
    history_e: list[float] = []
    t0 = time.perf_counter()

    def on_iteration(r: OptimizeResult) -> None:
        nonlocal best_x, best_e
        if r.x is not None and (best_x is None or not np.array_equal(r.x, best_x)):
            best_x = r.x.copy()
            best_e = float(problem.evaluate(best_x[None]).metrics.max_error[0])
        history_e.append(best_e)
        if progress is not None:
            progress(
                Progress(method, seed, r.nfev, opt_budget, r.fun, best_e, time.perf_counter() - t0)
            )

    cls = check_options(method, {"seed": seed, **options})
    pop_size, opt_budget, n_iter = cls.plan(pop_size, iterations, budget)
    try:
        result = minimize(
            problem,
            problem.bounds,
            method,
            seed=seed,
            budget=opt_budget,
            pop_size=pop_size,
            vectorized=True,
            executor=ex,
            callback=on_iteration,
            catch_interrupt=catch_interrupt,
            **options,
        )
    finally:
        if own:
            ex.close()
    if result.x is None:
        raise RuntimeError("the run was interrupted before its first evaluation")
    best = problem.evaluate(result.x[None])
    return TuningRun(
        method=method,
        seed=seed,
        gains=Gains.from_array(result.x),
        cost=float(best.costs[0]),
        metrics=best.metrics[0],
        reference_gains=problem.reference_gains,
        reference_metrics=problem.reference_metrics,
        result=result,
        touching_bounds=problem.touching_bounds(result.x),
        best_max_error_history=history_e,
        executor=ex.name,
        settings={
            "pop_size": pop_size,
            "iterations": n_iter,
            "budget": opt_budget,
            "options": {
                k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                for k, v in options.items()
            },
            "reference": problem.reference.name,
            "reference_duration_s": problem.reference.duration,
            "bounds": problem.bounds.tolist(),
            "objective": vars(problem.objective) | {},
            "config_toml": problem.twin.config.to_toml(),
            "twintune_version": __version__,
            "python": platform.python_version(),
        },
        interrupted=result.status == "interrupted",
    )


def _fine_tune_run(
    problem: TuningProblem,
    *,
    seed: int | None,
    options: dict[str, Any],
    progress: Callable[[Progress], None] | None,
) -> TuningRun:
    """Fine Tune through the same interface: its experiments count as its evaluations."""
    import dataclasses

    from ..finetune import FineTuneSettings, TwinMachine, fine_tune

    allowed = [f.name for f in dataclasses.fields(FineTuneSettings)]
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise ValueError(
            f"finetune has no option {unknown[0]!r}; allowed options: {', '.join(allowed)}"
        )
    settings = FineTuneSettings(**options)
    s = 0 if seed is None else seed
    ft = fine_tune(TwinMachine(problem.twin, seed=s), settings, seed=s)
    return run_from_fine_tune(problem, ft, seed=seed, options=options, progress=progress)


def run_from_fine_tune(
    problem: TuningProblem,
    ft: Any,
    *,
    seed: int | None,
    options: dict[str, Any] | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> TuningRun:
    """A Fine Tune result as a ``TuningRun``: its experiments count as its evaluations."""
    from ..optimize import History

    x = ft.gains.to_array()
    best = problem.evaluate(x[None])
    cost = float(best.costs[0])
    result = OptimizeResult(
        x=x,
        fun=cost,
        nfev=ft.experiments,
        nit=len(ft.steps),
        success=True,
        message=f"fine tune finished: {ft.experiments} experiments",
        history=History(best=[cost], nfev=[ft.experiments]),
        method="finetune",
        seed=seed,
        wall_time=ft.wall_time,
        stop_reasons=["procedure finished"],
    )
    e = float(best.metrics.max_error[0])
    if progress is not None:
        progress(Progress("finetune", seed, ft.experiments, ft.experiments, cost, e, ft.wall_time))
    return TuningRun(
        method="finetune",
        seed=seed,
        gains=ft.gains,
        cost=cost,
        metrics=best.metrics[0],
        reference_gains=problem.reference_gains,
        reference_metrics=problem.reference_metrics,
        result=result,
        touching_bounds=problem.touching_bounds(x),
        best_max_error_history=[e],
        executor="local",
        settings={"procedure": ft.to_dict(), "options": dict(options or {})},
    )


def write_results(run: TuningRun, out_dir: str | Path) -> Path:
    """Write results.json into ``out_dir`` (created if needed) and return its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(run.to_dict(), indent=2, default=_json_default), encoding="utf-8")
    tmp.replace(path)  # never leave a half-written file behind
    return path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot write {type(o).__name__} to JSON")
