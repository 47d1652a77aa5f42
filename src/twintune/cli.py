"""The ``twintune`` command line. The only module that parses arguments or prints.

Every command returns normally or raises; ``main`` turns any error in the user's input into
one line on stderr and exit status 2 (an interrupted run exits 130). A traceback reaching a
user is a bug.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.table import Table

from . import references
from .metrics import DISPLAY
from .optimize import METHODS, check_options
from .twin import GAIN_NAMES, GAIN_UNITS, ConfigError, Gains, Twin, TwinConfig

__all__ = ["main", "run"]

_out = Console(highlight=False)


def _fail(message: str) -> None:
    # click.echo, not rich: an error is one line, never wrapped to the terminal's width
    click.echo(f"error: {message}", err=True)


class UserError(click.ClickException):
    """An error in what the user asked for: printed as one line, exit status 2."""

    exit_code = 2


def _load_config(path: str | None) -> TwinConfig:
    if path is None:
        return TwinConfig()
    try:
        return TwinConfig.from_toml(path)
    except ValueError as exc:
        raise UserError(f"--config: {exc}") from None


def _parse_gains(text: str) -> Gains:
    try:
        return Gains.parse(text)
    except ValueError as exc:
        raise UserError(f"--gains: {exc}") from None


def _parse_reference(text: str, T_s1: float) -> references.Reference:
    try:
        return references.by_name(text, T_s1=T_s1)
    except ValueError as exc:
        raise UserError(f"--reference: {exc}") from None


def _metrics_table(rows: dict[str, Any]) -> Table:
    table = Table()
    table.add_column("index")
    for name in rows:
        table.add_column(name, justify="right")
    for key, (label, scale, unit) in DISPLAY.items():
        table.add_row(
            f"{label} ({unit})", *[f"{getattr(m, key) * scale:.4g}" for m in rows.values()]
        )
    table.add_row("aborted", *["yes" if m.aborted else "no" for m in rows.values()])
    return table


def _gains_dict(g: Gains) -> dict[str, float]:
    return {n: getattr(g, n) for n in GAIN_NAMES}


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="twintune")
def cli() -> None:
    """Tune CNC feed-drive servo axes on a digital twin."""


@cli.command()
@click.option(
    "--gains",
    "gains_text",
    default="paper-ft",
    show_default=True,
    help="A preset (paper-ft, paper-gwo) or six comma-separated numbers "
    "Kp_pos,Kp_vel,Ki_vel,PP2,PP3,f_H in SI units.",
)
@click.option(
    "--reference",
    "reference_text",
    default="default",
    show_default=True,
    help="A built-in reference (default, circle, point-to-point, reversal, hold) "
    "or a CSV file: time (s), position (m)[, velocity (m/s)].",
)
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="A TOML configuration file (see `twintune config show`).",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=None,
    help="Seed of the measurement noise (default: the configuration's).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the reference, error and current traces to this PNG file.",
)
def simulate(
    gains_text: str,
    reference_text: str,
    config_path: str | None,
    seed: int | None,
    as_json: bool,
    plot_path: str | None,
) -> None:
    """Simulate one gain vector on a reference and print the performance indices."""
    cfg = _load_config(config_path)
    gains = _parse_gains(gains_text)
    ref = _parse_reference(reference_text, cfg.control.T_s1)
    if plot_path is not None and not plot_path.lower().endswith(".png"):
        raise UserError(f"--plot must name a .png file, got {plot_path!r}")
    twin = Twin(cfg)
    res = twin.simulate(gains, ref, seed=seed)
    if plot_path is not None:
        from .report import plot_simulation

        plot_simulation({gains_text: res}, plot_path)
    if as_json:
        payload = {
            "gains": _gains_dict(gains),
            "reference": ref.name,
            "duration_s": ref.duration,
            "metrics": res.metrics.to_dict(),
            "units": {
                "gains": dict(zip(GAIN_NAMES, GAIN_UNITS, strict=True)),
                "metrics": "SI (m, m s^2, m s, m^2 s, A s, A)",
            },
        }
        click.echo(json.dumps(payload, indent=2))
        return
    _out.print(f"Twin on reference [bold]{ref.name}[/] ({ref.duration:g} s)")
    _out.print(_metrics_table({gains_text: res.metrics}))
    if res.metrics.aborted:
        _out.print(
            f"[bold red]aborted[/] after {res.metrics.duration:.4g} s: the following "
            "error exceeded control.e_max or the state diverged"
        )
    if plot_path is not None:
        _out.print(f"traces written to {plot_path}")


def _parse_option(text: str) -> tuple[str, Any]:
    """KEY=VALUE with VALUE a number, true/false, a comma-separated list of numbers or text."""
    if "=" not in text:
        raise UserError(f"--option must be KEY=VALUE, got {text!r}")
    key, raw = (t.strip() for t in text.split("=", 1))
    if raw.lower() in ("true", "false"):
        return key, raw.lower() == "true"
    for conv in (int, float):
        try:
            return key, conv(raw)
        except ValueError:
            pass
    if "," in raw:
        try:
            return key, [float(v) for v in raw.split(",")]
        except ValueError:
            pass
    return key, raw


def _progress_bar(label: str):
    """A rich progress bar on stderr; returns (context manager, update function)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("evaluations  best maxE {task.fields[best]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    task = bar.add_task(label, total=None, best="-")

    def update(p) -> None:
        best = f"{p.best_max_error * 1e6:.3f} µm" if p.best_max_error == p.best_max_error else "-"
        bar.update(task, completed=p.nfev, total=p.budget, best=best)

    return bar, update


@cli.command()
@click.option(
    "--method",
    type=click.Choice([*METHODS, "finetune"]),
    default="gwo",
    show_default=True,
    help="The optimizer.",
)
@click.option(
    "--pop",
    "pop_size",
    type=click.IntRange(min=1),
    default=None,
    help="Population (points per iteration); default 20.",
)
@click.option(
    "--iters",
    "iterations",
    type=click.IntRange(min=1),
    default=None,
    help="Iterations; default 100 (the paper's 20 x 100).",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=None,
    help="Twin evaluations in all (instead of --iters).",
)
@click.option("--seed", type=click.IntRange(min=0), default=1, show_default=True)
@click.option(
    "--executor",
    type=click.Choice(["local", "processes", "dask", "ray"]),
    default="local",
    show_default=True,
    help="Where the batches run: this process (numba threads on all cores), a "
    "process pool, a Dask cluster or a Ray cluster.",
)
@click.option(
    "--scheduler",
    default=None,
    help="Address of a running Dask scheduler or Ray head (default: start a local one).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes for processes/dask (default: the number of cores).",
)
@click.option(
    "--reference",
    "reference_text",
    default="default",
    show_default=True,
    help="The reference to tune on (see `twintune simulate --help`).",
)
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None)
@click.option(
    "--reference-gains",
    "reference_gains",
    default="paper-ft",
    show_default=True,
    help="The gains whose ITAE and IAU the tuned gains must not exceed (by more than the margins).",
)
@click.option("--itae-margin", type=click.FloatRange(min=0), default=0.05, show_default=True)
@click.option("--iau-margin", type=click.FloatRange(min=0), default=0.05, show_default=True)
@click.option(
    "--option",
    "-o",
    "raw_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="A method setting, e.g. -o variant=demoting for GWO; repeatable.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Write results.json into this folder.",
)
@click.option("--json", "as_json", is_flag=True, help="Print results.json to stdout.")
def tune(
    method: str,
    pop_size: int | None,
    iterations: int | None,
    budget: int | None,
    seed: int,
    executor: str,
    scheduler: str | None,
    workers: int | None,
    reference_text: str,
    config_path: str | None,
    reference_gains: str,
    itae_margin: float,
    iau_margin: float,
    raw_options: tuple[str, ...],
    out_dir: str | None,
    as_json: bool,
) -> None:
    """Tune K = [Kp_pos, Kp_vel, Ki_vel, PP2, PP3, f_H] on the twin."""
    from .study import tune as run_tune
    from .study import write_results
    from .tuning import Objective, TuningProblem

    cfg = _load_config(config_path)
    ref = _parse_reference(reference_text, cfg.control.T_s1)
    ref_gains = _parse_gains(reference_gains)
    options = dict(_parse_option(o) for o in raw_options)
    if scheduler and executor not in ("dask", "ray"):
        raise UserError(f"--scheduler needs --executor dask or ray, got --executor {executor}")
    ex_opts: dict[str, Any] = {}
    if executor in ("dask", "ray"):
        ex_opts["address"] = scheduler
    if workers and executor in ("processes", "dask", "ray"):
        ex_opts["workers"] = workers
    if method != "finetune":
        try:  # check the method's settings before anything runs
            check_options(method, options).plan(pop_size, iterations, budget)
        except ValueError as exc:
            raise UserError(str(exc)) from None
    problem = TuningProblem(
        Twin(cfg),
        ref,
        reference_gains=ref_gains,
        objective=Objective(itae_margin=itae_margin, iau_margin=iau_margin),
    )
    bar, update = _progress_bar(f"{method} seed {seed}")
    with bar:
        run = run_tune(
            problem,
            method,
            seed=seed,
            pop_size=pop_size,
            iterations=iterations,
            budget=budget,
            executor=executor,
            executor_options=ex_opts,
            options=options,
            progress=update,
            catch_interrupt=True,
        )
    path = write_results(run, out_dir) if out_dir else None
    if as_json:
        click.echo(json.dumps(run.to_dict(), indent=2))
    else:
        _print_tuning(run)
        if path:
            _out.print(f"results written to {path}")
    if run.interrupted:
        raise click.exceptions.Exit(130)


