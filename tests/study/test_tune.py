import json

import numpy as np
import pytest

import twintune as tt
from twintune.cli import main
from twintune.study import tune, write_results
from twintune.tuning import TuningProblem


def test_paper_scale_gwo_improves_on_paper_ft(tmp_path, capsys):
    """`twintune tune --method gwo --seed 1`: 20 x 100 on the default reference."""
    code = main(["tune", "--method", "gwo", "--seed", "1", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["method"] == "gwo" and data["seed"] == 1
    assert data["nfev"] == 2000 and data["nit"] == 100
    assert data["settings"]["pop_size"] == 20 and data["settings"]["iterations"] == 100
    assert data["metrics"]["max_error"] < data["reference_metrics"]["max_error"]
    assert data["improvement_percent"]["max_error"] > 30.0
    assert set(data["best_gains"]) == {"Kp_pos", "Kp_vel", "Ki_vel", "PP2", "PP3", "f_H"}
    hist = data["history"]
    assert len(hist["best_cost"]) == 100 and np.all(np.diff(hist["best_cost"]) <= 0)
    assert data["wall_time_s"] > 0 and "[axis]" in data["settings"]["config_toml"]
    # what the file says the gains give is what the twin gives
    m = tt.Twin().simulate(tt.Gains(**data["best_gains"]), tt.references.default()).metrics
    assert m.max_error == data["metrics"]["max_error"]
    out = capsys.readouterr().out
    assert "maxE" in out and "results written to" in out


def test_tune_json_and_every_method(capsys):
    for method in ("gwo", "pso", "de", "cmaes", "random", "nelder-mead"):
        code = main(
            [
                "tune",
                "--method",
                method,
                "--budget",
                "24",
                "--pop",
                "6",
                "--reference",
                "reversal",
                "--json",
            ]
        )
        assert code == 0, method
        data = json.loads(capsys.readouterr().out)
        assert data["method"] == method and 0 < data["nfev"] <= 24
        assert data["metrics"]["max_error"] > 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "gwoo"], "Invalid value for '--method'"),
        (["--budget", "100", "--iters", "3"], "budget (100) must equal pop_size * iterations"),
        (["-o", "variant"], "--option must be KEY=VALUE"),
        (["-o", "varient=demoting"], "gwo has no option 'varient'"),
        (["-o", "variant=wild"], "variant must be one of 'reference', 'demoting', got 'wild'"),
        (["--scheduler", "tcp://x:1"], "--scheduler needs --executor dask or ray"),
        (["--reference-gains", "x"], "--gains: gains must be a preset"),
    ],
)
def test_tune_errors(capsys, args, message):
    code = main(["tune", "--budget", "20", "--reference", "reversal", *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_interrupt_keeps_what_was_found(tmp_path, short_ref):
    problem = TuningProblem(tt.Twin(), short_ref)
    calls = []

    def progress(p):
        calls.append(p.nfev)
        if len(calls) == 3:
            raise KeyboardInterrupt

    run = tune(
        problem, "gwo", seed=2, pop_size=10, iterations=20, progress=progress, catch_interrupt=True
    )
    assert run.interrupted and run.result.status == "interrupted"
    assert run.result.nfev == 30 and len(run.result.history.best) == 3
    path = write_results(run, tmp_path)
    data = json.loads(path.read_text())
    assert data["interrupted"] and data["nfev"] == 30
    calls.clear()
    with pytest.raises(KeyboardInterrupt):  # without catch_interrupt it propagates
        tune(problem, "gwo", seed=2, pop_size=10, iterations=20, progress=progress)


def test_progress_reports_best_max_error(short_ref):
    problem = TuningProblem(tt.Twin(), short_ref)
    seen = []
    run = tune(problem, "pso", seed=0, pop_size=5, iterations=4, progress=seen.append)
    assert [p.nfev for p in seen] == [5, 10, 15, 20] and seen[-1].budget == 20
    assert seen[-1].best_max_error == run.metrics.max_error
    assert run.best_max_error_history == [p.best_max_error for p in seen]
