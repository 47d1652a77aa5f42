"""Every method behind the one interface: convergence, bounds, budget, reproducibility, errors."""

import numpy as np
import pytest

from twintune.optimize import METHODS, benchmarks, make_optimizer, minimize

ALL = list(METHODS)


def sphere(X):
    return np.sum((X - 0.3) ** 2, axis=1)


def rosenbrock(X):
    return benchmarks.F5(X)


# budget 3000 on a 6-d sphere shifted off the origin, and the tolerance each method is held to.
# GWO's updates are biased toward the origin (Niu et al. 2019): it reaches 1e-50 on the
# centred F1 but only ~1e-6 once the optimum is moved to 0.3.
SPHERE_TOL = {
    "gwo": 1e-4,
    "pso": 1e-4,
    "de": 1e-6,
    "cmaes": 1e-10,
    "nelder-mead": 1e-8,
    "random": 20.0,
}


@pytest.mark.parametrize("method", ALL)
def test_sphere_to_tolerance(method):
    bounds = np.tile([-5.0, 5.0], (6, 1))
    res = minimize(sphere, bounds, method, seed=3, budget=3000, vectorized=True)
    assert res.fun < SPHERE_TOL[method], res
    assert res.nfev <= 3000
    if method != "random":
        assert np.max(np.abs(res.x - 0.3)) < 0.05


@pytest.mark.parametrize(
    "method, tol",
    [("de", 1e-2), ("cmaes", 1e-6), ("nelder-mead", 1e-4), ("gwo", 3.0), ("pso", 3.0)],
)
def test_rosenbrock(method, tol):
    # 2-d: unimodal (the 4-d Rosenbrock has a second, local minimum at f = 3.70)
    bounds = np.tile([-2.0, 2.0], (2, 1))
    opts = {"x0": [-1.5, 1.5]} if method == "nelder-mead" else {}
    res = minimize(rosenbrock, bounds, method, seed=1, budget=4000, vectorized=True, **opts)
    assert res.fun < tol
    if tol < 0.1:
        np.testing.assert_allclose(res.x, [1.0, 1.0], atol=0.1)


@pytest.mark.parametrize("method", ALL)
def test_bounds_are_never_violated(method):
    """The optimum lies outside the box: every evaluated point still lies inside it."""
    lo, hi = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 3.0])
    bounds = np.column_stack([lo, hi])

    def outside(X):
        return np.sum((X - np.array([5.0, -5.0, 10.0])) ** 2, axis=1)

    res = minimize(outside, bounds, method, seed=0, budget=600, vectorized=True, record_points=True)
    X, costs = res.history.points()
    assert X.shape[0] == res.nfev and np.all(X >= lo) and np.all(X <= hi)
    assert costs.min() == res.fun
    if method != "random":
        np.testing.assert_allclose(res.x, [1.0, 0.0, 3.0], atol=0.05)


@pytest.mark.parametrize("method", ALL)
def test_same_seed_same_run_bit_for_bit(method):
    bounds = np.tile([-5.0, 5.0], (5, 1))
    runs = [
        minimize(
            benchmarks.F9, bounds, method, seed=11, budget=500, vectorized=True, record_points=True
        )
        for _ in range(2)
    ]
    a, b = runs
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.nfev == b.nfev and a.history.best == b.history.best
    np.testing.assert_array_equal(a.history.points()[0], b.history.points()[0])
    if method != "nelder-mead":  # the only method without randomness
        c = minimize(
            benchmarks.F9, bounds, method, seed=12, budget=500, vectorized=True, record_points=True
        )
        assert not np.array_equal(a.history.points()[0], c.history.points()[0])


@pytest.mark.parametrize("method", ALL)
def test_budget_is_respected_exactly(method):
    calls = []

    def f(X):
        calls.append(X.shape[0])
        return benchmarks.F9(X)

    res = minimize(f, np.tile([-5.0, 5.0], (3, 1)), method, seed=0, budget=437, vectorized=True)
    assert sum(calls) == res.nfev <= 437
    if method in ("gwo", "pso", "random", "de"):
        assert res.nfev == 437


def test_scalar_objective():
    res = minimize(lambda x: float(np.sum(x**2)), [[-1, 1], [-1, 1]], "gwo", seed=0, budget=200)
    assert res.fun < 1e-4 and res.nfev == 200


def test_cmaes_leaves_the_global_generator_alone():
    # this test is about numpy's legacy global generator, which pycma would seed by default
    np.random.seed(123)  # noqa: NPY002
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    minimize(sphere, np.tile([-5.0, 5.0], (4, 1)), "cmaes", seed=1, budget=400, vectorized=True)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002


def test_callback_can_stop_the_run():
    seen = []

    def cb(r):
        seen.append(r.nfev)
        return r.nfev >= 100

    res = minimize(
        sphere,
        np.tile([-5.0, 5.0], (3, 1)),
        "gwo",
        seed=0,
        budget=1000,
        vectorized=True,
        callback=cb,
    )
    assert res.nfev == 100 and not res.success and "callback" in res.message
    assert seen == [20, 40, 60, 80, 100]