def _print_tuning(run) -> None:
    from .study import improvement

    table = Table(title=None)
    table.add_column("gain")
    table.add_column("unit")
    table.add_column(run.method, justify="right")
    table.add_column("reference", justify="right")
    for name, unit in zip(GAIN_NAMES, GAIN_UNITS, strict=True):
        table.add_row(
            name,
            unit,
            f"{getattr(run.gains, name):.6g}",
            f"{getattr(run.reference_gains, name):.6g}",
        )
    _out.print(table)
    m, r = run.metrics, run.reference_metrics
    rows = Table()
    for col in ("index", run.method, "reference", "improvement"):
        rows.add_column(col, justify="right" if col != "index" else "left")
    for key in ("max_error", "itae", "iau"):
        label, scale, unit = DISPLAY[key]
        rows.add_row(
            f"{label} ({unit})",
            f"{getattr(m, key) * scale:.4g}",
            f"{getattr(r, key) * scale:.4g}",
            f"{improvement(getattr(m, key), getattr(r, key)):+.1f} %",
        )
    _out.print(rows)
    res = run.result
    _out.print(
        f"{res.nfev} twin evaluations, {res.nit} iterations, {res.wall_time:.1f} s "
        f"({res.nfev / max(res.wall_time, 1e-9):.0f} evaluations/s); {res.message}"
    )
    if run.touching_bounds:
        _out.print("best point on a bound: " + "; ".join(run.touching_bounds))


