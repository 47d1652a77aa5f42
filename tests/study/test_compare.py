"""The study: a quick compare, its files, the report, export, measured traces, Ctrl-C."""

import json

import numpy as np
import pytest

import twintune as tt
import twintune.tuning
from twintune.cli import main
from twintune.report import FIGURES, ReportError, render_report
from twintune.study import MachineDeviation, compare, machine_config, read_measured

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """finetune, gwo and pso with two seeds, on a short reference and a small budget."""
    out = tmp_path_factory.mktemp("study")
    ref = tt.references.reversal_test(cycles=1)
    comp = compare(methods=("finetune", "gwo", "pso"), seeds=2, budget=60, reference=ref)
    comp.save(out)
    render_report(out)
    return comp, out, json.loads((out / "results.json").read_text())


def test_files_are_written(quick):
    _, out, _ = quick
    for name in ["results.json", "traces.npz", "summary.md", "report.html", *FIGURES]:
        assert (out / name).is_file(), name
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name


def test_results_content(quick):
    comp, _, data = quick
    assert data["methods"] == ["finetune", "gwo", "pso"] and data["seeds"] == [1, 2]
    assert len(data["runs"]) == 6
    for run in data["runs"]:
        assert set(run["gains"]) == set(tt.twin.GAIN_NAMES)
        for plant in ("twin", "machine"):
            assert run[plant]["max_error"] > 0 and np.isfinite(run[plant]["iau"])
        assert run["nfev"] == (60 if run["method"] != "finetune" else run["nfev"])
        assert run["wall_time_s"] > 0
    # the machine is a different plant: the same gains give different indices
    ft = data["runs"][0]
    assert ft["twin"]["max_error"] != ft["machine"]["max_error"]
    # improvements are computed from the medians, the paper's figures stand beside them
    imp = data["improvement_over_finetune_percent"]["gwo"]["twin"]["max_error"]
    med = {
        m: np.median([r["twin"]["max_error"] for r in data["runs"] if r["method"] == m])
        for m in ("finetune", "gwo")
    }
    assert imp == pytest.approx(100 * (med["finetune"] - med["gwo"]) / med["finetune"])
    assert data["paper"]["twin"]["max_error"] == 66.4
    assert set(data["rank_tests"]) == {
        "pso vs gwo",
        "finetune vs gwo",
        "gwo vs finetune",
        "pso vs finetune",
    }
    assert 0 <= data["rank_tests"]["pso vs gwo"]["twin"]["p_value"] <= 1


def test_the_gains_on_the_machine_are_re_simulated(quick):
    comp, _, data = quick
    machine = tt.Twin(machine_config(tt.TwinConfig(), MachineDeviation()))
    run = data["runs"][-1]
    m = machine.simulate(tt.Gains(**run["gains"]), comp.reference).metrics
    assert m.max_error == run["machine"]["max_error"]


def test_report_states_the_papers_figures(quick):
    _, out, _ = quick
    page = (out / "report.html").read_text()
    assert "paper: +66.4 %" in page and "data:image/png;base64," in page
    assert page.count("<img") == len(FIGURES) and "src='fig" not in page  # self-contained
    md = (out / "summary.md").read_text()
    assert "| gwo |" in md and "Mann–Whitney" in md


def test_report_renders_again_from_the_files_alone(quick, capsys):
    _, out, _ = quick
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").is_file()


def test_report_errors(tmp_path):
    with pytest.raises(ReportError, match="has no results.json"):
        render_report(tmp_path)
    (tmp_path / "results.json").write_text("{}")
    with pytest.raises(ReportError, match="not the results of `twintune compare`"):
        render_report(tmp_path)
    assert main(["report", str(tmp_path)]) == 2


def test_export_parameter_sheet(quick, capsys):
    _, out, data = quick
    code = main(
        ["export", "--gains", str(out / "results.json"), "--method", "gwo", "--seed", "2", "--json"]
    )
    assert code == 0
    sheet = {p["name"]: p for p in json.loads(capsys.readouterr().out)["parameters"]}
    gains = next(r["gains"] for r in data["runs"] if r["method"] == "gwo" and r["seed"] == 2)
    assert sheet["Kp_pos"]["cnc"] == pytest.approx(gains["Kp_pos"] / (1000 / 60))
    assert sheet["PP3"]["cnc"] == pytest.approx(gains["PP3"] * 1e3)
    assert main(["export", "--gains", str(out / "results.json"), "--method", "gwo"]) == 0
    assert "(m/min)/mm" in capsys.readouterr().out
    assert main(["export", "--gains", str(out / "results.json")]) == 2
    assert "--method is needed" in capsys.readouterr().err
    assert main(["export", "--gains", str(out / "results.json"), "--method", "x"]) == 2


def _write_recording(path, ref, tr):
    np.savetxt(
        path,
        np.column_stack([ref.t[: tr.t.size], tr.x_ref, tr.x_ref - tr.error, tr.i_cmd]),
        delimiter=",",
        header="time,reference,position,current",
        comments="",
    )


