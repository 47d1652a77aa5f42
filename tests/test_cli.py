import json
import subprocess
import sys

import numpy as np
import pytest

import twintune as tt
from twintune.cli import main


def run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("preset", ["paper-ft", "paper-gwo"])
def test_simulate_json_prints_finite_metrics(capsys, preset):
    code, out, _ = run(capsys, "simulate", "--gains", preset, "--json")
    assert code == 0
    data = json.loads(out)
    m = data["metrics"]
    assert data["gains"] == dict(
        zip(tt.twin.GAIN_NAMES, tt.Gains.preset(preset).to_array(), strict=True)
    )
    assert not m["aborted"] and m["duration"] == pytest.approx(32.768)
    for key in ("max_error", "itae", "iae", "ise", "iau"):
        assert np.isfinite(m[key]) and m[key] > 0
    # the CLI prints what the library computes
    lib = tt.Twin().simulate(tt.Gains.preset(preset), tt.references.default()).metrics
    assert m["max_error"] == lib.max_error


def test_simulate_table_and_plot(capsys, tmp_path):
    png = tmp_path / "traces.png"
    code, out, _ = run(capsys, "simulate", "--reference", "circle", "--plot", str(png))
    assert code == 0 and "maxE" in out and "aborted" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_simulate_custom_gains_and_config(capsys, tmp_path):
    cfg = tmp_path / "axis.toml"
    cfg.write_text("[axis]\nJ_L = 8.4e-4\n")
    code, out, _ = run(
        capsys,
        "simulate",
        "--gains",
        "66.67,0.29,0.008,0.718,0.008,0.1288",
        "--config",
        str(cfg),
        "--reference",
        "reversal",
        "--json",
    )
    assert code == 0
    heavy = json.loads(out)["metrics"]["max_error"]
    code, out, _ = run(capsys, "simulate", "--reference", "reversal", "--json")
    assert heavy != json.loads(out)["metrics"]["max_error"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--gains", "1,2"], "--gains: gains must be a preset"),
        (["simulate", "--gains", "paper-xx"], "--gains: gains must be a preset"),
        (
            ["simulate", "--reference", "none.csv"],
            "--reference: reference file 'none.csv' does not exist",
        ),
        (
            ["simulate", "--config", "none.toml"],
            "--config: configuration file 'none.toml' does not",
        ),
        (["simulate", "--plot", "x.jpg"], "--plot must name a .png file"),
        (["simulate", "--bogus"], "No such option"),
        (["simulate", "--seed", "-1"], "--seed"),
        (["frobnicate"], "No such command"),
    ],
)
def test_errors_are_one_line_with_status_2(capsys, args, message):
    code, _, err = run(capsys, *args)
    assert code == 2
    assert err.startswith("error: ") and message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_config_value_is_one_line(capsys, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[axis]\nJ_M = -2\n")
    code, _, err = run(capsys, "simulate", "--config", str(cfg))
    assert code == 2 and "axis.J_M must be > 0, got -2" in err and err.count("\n") == 1


def test_config_show_round_trips(capsys, tmp_path):
    code, out, _ = run(capsys, "config", "show")
    assert code == 0 and "[axis]" in out and "(kg m^2)" in out
    assert tt.TwinConfig.from_toml_string(out) == tt.TwinConfig()


def test_console_script_exit_status():
    proc = subprocess.run(
        [sys.executable, "-m", "twintune.cli", "simulate", "--gains", "x"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and proc.stderr.startswith("error: --gains")


def test_an_interrupted_run_exits_with_130(capsys, monkeypatch):
    """The status of a stop by Ctrl-C reaches the shell (click returns it, not raises it)."""
    import twintune.study as study

    real = study.tune

    def interrupted(*args, **kw):
        kw["progress"] = lambda p: (_ for _ in ()).throw(KeyboardInterrupt)
        return real(*args, **kw)

    monkeypatch.setattr(study, "tune", interrupted)
    assert main(["tune", "--budget", "40", "--reference", "reversal"]) == 130
    assert "(Ctrl-C)" in capsys.readouterr().out
