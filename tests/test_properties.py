"""Property-based checks (hypothesis) of invariants that must hold for any valid input."""

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import twintune as tt
from twintune.optimize import METHODS, minimize

positive = st.floats(min_value=1e-6, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(
    J_M=positive,
    J_L=positive,
    f_01=st.floats(1.0, 1e3),
    D_1=st.floats(0.0, 2.0),
    F_C=st.floats(0.0, 10.0),
    feedback=st.sampled_from(["load", "motor"]),
    n_sub=st.integers(1, 16),
    friction_ff=st.booleans(),
)
def test_any_valid_configuration_round_trips_through_toml(
    J_M, J_L, f_01, D_1, F_C, feedback, n_sub, friction_ff
):
    cfg = tt.TwinConfig().replace(
        axis={"J_M": J_M, "J_L": J_L, "f_01": f_01, "D_1": D_1, "F_C": F_C},
        sensing={"feedback": feedback},
        control={"friction_ff": friction_ff},
        simulation={"n_sub": n_sub},
    )
    assert tt.TwinConfig.from_toml_string(cfg.to_toml()) == cfg


@st.composite
def boxes(draw):
    d = draw(st.integers(1, 5))
    lo = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=d, max_size=d)))
    width = np.array(draw(st.lists(st.floats(1e-3, 1e3), min_size=d, max_size=d)))
    return np.column_stack([lo, lo + width])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    bounds=boxes(),
    method=st.sampled_from(sorted(METHODS)),
    seed=st.integers(0, 2**32 - 1),
    budget=st.integers(1, 60),
    shift=st.floats(-3.0, 3.0),
)
def test_every_point_stays_in_the_box_and_the_budget_holds(bounds, method, seed, budget, shift):
    assume(not (method == "cmaes" and bounds.shape[0] == 1))  # an error, tested elsewhere
    center = bounds.mean(axis=1) + shift * (bounds[:, 1] - bounds[:, 0])  # often outside

    def f(X):
        return np.sum((X - center) ** 2, axis=1)

    pop = None if method == "nelder-mead" else 5
    res = minimize(
        f,
        bounds,
        method,
        seed=seed,
        budget=max(budget, 5),
        pop_size=pop,
        vectorized=True,
        record_points=True,
    )
    X, costs = res.history.points()
    assert res.nfev == X.shape[0] <= max(budget, 5)
    assert np.all(X >= bounds[:, 0]) and np.all(X <= bounds[:, 1])
    assert res.fun == costs.min()