def test_measured_recording_gives_the_same_indices(tmp_path, capsys, short_ref):
    res = tt.Twin().simulate(tt.Gains.preset("paper-ft"), short_ref)
    path = tmp_path / "cnc.csv"
    _write_recording(path, short_ref, res.traces)
    run = read_measured(path)
    assert run.metrics.max_error == pytest.approx(res.metrics.max_error, rel=1e-9)
    assert run.metrics.itae == pytest.approx(res.metrics.itae, rel=1e-9)
    assert run.metrics.iau == pytest.approx(res.metrics.iau, rel=0.05)  # 250 us current
    assert main(["indices", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"]["max_error"] == pytest.approx(
        res.metrics.max_error
    )


def test_measured_recording_errors(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time,reference,position\n0,0,0\n1,1,1\n")
    with pytest.raises(ValueError, match="missing column 'current'"):
        read_measured(path)
    path.write_text("time,reference,position,current\n0,0,0,0\n1,0,0,0\n1.5,0,0,0\n")
    with pytest.raises(ValueError, match="not uniform"):
        read_measured(path)


def test_compare_with_a_measured_run(tmp_path, capsys, short_ref):
    res = tt.Twin().simulate(tt.Gains.preset("paper-ft"), short_ref)
    csv = tmp_path / "gwo.csv"
    _write_recording(csv, short_ref, res.traces)
    out = tmp_path / "out"
    code = main(
        [
            "compare",
            "--methods",
            "finetune,gwo",
            "--budget",
            "20",
            "--reference",
            "reversal",
            "--measured",
            f"gwo={csv}",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    data = json.loads((out / "results.json").read_text())
    assert data["measured"]["gwo"]["metrics"]["max_error"] == pytest.approx(res.metrics.max_error)
    assert "twin / machine" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--methods", "gwo,bogus"], "--methods: unknown method 'bogus'"),
        (["--measured", "gwo"], "--measured must be METHOD=FILE.csv"),
        (["--measured", "pso=x.csv"], "'pso', which is not in --methods"),
        (["--seeds", "0"], "Invalid value for '--seeds'"),
    ],
)
def test_compare_errors(capsys, args, message):
    assert main(["compare", "--budget", "20", *args]) == 2
    assert message in capsys.readouterr().err


def test_machine_file(tmp_path, capsys):
    good = tmp_path / "m.toml"
    good.write_text("[machine]\nJ_L_rel = 0.3\ntau_i_factor = 2.0\n")
    dev = MachineDeviation.from_toml(good)
    assert dev.J_L_rel == 0.3 and dev.F_C_rel == MachineDeviation().F_C_rel
    cfg = machine_config(tt.TwinConfig(), dev)
    assert cfg.axis.J_L == pytest.approx(4.2e-4 * 1.3) and cfg.axis.tau_i == pytest.approx(4e-4)
    assert cfg.control.F_C_nom == tt.AxisParameters().F_C  # the drive keeps its setting
    assert cfg.sensing.seed == 1
    bad = tmp_path / "b.toml"
    bad.write_text("[machine]\nJ_L = 0.3\n")
    with pytest.raises(ValueError, match="unknown key 'machine.J_L'"):
        MachineDeviation.from_toml(bad)
    assert main(["compare", "--machine", str(bad)]) == 2
    assert "--machine:" in capsys.readouterr().err


def test_interrupt_keeps_the_finished_methods(tmp_path):
    def on_event(kind, method, seed, payload):
        if kind == "start" and method == "gwo":
            raise KeyboardInterrupt

    comp = compare(
        methods=("finetune", "gwo"),
        budget=20,
        reference=tt.references.reversal_test(cycles=1),
        on_event=on_event,
    )
    assert comp.interrupted and [r.method for r in comp.runs] == ["finetune"]
    comp.save(tmp_path)
    render_report(tmp_path)
    assert "interrupted" in (tmp_path / "report.html").read_text()


def test_default_study_gwo_beats_fine_tune_within_the_constraints(tmp_path, capsys):
    """`twintune compare` on the defaults: FT and GWO 20 x 100 on the 32.768 s reference."""
    assert main(["compare", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "results.json").read_text())
    ft, gwo = (next(r for r in data["runs"] if r["method"] == m) for m in ("finetune", "gwo"))
    assert gwo["nfev"] == 2000
    assert gwo["twin"]["max_error"] < 0.6 * ft["twin"]["max_error"]  # a clear margin
    assert gwo["twin"]["itae"] <= 1.05 * ft["twin"]["itae"]
    assert gwo["twin"]["iau"] <= 1.05 * ft["twin"]["iau"]
    assert gwo["machine"]["max_error"] < ft["machine"]["max_error"]  # and it holds up
    problem = tt.tuning.TuningProblem(
        tt.Twin(), tt.references.default(), reference_gains=tt.Gains(**ft["gains"])
    )
    assert problem.evaluate(list(gwo["gains"].values())).feasible[0]
    for name in FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000
    assert "paper: +66.4 %" in (tmp_path / "report.html").read_text()
