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
from ._store import METRIC_COLUMNS, RunRecord, Store, StoreError, StudyRecord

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

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TuningRun:
        """A run from its ``to_dict`` form (as results.json and the store keep it)."""
        from ..optimize import History

        h = d["history"]
        result = OptimizeResult(
            x=np.array([d["best_gains"][n] for n in GAIN_NAMES]),
            fun=d["best_cost"],
            nfev=d["nfev"],
            nit=d["nit"],
            success=not d["interrupted"],
            message=d["message"],
            history=History(best=list(h["best_cost"]), nfev=list(h["nfev"])),
            method=d["method"],
            seed=d["seed"],
            wall_time=d["wall_time_s"],
            status="interrupted" if d["interrupted"] else "finished",
        )
        return cls(
            method=d["method"],
            seed=d["seed"],
            gains=Gains(**d["best_gains"]),
            cost=d["best_cost"],
            metrics=Metrics(**d["metrics"]),
            reference_gains=Gains(**d["reference_gains"]),
            reference_metrics=Metrics(**d["reference_metrics"]),
            result=result,
            touching_bounds=list(d["touching_bounds"]),
            best_max_error_history=list(h["best_max_error"]),
            executor=d["executor"],
            settings=dict(d["settings"]),
            interrupted=d["interrupted"],
        )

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
    store: Store | None = None,
    study: StudyRecord | None = None,
) -> TuningRun:
    """Tune the problem's gains with ``method``; the defaults are the paper's 20 x 100 GWO.

    ``progress`` is called after every iteration. With ``catch_interrupt`` a Ctrl-C ends the
    run after the batch in flight and returns what was found so far (``interrupted=True``).
    With a ``store`` and a ``study``, every batch is committed as it is evaluated, and a run
    the store already holds is resumed: its committed batches are replayed, not evaluated
    again, and a finished run is returned as stored.
    """
    options = dict(options or {})
    if method == "finetune":
        return _fine_tune_run(
            problem, seed=seed, options=options, progress=progress, store=store, study=study
        )
    if method == "nelder-mead" and "x0" not in options:
        options["x0"] = problem.reference_gains.to_array()  # the technician's start point
    cls = check_options(method, {"seed": seed, **options})
    pop_size, opt_budget, n_iter = cls.plan(pop_size, iterations, budget)
    own = not isinstance(executor, Executor)
    ex = make_executor(executor, **(executor_options or {})) if own else executor
    recorder = None
    if store is not None and study is not None:
        settings = _run_settings(problem, method, seed, pop_size, n_iter, opt_budget, options)
        record = store.run(study.id, method, seed, settings)
        if record.state == "finished" and record.result is not None:
            if own:
                ex.close()
            return TuningRun.from_dict(record.result)
        recorder = _RecordingExecutor(ex, problem, store, record)
        if record.state != "running":
            store.set_run_state(record.id, "running")
    best_x: np.ndarray | None = None
    best_e = float("nan")
    history_e: list[float] = []
    t0 = time.perf_counter()

    def on_iteration(r: OptimizeResult) -> None:
        nonlocal best_x, best_e
        if r.x is not None and (best_x is None or not np.array_equal(r.x, best_x)):
            best_x = r.x.copy()
            row = recorder.lookup(best_x) if recorder is not None else None
            best_e = (
                float(row[1])
                if row is not None
                else float(problem.evaluate(best_x[None]).metrics.max_error[0])
            )
        history_e.append(best_e)
        if progress is not None:
            progress(
                Progress(method, seed, r.nfev, opt_budget, r.fun, best_e, time.perf_counter() - t0)
            )

    try:
        result = minimize(
            problem,
            problem.bounds,
            method,
            seed=seed,
            budget=opt_budget,
            pop_size=pop_size,
            vectorized=True,
            executor=ex if recorder is None else recorder,
            callback=on_iteration,
            catch_interrupt=catch_interrupt,
            on_tell=None if recorder is None else recorder.on_tell,
            **options,
        )
    finally:
        if own:
            ex.close()
    if result.x is None:
        raise RuntimeError("the run was interrupted before its first evaluation")
    row = recorder.lookup(result.x) if recorder is not None else None
    if row is None:
        row = problem.evaluate_packed(result.x[None])[0]
    run = TuningRun(
        method=method,
        seed=seed,
        gains=Gains.from_array(result.x),
        cost=float(row[0]),
        metrics=_metrics_from_row(row[1:], problem.reference.T_s1),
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
    if recorder is not None:
        if run.interrupted:
            store.set_run_state(recorder.record.id, "interrupted")
        else:
            store.finish_run(recorder.record.id, run.to_dict())
    return run


def _metrics_from_row(row: np.ndarray, T_s1: float) -> Metrics:
    values = dict(zip(METRIC_COLUMNS, (float(v) for v in row), strict=True))
    values["aborted"] = bool(values["aborted"])
    return Metrics(**values)


def _run_settings(
    problem: TuningProblem,
    method: str,
    seed: int | None,
    pop_size: int,
    iterations: int,
    budget: int,
    options: dict[str, Any],
) -> dict[str, Any]:
    """What makes a run the same run: a stored run resumes only with these unchanged."""
    return {
        "method": method,
        "seed": seed,
        "pop_size": pop_size,
        "iterations": iterations,
        "budget": budget,
        "options": {
            k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
            for k, v in options.items()
        },
        "reference": problem.reference.name,
        "reference_samples": problem.reference.n,
        "bounds": problem.bounds.tolist(),
        "objective": dict(vars(problem.objective)),
        "reference_gains": problem.reference_gains.to_array().tolist(),
        "config_toml": problem.twin.config.to_toml(),
    }


class _RecordingExecutor(Executor):
    """Evaluates new batches (cost and all metrics) and commits them with the checkpoint;
    answers batches the store already holds without evaluating them (a resumed run)."""

    name = "recording"

    def __init__(
        self, inner: Executor, problem: TuningProblem, store: Store, record: RunRecord
    ) -> None:
        self.inner, self.problem, self.store, self.record = inner, problem, store, record
        self.name = inner.name
        self.batches = store.batches(record.id)
        self.checkpoints = store.checkpoints(record.id)
        self.iteration = 0
        self.replayed = 0
        self.evaluated = 0
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self._rows: dict[bytes, np.ndarray] = {}

    def lookup(self, x: np.ndarray) -> np.ndarray | None:
        """[cost, *metrics] of a point this run evaluated or replayed."""
        return self._rows.get(np.asarray(x, dtype=float).tobytes())

    def evaluate(self, fun: Callable, X: np.ndarray) -> np.ndarray:
        it = self.iteration
        stored = self.batches.get(it)
        if stored is not None:
            Xs, costs, metrics = stored
            if Xs.shape != X.shape or not np.array_equal(Xs, X):
                raise StoreError(
                    f"the resumed run asked at iteration {it} for other points than the store "
                    "holds; it was not written by this version with these settings"
                )
            packed = np.column_stack([costs, metrics])
            self.replayed += X.shape[0]
        else:
            packed = np.asarray(self.inner.evaluate(self.problem.evaluate_packed, X))
            self._pending = (X.copy(), packed)
            self.evaluated += X.shape[0]
        for x, row in zip(X, packed, strict=True):
            self._rows[x.tobytes()] = row
        return packed[:, 0]

    def on_tell(self, opt: Any) -> None:
        it = self.iteration
        self.iteration += 1
        state = opt.state_dict()
        if self._pending is not None:
            X, packed = self._pending
            self._pending = None
            self.store.record(self.record.id, it, X, packed[:, 0], packed[:, 1:], state, opt.nfev)
            return
        stored = self.checkpoints.get(it)
        if stored is not None and stored[1] is not None and state is not None:
            if json.loads(json.dumps(state)) != stored[1]:
                raise StoreError(
                    f"the resumed run's optimizer state differs from the "
                    f"checkpoint at iteration {it}; the store was written by "
                    "another version or with other settings"
                )

    def close(self) -> None:
        self.inner.close()


def _fine_tune_run(
    problem: TuningProblem,
    *,
    seed: int | None,
    options: dict[str, Any],
    progress: Callable[[Progress], None] | None,
    store: Store | None = None,
    study: StudyRecord | None = None,
) -> TuningRun:
    """Fine Tune through the same interface: its experiments count as its evaluations.

    With a store, the finished result is stored (FT's experiments are not twin candidates;
    the procedure is short and deterministic, so an interrupted FT simply runs again)."""
    import dataclasses

    from ..finetune import FineTuneSettings, TwinMachine, fine_tune

    allowed = [f.name for f in dataclasses.fields(FineTuneSettings)]
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise ValueError(
            f"finetune has no option {unknown[0]!r}; allowed options: {', '.join(allowed)}"
        )
    settings = FineTuneSettings(**options)
    record = None
    if store is not None and study is not None:
        record = store.run(
            study.id, "finetune", seed, fine_tune_settings(problem.twin.config, seed, options)
        )
        if record.state == "finished" and record.result is not None:
            return TuningRun.from_dict(record.result)
    s = 0 if seed is None else seed
    ft = fine_tune(TwinMachine(problem.twin, seed=s), settings, seed=s)
    run = run_from_fine_tune(problem, ft, seed=seed, options=options, progress=progress)
    if record is not None:
        store.finish_run(record.id, run.to_dict())
    return run


def fine_tune_settings(config: Any, seed: int | None, options: dict[str, Any]) -> dict[str, Any]:
    """What makes a Fine Tune run the same run, for the store."""
    return {
        "method": "finetune",
        "seed": seed,
        "options": dict(options),
        "config_toml": config.to_toml(),
    }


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