def _sheet_table(gains, T_s2: float, title: str | None = None) -> Table:
    from .units import parameter_sheet

    table = Table(title=title)
    for col in ("parameter", "SI", "unit", "CNC", "CNC unit"):
        table.add_column(col, justify="right" if col in ("SI", "CNC") else "left")
    for name, si, si_unit, cnc, cnc_unit in parameter_sheet(gains, T_s2):
        table.add_row(name, f"{si:.6g}", si_unit, f"{cnc:.6g}", cnc_unit)
    return table


@cli.command()
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Seed of the measurement noise in the procedure's test runs.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Write finetune.json and the Bode plot bode.png into this folder.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def finetune(config_path: str | None, seed: int, out_dir: str | None, as_json: bool) -> None:
    """Tune the axis with the industrial Fine Tune procedure, treating the twin as a machine."""
    from .finetune import fine_tune

    cfg = _load_config(config_path)
    with Console(stderr=True).status("Fine Tune: Bode test, PI design, step and reversal tests"):
        res = fine_tune(Twin(cfg), seed=seed)
    data = res.to_dict()
    if out_dir:
        from .report import plot_bode

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "finetune.json").write_text(json.dumps(data, indent=2), encoding="utf-8")
        plot_bode(res, out / "bode.png", K_t=cfg.axis.K_t, T_s2=cfg.control.T_s2)
    if as_json:
        click.echo(json.dumps(data, indent=2))
        return
    for step in res.steps:
        _out.print(
            f"[bold]{step.name}[/]  ({step.experiments} experiment"
            f"{'s' if step.experiments != 1 else ''})"
        )
        for key, value in {**step.measured, **step.decided}.items():
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            _out.print(f"    {key}: {shown}")
    _out.print(_sheet_table(res.gains, cfg.control.T_s2, "Fine Tune gains"))
    v, p = res.velocity, res.position
    _out.print(
        f"velocity loop: phase margin {v.phase_margin:.1f} deg, gain margin "
        f"{v.gain_margin_db:.1f} dB, crossover {v.measured_crossover_hz:.1f} Hz, "
        f"bandwidth {v.bandwidth_hz:.1f} Hz; position loop: phase margin "
        f"{p.phase_margin:.1f} deg"
    )
    _out.print(f"{res.experiments} experiments on the axis, {res.wall_time:.1f} s")
    if out_dir:
        _out.print(f"finetune.json and bode.png written to {out_dir}")


@cli.group()
def config() -> None:
    """Inspect the twin's configuration."""


@config.command("show")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Show this file's configuration (validated) instead of the defaults.",
)
def config_show(config_path: str | None) -> None:
    """Print the configuration as TOML (the defaults: the paper's Table I)."""
    click.echo(_load_config(config_path).to_toml(), nl=False)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status instead of exiting."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        cli.main(args=args, prog_name="twintune", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except (click.exceptions.Abort, KeyboardInterrupt):
        click.echo("interrupted", err=True)
        return 130
    except click.ClickException as exc:
        _fail(exc.format_message())
        return 2
    except (ConfigError, ValueError, OSError) as exc:
        _fail(str(exc))
        return 2
    except Exception as exc:  # a bug: one line for the user, the traceback on request
        if os.environ.get("TWINTUNE_DEBUG"):
            raise
        _fail(
            f"internal error ({type(exc).__name__}: {exc}); this is a bug in twintune, "
            "please report it (set TWINTUNE_DEBUG=1 to see the traceback)"
        )
        return 1
    return 0


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run()