def test_nan_costs():
    def f(X):
        out = np.sum(X**2, axis=1)
        out[0] = np.nan
        return out

    with pytest.raises(ValueError, match="returned NaN for 1 of 20 points"):
        minimize(f, [[-1, 1]] * 2, "gwo", seed=0, budget=100, vectorized=True)
    res = minimize(f, [[-1, 1]] * 2, "gwo", seed=0, budget=100, vectorized=True, nan_policy="worst")
    assert np.isfinite(res.fun) and "5 NaN costs treated as +inf" in res.message


@pytest.mark.parametrize(
    "fun, message",
    [
        (
            lambda X: np.zeros(3),
            r"returned shape \(3,\) for a batch of 20 points; expected \(20,\)",
        ),
        (lambda X: np.zeros((20, 2)), r"returned shape \(20, 2\)"),
        (lambda X: "a", "must return numbers"),
    ],
)
def test_wrong_objective_output(fun, message):
    with pytest.raises(ValueError, match=message):
        minimize(fun, [[-1, 1]] * 2, "gwo", seed=0, budget=100, vectorized=True)


def test_scalar_objective_returning_an_array_is_an_error():
    with pytest.raises(ValueError, match="one number per point"):
        minimize(lambda x: x, [[-1, 1]] * 2, "pso", seed=0, budget=100)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"bounds": [[1.0, 0.0]]}, r"bounds\[0\] must have low < high, got \[1.0, 0.0\]"),
        ({"bounds": [[0.0, np.inf]]}, "bounds must be finite"),
        ({"bounds": [1.0, 2.0, 3.0]}, "bounds must be a \\(d, 2\\) array"),
        ({"bounds": "wide"}, "bounds must be a \\(d, 2\\) array"),
        ({"budget": 0}, "budget must be >= 1, got 0"),
        ({"pop_size": 0}, "pop_size must be >= 1, got 0"),
        ({"iterations": 2.5}, "iterations must be a whole number, got 2.5"),
        ({"budget": 100, "iterations": 3}, r"budget \(100\) must equal pop_size \* iterations"),
        ({"method": "gwoo"}, "method must be one of 'gwo', 'pso'"),
        ({"varient": "demoting"}, "gwo has no option 'varient'; allowed options: seed"),
        ({"nan_policy": "ignore"}, "nan_policy must be one of 'raise', 'worst'"),
        ({"executor": "cluster"}, "executor must be one of 'local', 'processes', 'dask', 'ray'"),
    ],
)
def test_invalid_arguments(kwargs, message):
    args = {"bounds": [[-1.0, 1.0]] * 2, "method": "gwo", "budget": 100}
    args.update(kwargs)
    bounds = args.pop("bounds")
    method = args.pop("method")
    with pytest.raises(ValueError, match=message):
        minimize(sphere, bounds, method, vectorized=True, **args)


def test_cmaes_in_one_dimension_is_a_clear_error():
    with pytest.raises(ValueError, match="cmaes needs at least 2 dimensions"):
        minimize(sphere, [[-1.0, 1.0]], "cmaes", seed=0, budget=50, vectorized=True)


def test_ask_tell_protocol():
    opt = make_optimizer("gwo", [[-1.0, 1.0]] * 2, seed=0, budget=40)
    with pytest.raises(RuntimeError, match="ask\\(\\) first"):
        opt.tell(np.zeros((20, 2)), np.zeros(20))
    X = opt.ask()
    with pytest.raises(RuntimeError, match="ask\\(\\) was called twice"):
        opt.ask()
    with pytest.raises(ValueError, match="the points the last ask\\(\\) returned"):
        opt.tell(X + 1e-3, np.zeros(20))
    opt.tell(X, sphere(X))
    X = opt.ask()
    opt.tell(X, sphere(X))
    assert opt.stop() == ["budget of 40 evaluations used"]
    with pytest.raises(RuntimeError, match="has stopped: budget"):
        opt.ask()


def test_library_optimizers_release_their_thread():
    import threading

    before = threading.active_count()
    for method in ("de", "nelder-mead"):
        minimize(sphere, [[-1.0, 1.0]] * 2, method, seed=0, budget=37, vectorized=True)
    assert threading.active_count() == before


@pytest.mark.parametrize("name", list(benchmarks.FUNCTIONS))
def test_benchmark_functions_at_their_optimum(name):
    f = benchmarks.get(name)
    x = np.full((1, f.dim), f.x_opt if f.x_opt is not None else 0.0)
    value = float(f(x)[0])
    if name == "F7":
        assert 0.0 <= value < 1.0  # the noise term alone
        assert f(x)[0] == f(x)[0]  # deterministic
    else:
        assert value == pytest.approx(f.f_min(), abs=1e-6 * max(1.0, abs(f.f_min())))
    X = np.random.default_rng(0).uniform(f.low, f.high, (50, f.dim))
    assert np.all(f(X) >= f.f_min() - 1e-6)
