"""The Grey Wolf Optimizer against a literal transcription of Mirjalili's reference code."""

import math

import numpy as np
import pytest

from twintune.optimize import GreyWolf, benchmarks, minimize


def mirjalili_gwo(fobj, lb, ub, dim, n_agents, max_iter, rng):
    """GWO.m (Mirjalili 2014) line by line, scalar loops, for the test only."""
    alpha_pos = np.zeros(dim)
    beta_pos = np.zeros(dim)
    delta_pos = np.zeros(dim)
    alpha_score = beta_score = delta_score = math.inf
    positions = np.empty((n_agents, dim))
    for i in range(n_agents):
        for j in range(dim):
            positions[i, j] = lb[j] + rng.random() * (ub[j] - lb[j])
    curve = []
    for it in range(max_iter):
        for i in range(n_agents):
            positions[i] = np.minimum(np.maximum(positions[i], lb), ub)
            fitness = fobj(positions[i])
            if fitness < alpha_score:
                alpha_score, alpha_pos = fitness, positions[i].copy()
            if alpha_score < fitness < beta_score:
                beta_score, beta_pos = fitness, positions[i].copy()
            if fitness > alpha_score and fitness > beta_score and fitness < delta_score:
                delta_score, delta_pos = fitness, positions[i].copy()
        a = 2 - it * (2 / max_iter)
        for i in range(n_agents):
            for j in range(dim):
                r1, r2 = rng.random(), rng.random()
                A1, C1 = 2 * a * r1 - a, 2 * r2
                X1 = alpha_pos[j] - A1 * abs(C1 * alpha_pos[j] - positions[i, j])
                r1, r2 = rng.random(), rng.random()
                A2, C2 = 2 * a * r1 - a, 2 * r2
                X2 = beta_pos[j] - A2 * abs(C2 * beta_pos[j] - positions[i, j])
                r1, r2 = rng.random(), rng.random()
                A3, C3 = 2 * a * r1 - a, 2 * r2
                X3 = delta_pos[j] - A3 * abs(C3 * delta_pos[j] - positions[i, j])
                positions[i, j] = (X1 + X2 + X3) / 3
        curve.append(alpha_score)
    return alpha_pos, alpha_score, curve


@pytest.mark.parametrize("name, dim", [("F1", 6), ("F9", 5), ("F12", 4)])
def test_batch_gwo_is_bit_identical_to_the_reference_code(name, dim):
    f = benchmarks.get(name)
    b = f.bounds(dim)
    x_ref, f_ref, curve = mirjalili_gwo(
        lambda x: float(f(x[None])[0]), b[:, 0], b[:, 1], dim, 12, 40, np.random.default_rng(5)
    )
    res = minimize(f, b, "gwo", seed=5, pop_size=12, iterations=40, vectorized=True)
    assert res.fun == f_ref
    np.testing.assert_array_equal(res.x, x_ref)
    assert res.history.best == curve
    assert res.nfev == 12 * 40 and res.nit == 40


def test_demoting_variant_keeps_the_three_best_points():
    f = benchmarks.get("F9")
    opt = GreyWolf(f.bounds(3), seed=2, pop_size=10, iterations=30, variant="demoting")
    seen = []
    while not opt.stop():
        X = opt.ask()
        c = f(X)
        opt.tell(X, c)
        seen.extend(c.tolist())
    np.testing.assert_array_equal(opt.leader_costs, np.sort(np.unique(seen))[:3])


def test_reference_variant_does_not_demote():
    """A new alpha does not pass the old one down: beta can be worse than the old alpha."""
    opt = GreyWolf([[0.0, 1.0]], seed=0, pop_size=3, iterations=2)
    X = opt.ask()
    opt.tell(X, np.array([3.0, 2.0, 1.0]))  # each wolf better than the last
    assert opt.leader_costs.tolist() == [1.0, math.inf, math.inf]
    opt = GreyWolf([[0.0, 1.0]], seed=0, pop_size=3, iterations=2, variant="demoting")
    X = opt.ask()
    opt.tell(X, np.array([3.0, 2.0, 1.0]))
    assert opt.leader_costs.tolist() == [1.0, 2.0, 3.0]


def test_gwo_solves_the_sphere_to_tolerance():
    f = benchmarks.get("F1")
    res = minimize(f, f.bounds(30), "gwo", seed=1, pop_size=30, iterations=500, vectorized=True)
    assert res.fun < 1e-20  # Mirjalili 2014 reports 6.6e-28 (mean of 30 runs) at 500 x 30
    assert np.max(np.abs(res.x)) < 1e-9


def test_partial_last_pack_meets_the_budget_exactly():
    f = benchmarks.get("F1")
    res = minimize(
        f, f.bounds(4), "gwo", seed=1, pop_size=20, budget=1010, vectorized=True, record_points=True
    )
    assert res.nfev == 1010 and res.nit == 51
    X, costs = res.history.points()
    assert X.shape == (1010, 4) and costs.min() == res.fun


def test_unknown_variant():
    with pytest.raises(ValueError, match="variant must be one of 'reference', 'demoting', got 'x'"):
        GreyWolf([[0, 1]], variant="x")
