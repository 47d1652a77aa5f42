"""Fine Tune on the twin: stable, adaptive, black-box, deterministic, bounded."""

import json
import math

import control
import numpy as np
import pytest

import twintune as tt
from twintune.cli import main
from twintune.finetune import FineTuneSettings, TwinMachine, fine_tune
from twintune.finetune._machine import MachineData
from twintune.finetune._position import step_reference
from twintune.study import tune
from twintune.tuning import TuningProblem


def _twin(**axis) -> tt.Twin:
    return tt.Twin().with_config(axis=axis) if axis else tt.Twin()


@pytest.fixture(scope="module")
def results():
    return {
        "default": fine_tune(_twin(), seed=0),
        "half J_L": fine_tune(_twin(J_L=2.1e-4), seed=0),
        "double J_L": fine_tune(_twin(J_L=8.4e-4), seed=0),
        "double backlash": fine_tune(_twin(b_lin=24.4e-6), seed=0),
    }


@pytest.mark.parametrize("case", ["default", "half J_L", "double J_L", "double backlash"])
def test_velocity_phase_margin_on_the_true_plant(results, case):
    axis = {
        "default": _twin(),
        "half J_L": _twin(J_L=2.1e-4),
        "double J_L": _twin(J_L=8.4e-4),
        "double backlash": _twin(b_lin=24.4e-6),
    }[case].config.axis
    g = results[case].gains
    # the twin's true linear loop (eq. 3, current lag, sampling delay), not FT's measurement
    f = np.logspace(0, np.log10(7999), 4000)
    Lv, _ = tt.twin.loop_responses(tt.TwinConfig().replace(axis=axis), g.to_array(), f)
    gm, pm, _, _, _, _ = control.stability_margins(control.frd(Lv[0], 2 * np.pi * f))
    assert pm >= 45.0
    assert 20 * math.log10(gm) >= 6.0
    assert results[case].velocity.phase_margin >= 45.0  # and what FT measured agrees


def test_identified_inertia_and_anti_resonance_within_10_percent(results):
    for case, J_L in (("default", 4.2e-4), ("half J_L", 2.1e-4), ("double J_L", 8.4e-4)):
        ident = results[case].identification
        a = _twin(J_L=J_L).config.axis
        assert ident.J_total == pytest.approx(a.J_total, rel=0.10), case
        assert ident.f_anti == pytest.approx(a.f_01, rel=0.10), case
        assert ident.f_res == pytest.approx(a.omega_02 / (2 * math.pi), rel=0.10), case


def test_runs_on_the_default_reference_without_abort(results, default_ref):
    for case, res in results.items():
        m = tt.Twin().simulate(res.gains, default_ref).metrics
        assert not m.aborted, case
        assert m.max_error < 1e-4


def test_position_step_does_not_overshoot(results):
    ideal = dict(sensing={"sigma_x": 0.0, "q_x": 0.0})
    for case, J_L in (("default", 4.2e-4), ("half J_L", 2.1e-4), ("double J_L", 8.4e-4)):
        twin = tt.Twin(tt.TwinConfig().replace(axis={"J_L": J_L}, **ideal))
        g = results[case].gains.replace(PP2=0.0, PP3=0.0)
        step = 100e-6
        tr = twin.simulate(g, step_reference(step, 250e-6)).traces
        assert np.max(tr.x) <= step * 1.005, case  # no overshoot beyond 0.5 %
        assert tr.x[-1] == pytest.approx(step, rel=0.02)  # and it gets there


def test_kp_pos_is_on_the_cnc_grid(results):
    for res in results.values():
        kv = res.gains.Kp_pos / tt.units.KP_POS_PER_M_MIN_MM
        assert kv == pytest.approx(round(kv * 2) / 2, abs=1e-9)


def test_the_result_moves_the_right_way(results):
    base, half, double = results["default"], results["half J_L"], results["double J_L"]
    assert half.gains.Kp_vel < base.gains.Kp_vel < double.gains.Kp_vel
    assert half.identification.J_total < base.identification.J_total < double.identification.J_total
    more = results["double backlash"]
    # the extra 12.2 um of backlash shows up in the measured lost motion ...
    assert more.reversal.lost_motion - base.reversal.lost_motion == pytest.approx(12.2e-6, rel=0.2)
    # ... and in the compensated travel PP2 * PP3
    assert more.gains.PP2 * more.gains.PP3 > base.gains.PP2 * base.gains.PP3


def test_reversal_compensation_lowers_the_peaks(results):
    for res in results.values():
        assert res.reversal.peak_with < 0.6 * res.reversal.peak_without


class SealedMachine:
    """Only the Machine protocol: any other access to the axis fails."""

    def __init__(self, twin: tt.Twin) -> None:
        inner = TwinMachine(twin, seed=0)
        self.data = MachineData(**vars(inner.data))
        self.experiments = 0

        def velocity_test(*args):
            self.experiments += 1
            return inner.velocity_test(*args)

        def run(*args):
            self.experiments += 1
            return inner.run(*args)

        self.velocity_test = velocity_test
        self.run = run

    def __getattr__(self, name):
        raise AssertionError(f"Fine Tune reached past the machine boundary: {name}")


def test_fine_tune_never_reads_the_true_parameters(results):
    sealed = fine_tune(SealedMachine(_twin()), seed=0)
    assert sealed.gains == results["default"].gains


def test_deterministic_and_bounded(results):
    again = fine_tune(_twin(), seed=0)
    ref = results["default"]
    assert again.gains == ref.gains and again.experiments == ref.experiments
    assert ref.experiments == sum(s.experiments for s in ref.steps)
    assert ref.experiments == 1 + ref.position.step_tests + len(ref.reversal.trials)
    assert ref.experiments <= 1 + 4 + 22


def test_settings_are_validated():
    with pytest.raises(ValueError, match="speed_offset must be > 0, got -1"):
        FineTuneSettings(speed_offset=-1)


def test_cli_finetune(tmp_path, capsys, results):
    code = main(["finetune", "--json", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["gains"] == {
        k: getattr(results["default"].gains, k)
        for k in ("Kp_pos", "Kp_vel", "Ki_vel", "PP2", "PP3", "f_H")
    }
    assert data["experiments"] == results["default"].experiments
    assert data["margins"]["velocity_phase_margin_deg"] >= 45
    assert (tmp_path / "bode.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "finetune.json").read_text()) == data
    code = main(["finetune"])
    out = capsys.readouterr().out
    assert code == 0 and "(m/min)/mm" in out and "experiments on the axis" in out


def test_finetune_through_the_common_interface(results, short_ref):
    problem = TuningProblem(tt.Twin(), short_ref)
    run = tune(problem, "finetune", seed=0)
    assert run.gains == results["default"].gains
    assert run.result.nfev == results["default"].experiments and run.method == "finetune"
    with pytest.raises(ValueError, match="finetune has no option 'speed'"):
        tune(problem, "finetune", seed=0, options={"speed": 1})
