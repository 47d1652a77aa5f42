"""The optimizer's own cost, next to mealpy's and niapy's GWO, and the paper-scale run.

1. Overhead per iteration, population 20, 6 dimensions, on the sphere (a function that costs
   next to nothing, so what is timed is the optimizer): twintune's GreyWolf through
   ``minimize`` and as a bare ask/tell loop, mealpy's ``OriginalGWO`` and niapy's
   ``GreyWolfOptimizer``, all in this run; the ratios are against twintune's ``minimize``.
   Each library is used the way its documentation shows (mealpy and niapy evaluate one point
   at a time; that is part of their cost).
2. The paper-scale GWO run: 20 wolves x 100 iterations = 2000 twin evaluations of the
   32.768 s default reference, on all cores (the paper reports 9.75e3 s in MATLAB).

Goals (issue 3): overhead at least 10x below those libraries; the paper-scale run < 30 s.
Run: ``pip install '.[bench]' && python benchmarks/bench_optimize.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import twintune as tt
from twintune.optimize import GreyWolf, minimize
from twintune.tuning import TuningProblem

POP, DIM = 20, 6


def sphere_batch(X: np.ndarray) -> np.ndarray:
    return np.sum(X * X, axis=1)


def sphere_one(x: np.ndarray) -> float:
    return float(np.sum(x * x))


def median_per_iteration(fn, iterations: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(iterations)
        times.append((time.perf_counter() - t0) / iterations)
    return statistics.median(times)


def twintune_minimize(iters: int) -> None:
    minimize(
        sphere_batch,
        [[-100.0, 100.0]] * DIM,
        "gwo",
        seed=1,
        pop_size=POP,
        iterations=iters,
        vectorized=True,
    )


def twintune_ask_tell(iters: int) -> None:
    opt = GreyWolf([[-100.0, 100.0]] * DIM, seed=1, pop_size=POP, iterations=iters)
    while not opt.stop():
        X = opt.ask()
        opt.tell(X, sphere_batch(X))


def mealpy_gwo(iters: int) -> None:
    from mealpy import GWO, FloatVar

    problem = {
        "bounds": FloatVar(lb=(-100.0,) * DIM, ub=(100.0,) * DIM),
        "minmax": "min",
        "obj_func": sphere_one,
        "log_to": None,
    }
    GWO.OriginalGWO(epoch=iters, pop_size=POP).solve(problem, seed=1)


def niapy_gwo(iters: int) -> None:
    from niapy.algorithms.basic import GreyWolfOptimizer
    from niapy.problems import Sphere
    from niapy.task import Task

    task = Task(problem=Sphere(dimension=DIM, lower=-100.0, upper=100.0), max_iters=iters)
    GreyWolfOptimizer(population_size=POP, seed=1).run(task)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats per figure (median)")
    ap.add_argument("--iterations", type=int, default=500, help="iterations per overhead run")
    ap.add_argument("--paper-repeats", type=int, default=3, help="repeats of the paper-scale run")
    args = ap.parse_args()

    print(
        f"optimizer overhead per iteration: GWO, population {POP}, {DIM} dimensions, sphere, "
        f"{args.iterations} iterations, median of {args.repeats}"
    )
    contenders = {
        "twintune minimize": twintune_minimize,
        "twintune ask/tell": twintune_ask_tell,
        "mealpy OriginalGWO": mealpy_gwo,
        "niapy GreyWolfOptimizer": niapy_gwo,
    }
    results = {}
    for name, fn in contenders.items():
        try:
            fn(5)  # imports and warm-up
        except ImportError as exc:
            print(f"  {name:26s}: not installed ({exc.name}); pip install '.[bench]'")
            continue
        results[name] = median_per_iteration(fn, args.iterations, args.repeats)
    base = results["twintune minimize"]
    for name, t in results.items():
        print(f"  {name:26s}: {t * 1e6:9.1f} us/iteration   {t / base:7.1f} x twintune minimize")

    twin = tt.Twin()
    ref = tt.references.default()
    problem = TuningProblem(twin, ref)
    problem(np.tile(tt.Gains.preset("paper-ft").to_array(), (20, 1)))  # compile, warm caches
    walls, results_x = [], []
    for _ in range(args.paper_repeats):
        t0 = time.perf_counter()
        r = minimize(
            problem, problem.bounds, "gwo", seed=1, pop_size=20, iterations=100, vectorized=True
        )
        walls.append(time.perf_counter() - t0)
        results_x.append(r.x)
    wall = statistics.median(walls)
    same = all(np.array_equal(x, results_x[0]) for x in results_x)
    m = problem.evaluate(r.x[None]).metrics
    print(
        f"paper-scale GWO on the twin: {r.nfev} evaluations of the {ref.duration:g} s reference, "
        f"median of {args.paper_repeats}"
    )
    print(f"  wall time                 : {wall:9.2f} s   (goal < 30 s; paper: 9.75e3 s)")
    print(f"  evaluations per second    : {r.nfev / wall:9.0f}")
    print(f"  optimizer share           : {base * 100 / wall * 100:9.3f} % of the wall time")
    print(
        f"  best maxE                 : {m.max_error[0] * 1e6:9.2f} um "
        f"(paper-ft {problem.reference_metrics.max_error * 1e6:.2f} um); repeats identical: {same}"
    )


if __name__ == "__main__":
    main()
