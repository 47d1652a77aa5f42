"""The compiled twin against the plain-Python model, and batch against single runs."""

import numpy as np
import pytest

import twintune as tt
from twintune import metrics
from twintune.twin import _reference_impl


def _variants():
    base = tt.TwinConfig()
    return {
        "default": base,
        "motor-feedback": base.replace(sensing={"feedback": "motor"}),
        "no-friction-ff": base.replace(control={"friction_ff": False}),
        "two-substeps-viscous": base.replace(simulation={"n_sub": 2}, axis={"F_V": 1e-3}),
        "ideal-sensors": base.replace(
            sensing={"q_x": 0.0, "sigma_x": 0.0, "encoder_counts": 0}, axis={"tau_i": 0.0}
        ),
    }


@pytest.mark.parametrize("variant", list(_variants()))
@pytest.mark.parametrize("preset", ["paper-ft", "paper-gwo"])
def test_kernel_matches_plain_python_model(variant, preset, short_ref):
    cfg = _variants()[variant]
    twin = tt.Twin(cfg)
    g = tt.Gains.preset(preset)
    fast = twin.simulate(g, short_ref).metrics
    slow = _reference_impl.simulate(cfg, g, short_ref.x, short_ref.v, twin.noise(short_ref.n))
    assert slow["aborted"] is fast.aborted is False
    for name in ("max_error", "itae", "ise", "iau"):
        assert getattr(fast, name) == pytest.approx(slow[name], rel=1e-9), name


def test_batch_metrics_identical_to_single_runs(twin, default_ref):
    rng = np.random.default_rng(3)
    base = tt.Gains.preset("paper-ft").to_array()
    K = base * rng.uniform(0.7, 1.3, size=(7, 6))
    K[3] = tt.Gains.preset("paper-gwo").to_array()
    batch = twin.evaluate(K, default_ref)
    serial = twin.evaluate(K, default_ref, parallel=False)
    for i, row in enumerate(K):
        single = twin.simulate(row, default_ref).metrics
        assert batch[i] == single  # bit for bit, every index
        assert serial[i] == single


def test_kernel_sums_agree_with_metrics_from_traces(twin, short_ref, paper_gains):
    for g in paper_gains.values():
        res = twin.simulate(g, short_ref)
        from_tr = metrics.from_traces(res.traces.error, short_ref.T_s1)
        for name in ("max_error", "itae", "iae", "ise", "rms_error"):
            assert getattr(res.metrics, name) == pytest.approx(getattr(from_tr, name), rel=1e-12)
        # the trace holds one current sample per position period: IAU agrees to a few %
        iau_tr = metrics.from_traces(res.traces.error, short_ref.T_s1, res.traces.i_cmd).iau
        assert res.metrics.iau == pytest.approx(iau_tr, rel=0.05)


def test_common_random_numbers(short_ref):
    g = tt.Gains.preset("paper-ft")
    a = tt.Twin().simulate(g, short_ref).metrics
    b = tt.Twin().simulate(g, short_ref).metrics
    c = tt.Twin().simulate(g, short_ref, seed=99).metrics
    assert a == b
    assert a.ise != c.ise


def test_gains_that_cannot_follow_abort_with_finite_metrics(twin, default_ref):
    # no velocity-loop gain: the drive cannot move the axis, the following error grows
    K = np.array([[66.0, 0.0, 0.0, 0.0, 0.0, 0.1], tt.Gains.preset("paper-ft").to_array()])
    m = twin.evaluate(K, default_ref)
    assert m.aborted.tolist() == [True, False]
    assert m.duration[0] < default_ref.duration
    assert np.all(np.isfinite(m.max_error)) and np.all(np.isfinite(m.iau))
    res = twin.simulate(K[0], default_ref)
    assert res.metrics.aborted and res.traces.t.size == round(m.duration[0] / 250e-6)


def test_following_error_limit_aborts(short_ref):
    twin = tt.Twin(tt.TwinConfig().replace(control={"e_max": 5e-6}))
    res = twin.simulate(tt.Gains.preset("paper-ft"), short_ref)
    assert res.metrics.aborted
    assert np.max(np.abs(res.traces.error)) <= 5e-6


def test_reversal_peak_acts_at_reversal(short_ref):
    """PP2 adds a decaying speed pulse at each reversal; PP3 = 0 switches it off."""
    twin = tt.Twin()
    on = twin.simulate([66.67, 0.29, 0.008, 2.0, 0.01, 0.1288], short_ref).traces
    off = twin.simulate([66.67, 0.29, 0.008, 2.0, 0.0, 0.1288], short_ref).traces
    diff = on.w_cmd - off.w_cmd
    first = np.flatnonzero(np.abs(diff) > 1e-9)[0]
    assert diff[first] == pytest.approx(2.0, rel=0.05)  # the peak, plus the loop's response
    assert np.all(
        off.w_cmd == twin.simulate([66.67, 0.29, 0.008, 0.0, 0.0, 0.1288], short_ref).traces.w_cmd
    )


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.ones((3, 5)), "shape"),
        (np.array([[1.0, 1, 1, 1, 1, np.nan]]), "non-finite"),
        (np.array([[1.0, -1, 1, 1, 1, 1]]), "Kp_vel must be >= 0"),
    ],
)
def test_evaluate_rejects_bad_gains(twin, short_ref, bad, match):
    with pytest.raises(ValueError, match=match):
        twin.evaluate(bad, short_ref)


def test_reference_sampled_at_another_rate_is_rejected(twin):
    ref = tt.references.hold(0.1, T_s1=500e-6)
    with pytest.raises(ValueError, match="T_s1"):
        twin.simulate(tt.Gains.preset("paper-ft"), ref)


def test_velocity_loop_tracks_a_speed_step():
    twin = tt.Twin()
    w_cmd = np.full(8000, 10.0)  # 0.5 s at 10 rad/s
    tr = twin.velocity_loop_response(w_cmd, 0.29, 0.008)
    assert tr.completed
    assert np.mean(tr.w_M[-1000:]) == pytest.approx(10.0, rel=0.01)
    assert tr.i_cmd.max() <= tt.AxisParameters().I_max


def test_paper_vectors_run_without_abort(twin, default_ref, paper_gains):
    for g in paper_gains.values():
        m = twin.simulate(g, default_ref).metrics
        assert not m.aborted
        assert 0 < m.max_error < 1e-3 and np.isfinite(m.itae) and m.iau > 0
