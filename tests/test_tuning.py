import numpy as np
import pytest

import twintune as tt
from twintune.tuning import DEFAULT_BOUNDS, Objective, TuningProblem


@pytest.fixture(scope="module")
def problem(short_ref):
    return TuningProblem(tt.Twin(), short_ref)


def test_default_bounds_contain_both_paper_vectors():
    for name in ("paper-ft", "paper-gwo"):
        k = tt.Gains.preset(name).to_array()
        assert np.all(k >= DEFAULT_BOUNDS[:, 0]) and np.all(k < DEFAULT_BOUNDS[:, 1])
        # with room: each loop gain at least 20 % of the width away from the upper bound
        assert np.all(k[:3] < DEFAULT_BOUNDS[:3, 1] * 0.8)


def test_reference_gains_cost_one(short_ref):
    bare = Objective(min_phase_margin=0.0, min_gain_margin_db=0.0)  # the paper's objective
    problem = TuningProblem(tt.Twin(), short_ref, objective=bare)
    e = problem.evaluate(tt.Gains.preset("paper-ft").to_array())
    assert e.costs[0] == 1.0 and e.feasible[0]


def test_robustness_constraint(problem):
    """paper-ft's position loop has 5.3 dB of gain margin on the twin: short of 6 dB."""
    e = problem.evaluate(tt.Gains.preset("paper-ft").to_array())
    gm = e.margins["position_gm_db"][0]
    assert gm == pytest.approx(5.3, abs=0.1)
    assert e.costs[0] == pytest.approx(1.0 + 10.0 * (6.0 - gm) / 6.0, rel=1e-9)
    assert not e.feasible[0]
    e = problem.evaluate(tt.Gains.preset("paper-gwo").to_array())
    assert e.margins["position_pm"][0] > 30 and e.margins["position_gm_db"][0] > 6
    # a position loop at the edge of stability is penalised hard
    edge = problem.evaluate([135.3, 0.999, 0.0262, 17.97, 0.00104, 0.227])
    assert edge.margins["position_gm_db"][0] < 0.5 and edge.costs[0] > 10


def test_penalty_and_abort_cost():
    # a 10 mm move: without a velocity loop the following error passes the 5 mm limit
    problem = TuningProblem(tt.Twin(), tt.references.point_to_point(moves=1))
    ft = tt.Gains.preset("paper-ft").to_array()
    slow = ft.copy()
    slow[0] = 10.0  # a soft position loop: much worse ITAE
    dead = ft.copy()
    dead[1:3] = 0.0  # no velocity loop: the run aborts
    e = problem.evaluate(np.vstack([ft, slow, dead]))
    assert e.ratios["itae"][1] > 1.05 and not e.feasible[1]
    expected = e.ratios["max_error"][1] + 10.0 * (e.ratios["itae"][1] - 1.05)
    assert e.costs[1] == pytest.approx(expected, rel=1e-12)
    assert e.metrics.aborted[2] and np.isfinite(e.costs[2])
    ref = problem.reference_metrics
    worst_completed = 5e-3 / ref.max_error + 6 * 10.0 * 10.0
    assert e.costs[2] > worst_completed


def test_margins_change_feasibility(short_ref):
    slow = tt.Gains.preset("paper-ft").to_array()
    slow[0] = 30.0  # ITAE 17 % above paper-ft's on the reversal test
    strict = TuningProblem(tt.Twin(), short_ref, objective=Objective(itae_margin=0.0))
    loose = TuningProblem(tt.Twin(), short_ref, objective=Objective(itae_margin=10.0))
    assert not strict.evaluate(slow).feasible[0] and loose.evaluate(slow).feasible[0]


def test_touching_bounds(problem):
    x = DEFAULT_BOUNDS.mean(axis=1)
    assert problem.touching_bounds(x) == []
    x[2] = 0.0
    x[0] = DEFAULT_BOUNDS[0, 1]
    assert problem.touching_bounds(x) == [
        "Kp_pos at its upper bound 500",
        "Ki_vel at its lower bound 0",
    ]


@pytest.mark.parametrize(
    "bounds, message",
    [
        (np.ones((5, 2)) * [0, 1], "6 rows"),
        (np.vstack([[-1.0, 1.0], DEFAULT_BOUNDS[1:]]), "lower bound of Kp_pos must be >= 0"),
    ],
)
def test_bad_bounds(short_ref, bounds, message):
    with pytest.raises(ValueError, match=message):
        TuningProblem(tt.Twin(), short_ref, bounds=bounds)


def test_aborting_reference_gains_are_rejected():
    dead = tt.Gains.from_array([66, 0, 0, 0, 0, 0.1])
    with pytest.raises(ValueError, match="reference gains abort"):
        TuningProblem(tt.Twin(), tt.references.point_to_point(moves=1), reference_gains=dead)
