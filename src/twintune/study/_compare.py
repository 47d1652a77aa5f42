"""The study of the paper's Section V: Fine Tune against GWO and its peers, on the twin and on
the "machine", with every index, the computing cost, and statistics over seeds.

``compare`` runs Fine Tune first (its gains are the reference of the constraints: the tuned
gains must not lose accuracy, ITAE, or spend more effort, IAU, than FT by more than the
margins), then every optimizer at the same budget of twin evaluations, for each seed. Every
tuned vector is then simulated again on the twin and on the machine (``machine_config``).
The result, ``Comparison``, writes results.json and traces.npz; ``twintune.report`` renders
the figures, summary.md and report.html from those two files alone.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from .. import __version__
from ..metrics import Metrics
from ..references import Reference, default
from ..tuning import Objective, TuningProblem
from ..twin import GAIN_NAMES, Gains, Twin, TwinConfig
from ._machine import MachineDeviation, machine_config
from ._measured import MeasuredRun
from ._tune import TuningRun, fine_tune_settings, improvement, run_from_fine_tune, tune

__all__ = ["MethodRun", "Comparison", "compare", "PAPER", "INDICES"]

INDICES = ("max_error", "itae", "iau")
# What the paper reports (Section V): improvements of GWO over FT in percent, and run times.
PAPER = {
    "twin": {"max_error": 66.4},
    "machine": {"max_error": 18.0, "itae": 16.0, "iau": 2.42},
    "wall_time_s": {"finetune": 14.4e3, "gwo": 9.75e3},
}


@dataclass
class MethodRun:
    """One method with one seed: its gains and what they give on the twin and the machine."""

    method: str
    seed: int
    gains: Gains
    twin: Metrics
    machine: Metrics
    cost: float
    nfev: int
    wall_time: float
    history_nfev: list[int]
    history_max_error: list[float]
    touching_bounds: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "seed": self.seed,
            "gains": {n: getattr(self.gains, n) for n in GAIN_NAMES},
            "twin": self.twin.to_dict(),
            "machine": self.machine.to_dict(),
            "cost": self.cost,
            "nfev": self.nfev,
            "wall_time_s": self.wall_time,
            "history": {"nfev": self.history_nfev, "best_max_error": self.history_max_error},
            "touching_bounds": self.touching_bounds,
        }


@dataclass
class Comparison:
    """Everything a study produced; ``to_dict`` is results.json."""

    runs: list[MethodRun]
    methods: list[str]
    seeds: list[int]
    budget: int
    reference: Reference
    config: TwinConfig
    deviation: MachineDeviation
    objective: Objective
    constraint_gains: Gains
    constraint_source: str
    interrupted: bool
    wall_time: float
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    measured: dict[str, MeasuredRun] = field(default_factory=dict)

    def runs_of(self, method: str) -> list[MethodRun]:
        return [r for r in self.runs if r.method == method]

    def summary(self) -> dict[str, Any]:
        """Per method and plant: median, quartiles, min and max of each index."""
        out: dict[str, Any] = {}
        for method in self.methods:
            runs = self.runs_of(method)
            if not runs:
                continue
            entry: dict[str, Any] = {
                "n": len(runs),
                "nfev_median": float(np.median([r.nfev for r in runs])),
                "wall_time_median_s": float(np.median([r.wall_time for r in runs])),
            }
            for plant in ("twin", "machine"):
                entry[plant] = {}
                for k in INDICES:
                    v = np.array([getattr(getattr(r, plant), k) for r in runs])
                    q1, med, q3 = np.percentile(v, [25, 50, 75])
                    entry[plant][k] = {
                        "median": float(med),
                        "q1": float(q1),
                        "q3": float(q3),
                        "min": float(v.min()),
                        "max": float(v.max()),
                    }
            out[method] = entry
        return out

    def improvements_over_ft(self) -> dict[str, Any]:
        """Improvement of each method's median over Fine Tune's median, in percent."""
        s = self.summary()
        if "finetune" not in s:
            return {}
        ft = s["finetune"]
        return {
            m: {
                plant: {
                    k: improvement(e[plant][k]["median"], ft[plant][k]["median"]) for k in INDICES
                }
                for plant in ("twin", "machine")
            }
            for m, e in s.items()
            if m != "finetune"
        }

    def rank_tests(self) -> dict[str, Any]:
        """Two-sided Mann-Whitney U tests of maxE, each method against GWO and against FT."""
        out: dict[str, Any] = {}
        for base in ("gwo", "finetune"):
            b = self.runs_of(base)
            if len(b) < 2:
                continue
            for m in self.methods:
                r = self.runs_of(m)
                if m == base or len(r) < 2:
                    continue
                for plant in ("twin", "machine"):
                    x = [getattr(run, plant).max_error for run in r]
                    y = [getattr(run, plant).max_error for run in b]
                    res = stats.mannwhitneyu(x, y, alternative="two-sided")
                    out.setdefault(f"{m} vs {base}", {})[plant] = {
                        "U": float(res.statistic),
                        "p_value": float(res.pvalue),
                        "median_ratio": float(np.median(x) / np.median(y)),
                    }
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "twintune_version": __version__,
            "interrupted": self.interrupted,
            "methods": self.methods,
            "seeds": self.seeds,
            "budget": self.budget,
            "wall_time_s": self.wall_time,
            "reference": {
                "name": self.reference.name,
                "duration_s": self.reference.duration,
                "samples": self.reference.n,
            },
            "constraints": {
                "reference_gains": {n: getattr(self.constraint_gains, n) for n in GAIN_NAMES},
                "source": self.constraint_source,
                "itae_margin": self.objective.itae_margin,
                "iau_margin": self.objective.iau_margin,
                "min_phase_margin_deg": self.objective.min_phase_margin,
                "min_gain_margin_db": self.objective.min_gain_margin_db,
            },
            "machine_deviation": self.deviation.to_dict(),
            "config_toml": self.config.to_toml(),
            "runs": [r.to_dict() for r in self.runs],
            "summary": self.summary(),
            "improvement_over_finetune_percent": self.improvements_over_ft(),
            "rank_tests": self.rank_tests(),
            "measured": {
                m: {"file": run.name, "period_s": run.period, "metrics": run.metrics.to_dict()}
                for m, run in self.measured.items()
            },
            "paper": PAPER,
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write results.json and traces.npz into ``out_dir``; returns results.json's path."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "results.json"
        tmp = out / "results.json.tmp"
        tmp.write_text(json.dumps(self.to_dict(), indent=2), encoding="utf-8")
        tmp.replace(path)
        traces = dict(self.traces)
        for m, run in self.measured.items():
            traces[f"measured/{m}/t"] = run.t
            traces[f"measured/{m}/error"] = run.error
            traces[f"measured/{m}/current"] = run.current
        np.savez_compressed(out / "traces.npz", **traces)
        return path


Event = Callable[[str, str, int, Any], None]


def compare(
    config: TwinConfig | None = None,
    *,
    methods: tuple[str, ...] = ("finetune", "gwo"),
    seeds: int = 1,
    budget: int = 2000,
    reference: Reference | None = None,
    deviation: MachineDeviation | None = None,
    objective: Objective | None = None,
    executor: Any = None,
    measured: dict[str, MeasuredRun] | None = None,
    on_event: Event | None = None,
    store: Any = None,
    study: Any = None,
) -> Comparison:
    """Run the study; see the module docstring.

    ``on_event(kind, method, seed, payload)`` reports 'start', 'progress' (a ``Progress``) and
    'done' (a ``MethodRun``). A Ctrl-C ends the study after the methods that finished; the
    comparison of those is returned with ``interrupted=True``.
    """
    from ..optimize import METHODS

    config = config or TwinConfig()
    reference = reference or default(T_s1=config.control.T_s1)
    deviation = deviation or MachineDeviation()
    objective = objective or Objective()
    methods = tuple(dict.fromkeys(methods))  # unique, in order
    for m in methods:
        if m != "finetune" and m not in METHODS:
            allowed = ", ".join(["finetune", *METHODS])
            raise ValueError(f"unknown method {m!r} in --methods; allowed: {allowed}")
    if not 1 <= seeds <= 1000:
        raise ValueError(f"seeds must be between 1 and 1000, got {seeds}")
    if budget < 1:
        raise ValueError(f"budget must be >= 1, got {budget}")
    seed_list = list(range(1, seeds + 1))
    twin = Twin(config)
    machine = Twin(machine_config(config, deviation))
    emit = on_event or (lambda *a: None)
    t0 = time.perf_counter()
    raw: list[tuple[str, int, Any]] = []  # (method, seed, TuningRun)
    interrupted = False
    problem: TuningProblem | None = None
    constraint_source = "paper-ft"
    order = (["finetune"] if "finetune" in methods else []) + [
        m for m in methods if m != "finetune"
    ]
    try:
        for method in order:
            for seed in seed_list:
                emit("start", method, seed, None)
                if method == "finetune":
                    from ..finetune import TwinMachine, fine_tune

                    record = None
                    if store is not None and study is not None:
                        record = store.run(
                            study.id, "finetune", seed, fine_tune_settings(twin.config, seed, {})
                        )
                    done = record is not None and record.state == "finished" and record.result
                    if done:
                        run = TuningRun.from_dict(record.result)  # finished before: not rerun
                        gains = run.gains
                    else:
                        ft = fine_tune(TwinMachine(twin, seed=seed), seed=seed)
                        gains = ft.gains
                    if problem is None:  # the first FT result is what the others must keep
                        problem = TuningProblem(
                            twin, reference, objective=objective, reference_gains=gains
                        )
                        constraint_source = f"finetune (seed {seed})"
                    if not done:
                        run = run_from_fine_tune(problem, ft, seed=seed)
                        if record is not None:
                            store.finish_run(record.id, run.to_dict())
                else:
                    if problem is None:
                        problem = TuningProblem(twin, reference, objective=objective)
                    run = tune(
                        problem,
                        method,
                        seed=seed,
                        budget=budget,
                        executor=executor,
                        progress=lambda p, m=method, s=seed: emit("progress", m, s, p),
                        store=store,
                        study=study,
                    )
                raw.append((method, seed, run))
                emit("done", method, seed, run)
    except KeyboardInterrupt:
        interrupted = True
    if problem is None:
        problem = TuningProblem(twin, reference, objective=objective)
    runs = _validate(raw, problem, machine)
    comp = Comparison(
        runs=runs,
        methods=[m for m in order if any(r.method == m for r in runs)],
        seeds=seed_list,
        budget=budget,
        reference=reference,
        config=config,
        deviation=deviation,
        objective=objective,
        constraint_gains=problem.reference_gains,
        constraint_source=constraint_source,
        interrupted=interrupted,
        wall_time=time.perf_counter() - t0,
        measured=dict(measured or {}),
    )
    comp.traces = _representative_traces(comp, twin, machine)
    return comp


def _validate(
    raw: list[tuple[str, int, Any]], problem: TuningProblem, machine: Twin
) -> list[MethodRun]:
    """Every tuned vector on the twin and on the machine, in two batches."""
    if not raw:
        return []
    G = np.vstack([r.gains.to_array() for _, _, r in raw])
    twin_m = problem.twin.evaluate(G, problem.reference)
    mach_m = machine.evaluate(G, problem.reference)
    out = []
    for i, (method, seed, r) in enumerate(raw):
        out.append(
            MethodRun(
                method=method,
                seed=seed,
                gains=r.gains,
                twin=twin_m[i],
                machine=mach_m[i],
                cost=r.cost,
                nfev=r.result.nfev,
                wall_time=r.result.wall_time,
                history_nfev=list(r.result.history.nfev),
                history_max_error=list(r.best_max_error_history),
                touching_bounds=r.touching_bounds,
            )
        )
    return out


def _representative_traces(comp: Comparison, twin: Twin, machine: Twin) -> dict[str, np.ndarray]:
    """Traces of the median-maxE run of each method, on the twin and the machine (float32)."""
    ref = comp.reference
    out: dict[str, np.ndarray] = {
        "t": ref.t.astype(np.float32),
        "x_ref": ref.x.astype(np.float32),
        "v_ref": ref.v.astype(np.float32),
    }
    for m in comp.methods:
        runs = sorted(comp.runs_of(m), key=lambda r: r.twin.max_error)
        rep = runs[(len(runs) - 1) // 2]
        for plant, tw in (("twin", twin), ("machine", machine)):
            tr = tw.simulate(rep.gains, ref).traces
            n = tr.t.size
            for key, arr in (("error", tr.error), ("i_cmd", tr.i_cmd)):
                full = np.full(ref.n, np.nan, dtype=np.float32)
                full[:n] = arr
                out[f"{plant}/{m}/{key}"] = full
        out[f"seed/{m}"] = np.array([rep.seed])
    return out
