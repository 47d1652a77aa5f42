"""Where the work runs never changes the result for a given seed."""

import numpy as np
import pytest

import twintune as tt
from twintune.optimize import DaskExecutor, LocalExecutor, ProcessExecutor, benchmarks, minimize
from twintune.tuning import TuningProblem


@pytest.fixture(scope="module")
def problem():
    return TuningProblem(tt.Twin(), tt.references.reversal_test(cycles=1))


@pytest.fixture(scope="module")
def executors():
    pool = ProcessExecutor(workers=2)
    dask = DaskExecutor(workers=2)
    yield {"processes": pool, "dask": dask}
    pool.close()
    dask.close()


@pytest.mark.parametrize("method", ["gwo", "de"])
def test_tuning_run_identical_on_every_executor(problem, executors, method):
    runs = {
        "local": minimize(
            problem,
            problem.bounds,
            method,
            seed=4,
            pop_size=8,
            iterations=4,
            vectorized=True,
            record_points=True,
        )
    }
    for name, ex in executors.items():
        runs[name] = minimize(
            problem,
            problem.bounds,
            method,
            seed=4,
            pop_size=8,
            iterations=4,
            vectorized=True,
            executor=ex,
            record_points=True,
        )
    ref = runs["local"]
    assert ref.nfev == 32
    for name, r in runs.items():
        np.testing.assert_array_equal(r.x, ref.x, err_msg=name)
        assert r.fun == ref.fun and r.nfev == ref.nfev and r.history.best == ref.history.best
        np.testing.assert_array_equal(r.history.points()[1], ref.history.points()[1])


def test_chunks_keep_the_order(executors):
    X = np.random.default_rng(0).uniform(-5, 5, (23, 4))
    expected = benchmarks.F9(X)
    for ex in [LocalExecutor(), *executors.values()]:
        np.testing.assert_array_equal(ex.evaluate(benchmarks.F9, X), expected)
    small = ProcessExecutor(workers=2, chunk_size=3)
    try:
        np.testing.assert_array_equal(small.evaluate(benchmarks.F9, X), expected)
    finally:
        small.close()


def test_executor_by_name_in_minimize():
    res = minimize(
        benchmarks.F1,
        [[-1.0, 1.0]] * 3,
        "gwo",
        seed=0,
        budget=40,
        vectorized=True,
        executor="local",
    )
    assert res.nfev == 40


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'"):
        DaskExecutor("tcp://127.0.0.1:1")


def test_ray_executor_gives_the_same_run(problem):
    """Ray is an optional extra (pip install 'twintune[ray]'); tested where it is installed."""
    pytest.importorskip("ray")
    from twintune.optimize import RayExecutor

    ray_ex = RayExecutor(workers=2)
    try:
        a = minimize(
            problem,
            problem.bounds,
            "gwo",
            seed=4,
            pop_size=8,
            iterations=4,
            vectorized=True,
            executor=ray_ex,
        )
    finally:
        ray_ex.close()
    b = minimize(problem, problem.bounds, "gwo", seed=4, pop_size=8, iterations=4, vectorized=True)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.history.best == b.history.best
