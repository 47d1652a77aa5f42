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
import numpy as np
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


_STORE_OPTIONS = [
    click.option(
        "--store",
        "store_url",
        default=None,
        metavar="URL",
        help="Record every evaluation in a study store, e.g. sqlite:///study.db.",
    ),
    click.option(
        "--study", "study_name", default=None, metavar="NAME", help="The study's name in the store."
    ),
    click.option(
        "--resume",
        is_flag=True,
        help="Continue the study NAME where it stopped (settings not given on the "
        "command line are taken from the store).",
    ),
]


def _store_options(f):
    for option in reversed(_STORE_OPTIONS):
        f = option(f)
    return f


def _open_study(
    command: str,
    store_url: str | None,
    study_name: str | None,
    resume: bool,
    args: dict[str, Any],
    config_path: str | None,
    extra: dict[str, Any],
):
    """Open the store and the study; on --resume, fill in the stored settings.

    Returns (store, study, args, config); store and study are None without --store.
    """
    from .study import Store, StoreError

    if store_url is None:
        if study_name or resume:
            raise UserError("--study and --resume need --store URL")
        return None, None, args, _load_config(config_path)
    if not study_name:
        raise UserError("--store needs --study NAME")
    try:
        store = Store(store_url)
    except StoreError as exc:
        raise UserError(f"--store: {exc}") from None
    study = store.study(study_name)
    ctx = click.get_current_context()
    if resume:
        if study is None:
            store.close()
            raise UserError(
                f"--resume: there is no study {study_name!r} in {store_url}; drop "
                "--resume to start it"
            )
        prov = study.provenance
        if prov.get("command") != command:
            store.close()
            raise UserError(
                f"--resume: study {study_name!r} was made by `twintune "
                f"{prov.get('command')}`, not `twintune {command}`"
            )
        for key, stored in prov["args"].items():
            given = ctx.get_parameter_source(key) == click.core.ParameterSource.COMMANDLINE
            current = json.loads(json.dumps(args.get(key)))
            if given and current != stored:
                store.close()
                raise UserError(
                    f"--{key.replace('_', '-')}: study {study_name!r} was started "
                    f"with {stored!r}, got {current!r}; drop the option to resume "
                    "with the stored value"
                )
            args[key] = stored
        cfg = TwinConfig.from_toml_string(prov["config_toml"], source=f"study {study_name}")
        if config_path is not None and _load_config(config_path) != cfg:
            store.close()
            raise UserError(
                f"--config: {config_path} differs from the configuration study "
                f"{study_name!r} was started with"
            )
        store.set_study_state(study.id, "running")
        return store, store.study(study_name), args, cfg
    cfg = _load_config(config_path)
    from . import __version__

    provenance = {
        "command": command,
        "args": json.loads(json.dumps(args)),
        "config_toml": cfg.to_toml(),
        "twintune_version": __version__,
        "python": sys.version.split()[0],
    } | extra
    try:
        study = store.create_study(study_name, provenance)
    except StoreError as exc:
        store.close()
        raise UserError(f"--study: {exc}") from None
    return store, study, args, cfg


def _close_study(store, study, interrupted: bool) -> None:
    if store is not None:
        store.set_study_state(study.id, "interrupted" if interrupted else "finished")
        store.close()


_OBJECTIVE_OPTIONS = [
    click.option(
        "--itae-margin",
        type=click.FloatRange(min=0),
        default=0.05,
        show_default=True,
        help="How much worse than the reference gains ITAE may be (fraction).",
    ),
    click.option(
        "--iau-margin",
        type=click.FloatRange(min=0),
        default=0.05,
        show_default=True,
        help="How much worse than the reference gains IAU may be (fraction).",
    ),
    click.option(
        "--min-phase-margin",
        type=click.FloatRange(0, 90),
        default=30.0,
        show_default=True,
        help="Least phase margin of both loops (deg; 0 = off).",
    ),
    click.option(
        "--min-gain-margin",
        type=click.FloatRange(0, 40),
        default=6.0,
        show_default=True,
        help="Least gain margin of both loops (dB; 0 = off).",
    ),
]


def _objective_options(f):
    """The objective's options, the same on every command that tunes."""
    for option in reversed(_OBJECTIVE_OPTIONS):
        f = option(f)
    return f


def _objective(
    itae_margin: float, iau_margin: float, min_phase_margin: float, min_gain_margin: float
):
    from .tuning import Objective

    return Objective(
        itae_margin=itae_margin,
        iau_margin=iau_margin,
        min_phase_margin=min_phase_margin,
        min_gain_margin_db=min_gain_margin,
    )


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
@_objective_options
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
@_store_options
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
    min_phase_margin: float,
    min_gain_margin: float,
    raw_options: tuple[str, ...],
    out_dir: str | None,
    as_json: bool,
    store_url: str | None,
    study_name: str | None,
    resume: bool,
) -> None:
    """Tune K = [Kp_pos, Kp_vel, Ki_vel, PP2, PP3, f_H] on the twin."""
    from .study import tune as run_tune
    from .study import write_results
    from .tuning import TuningProblem

    args = {
        "method": method,
        "pop_size": pop_size,
        "iterations": iterations,
        "budget": budget,
        "seed": seed,
        "reference_text": reference_text,
        "reference_gains": reference_gains,
        "itae_margin": itae_margin,
        "iau_margin": iau_margin,
        "min_phase_margin": min_phase_margin,
        "min_gain_margin": min_gain_margin,
        "raw_options": list(raw_options),
    }
    store, study, args, cfg = _open_study(
        "tune",
        store_url,
        study_name,
        resume,
        args,
        config_path,
        {"executor": executor, "seeds": [seed]},
    )
    method, pop_size, iterations, budget = (
        args["method"],
        args["pop_size"],
        args["iterations"],
        args["budget"],
    )
    seed, reference_text, reference_gains = (
        args["seed"],
        args["reference_text"],
        args["reference_gains"],
    )
    itae_margin, iau_margin = args["itae_margin"], args["iau_margin"]
    min_phase_margin, min_gain_margin = args["min_phase_margin"], args["min_gain_margin"]
    raw_options = tuple(args["raw_options"])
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
        objective=_objective(itae_margin, iau_margin, min_phase_margin, min_gain_margin),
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
            store=store,
            study=study,
        )
    _close_study(store, study, run.interrupted)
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


def _parse_measured(items: tuple[str, ...], methods: tuple[str, ...]) -> dict[str, Any]:
    from .study import read_measured

    out = {}
    for item in items:
        if "=" not in item:
            raise UserError(f"--measured must be METHOD=FILE.csv, got {item!r}")
        method, path = (s.strip() for s in item.split("=", 1))
        if method not in methods:
            raise UserError(f"--measured names {method!r}, which is not in --methods")
        try:
            out[method] = read_measured(path)
        except ValueError as exc:
            raise UserError(f"--measured: {exc}") from None
    return out


@cli.command()
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None)
@click.option(
    "--methods",
    default="finetune,gwo",
    show_default=True,
    help="Comma-separated: finetune and any of gwo, pso, de, cmaes, random, nelder-mead.",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 1000),
    default=1,
    show_default=True,
    help="Seeds 1..N for every method (N > 1: medians, spread and rank tests).",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=2000,
    show_default=True,
    help="Twin evaluations per optimizer run (the paper's GWO: 20 x 100).",
)
@click.option("--reference", "reference_text", default="default", show_default=True)
@click.option(
    "--machine",
    "machine_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="A TOML file whose [machine] table says how the machine differs from the "
    "twin (see docs); default: 10 % more load inertia, 20 % more friction, "
    "25 % more backlash, viscous friction, a 1.5x slower current loop.",
)
@click.option(
    "--measured",
    "measured_items",
    multiple=True,
    metavar="METHOD=FILE.csv",
    help="A real CNC's recording of METHOD's gains (time, reference, position, "
    "current); its indices join the report. Repeatable.",
)
@click.option(
    "--executor",
    type=click.Choice(["local", "processes", "dask", "ray"]),
    default="local",
    show_default=True,
)
@_objective_options
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="twintune-out",
    show_default=True,
    help="Folder for results.json, the figures and the report.",
)
@_store_options
def compare(
    config_path: str | None,
    methods: str,
    seeds: int,
    budget: int,
    reference_text: str,
    machine_path: str | None,
    measured_items: tuple[str, ...],
    executor: str,
    itae_margin: float,
    iau_margin: float,
    min_phase_margin: float,
    min_gain_margin: float,
    out_dir: str,
    store_url: str | None,
    study_name: str | None,
    resume: bool,
) -> None:
    """Fine Tune against GWO (and peers) on the twin and on the machine, with the report."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .report import render_report
    from .study import MachineDeviation
    from .study import compare as run_compare

    args = {
        "methods": methods,
        "seeds": seeds,
        "budget": budget,
        "reference_text": reference_text,
        "machine_path": machine_path,
        "itae_margin": itae_margin,
        "iau_margin": iau_margin,
        "min_phase_margin": min_phase_margin,
        "min_gain_margin": min_gain_margin,
    }
    store, study, args, cfg = _open_study(
        "compare", store_url, study_name, resume, args, config_path, {"executor": executor}
    )
    methods, seeds, budget = args["methods"], args["seeds"], args["budget"]
    reference_text, machine_path = args["reference_text"], args["machine_path"]
    itae_margin, iau_margin = args["itae_margin"], args["iau_margin"]
    min_phase_margin, min_gain_margin = args["min_phase_margin"], args["min_gain_margin"]
    ref = _parse_reference(reference_text, cfg.control.T_s1)
    names = tuple(m.strip() for m in methods.split(",") if m.strip())
    allowed = ["finetune", *METHODS]
    bad = [m for m in names if m not in allowed]
    if not names or bad:
        raise UserError(
            f"--methods: unknown method {bad[0] if bad else methods!r}; allowed: "
            f"{', '.join(allowed)}"
        )
    try:
        dev = MachineDeviation.from_toml(machine_path) if machine_path else MachineDeviation()
    except ValueError as exc:
        raise UserError(f"--machine: {exc}") from None
    measured = _parse_measured(measured_items, names)
    objective = _objective(itae_margin, iau_margin, min_phase_margin, min_gain_margin)
    bar = Progress(
        TextColumn("[bold]{task.description:<18}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[best]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
    )
    tasks: dict[tuple[str, int], Any] = {}

    def on_event(kind: str, method: str, seed: int, payload: Any) -> None:
        key = (method, seed)
        if kind == "start":
            tasks[key] = bar.add_task(f"{method} seed {seed}", total=None, best="")
        elif kind == "progress":
            e = payload.best_max_error
            bar.update(
                tasks[key],
                completed=payload.nfev,
                total=payload.budget,
                best=f"best maxE {e * 1e6:.2f} µm" if e == e else "",
            )
        elif kind == "done":
            bar.update(
                tasks[key],
                completed=payload.result.nfev,
                total=payload.result.nfev,
                best=f"maxE {payload.metrics.max_error * 1e6:.2f} µm",
            )

    with bar:
        comp = run_compare(
            cfg,
            methods=names,
            seeds=seeds,
            budget=budget,
            reference=ref,
            deviation=dev,
            objective=objective,
            executor=executor,
            measured=measured,
            on_event=on_event,
            store=store,
            study=study,
        )
    _close_study(store, study, comp.interrupted)
    if not comp.runs:
        raise click.exceptions.Exit(130)
    comp.save(out_dir)
    files = render_report(out_dir)
    _print_comparison(comp.to_dict())
    _out.print(
        f"results, figures, summary.md and report.html written to {out_dir} "
        f"({len(files) + 2} files)"
    )
    if comp.interrupted:
        _out.print("[bold yellow]interrupted[/]: the report covers the runs that finished")
        raise click.exceptions.Exit(130)


def _print_comparison(data: dict[str, Any]) -> None:
    table = Table(
        title="twin / machine" + (", medians over seeds" if len(data["seeds"]) > 1 else "")
    )
    table.add_column("method")
    for key in ("max_error", "itae", "iau"):
        label, _, unit = DISPLAY[key]
        table.add_column(f"{label} ({unit})", justify="right")
    table.add_column("evals", justify="right")
    table.add_column("time (s)", justify="right")
    for m, e in data["summary"].items():
        row = [m]
        for key in ("max_error", "itae", "iau"):
            _, scale, _ = DISPLAY[key]
            row.append(
                " / ".join(f"{e[p][key]['median'] * scale:.4g}" for p in ("twin", "machine"))
            )
        row += [f"{e['nfev_median']:.0f}", f"{e['wall_time_median_s']:.1f}"]
        table.add_row(*row)
    _out.print(table)
    imp = data["improvement_over_finetune_percent"]
    paper = data["paper"]
    for m, e in imp.items():
        t, mc = e["twin"], e["machine"]
        line = (
            f"{m} vs finetune: twin maxE {t['max_error']:+.1f} %, machine maxE "
            f"{mc['max_error']:+.1f} %, ITAE {mc['itae']:+.1f} %, IAU {mc['iau']:+.1f} %"
        )
        if m == "gwo":
            line += (
                f"   (paper: {paper['twin']['max_error']:+.1f} %; machine "
                f"{paper['machine']['max_error']:+.1f} %, {paper['machine']['itae']:+.1f} %,"
                f" {paper['machine']['iau']:+.2f} %)"
            )
        _out.print(line)


@cli.command()
@click.argument("out_dir", type=click.Path(file_okay=False))
def report(out_dir: str) -> None:
    """Render the figures, summary.md and report.html again from OUT_DIR/results.json."""
    from .report import render_report

    files = render_report(out_dir)
    _out.print(f"{len(files)} files written to {out_dir}: " + ", ".join(files))


@cli.command()
@click.option(
    "--gains",
    "results_path",
    type=click.Path(dir_okay=False),
    required=True,
    help="results.json of `compare` or `tune`, or finetune.json.",
)
@click.option("--method", default=None, help="Which method's gains (for a compare file).")
@click.option(
    "--seed",
    type=int,
    default=None,
    help="Which seed (default: the run with the median twin maxE).",
)
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The configuration whose T_s2 converts Ki_vel to Tn.",
)
@click.option("--json", "as_json", is_flag=True)
def export(
    results_path: str, method: str | None, seed: int | None, config_path: str | None, as_json: bool
) -> None:
    """Print the tuned gains as the CNC's parameter sheet (CNC units)."""
    from .units import parameter_sheet

    cfg = _load_config(config_path)
    gains, label = _gains_from_results(results_path, method, seed)
    rows = parameter_sheet(gains, cfg.control.T_s2)
    if as_json:
        click.echo(
            json.dumps(
                {
                    "source": label,
                    "parameters": [
                        {"name": n, "si": si, "si_unit": su, "cnc": c, "cnc_unit": cu}
                        for n, si, su, c, cu in rows
                    ],
                },
                indent=2,
            )
        )
        return
    _out.print(_sheet_table(gains, cfg.control.T_s2, f"CNC parameter sheet: {label}"))


def _gains_from_results(path: str, method: str | None, seed: int | None) -> tuple[Gains, str]:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"--gains: file {path!r} does not exist") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"--gains: {path!r} is not a readable JSON file: {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"--gains: {path!r} holds no gains")
    if "runs" in data:  # compare
        methods = sorted({r["method"] for r in data["runs"]})
        if method is None:
            raise UserError(f"--method is needed for a compare file; one of {', '.join(methods)}")
        runs = [r for r in data["runs"] if r["method"] == method]
        if not runs:
            raise UserError(f"--method {method!r} is not in {path}; one of {', '.join(methods)}")
        if seed is not None:
            chosen = [r for r in runs if r["seed"] == seed]
            if not chosen:
                seeds = ", ".join(str(r["seed"]) for r in runs)
                raise UserError(f"--seed {seed} is not in {path} for {method}; one of {seeds}")
            run = chosen[0]
        else:
            runs = sorted(runs, key=lambda r: r["twin"]["max_error"])
            run = runs[(len(runs) - 1) // 2]
        raw, label = run["gains"], f"{method} seed {run['seed']}"
    elif "best_gains" in data:  # tune
        raw, label = data["best_gains"], f"{data.get('method')} seed {data.get('seed')}"
    elif "gains" in data:  # finetune
        raw, label = data["gains"], "finetune"
    else:
        raise UserError(f"--gains: {path!r} is not a twintune results file")
    try:
        return Gains(**raw), label
    except (TypeError, ValueError) as exc:
        raise UserError(f"--gains: {path!r}: {exc}") from None


@cli.command()
@click.argument("csv_path", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True)
def indices(csv_path: str, as_json: bool) -> None:
    """The performance indices of a CNC recording (CSV: time, reference, position, current)."""
    from .study import read_measured

    try:
        run = read_measured(csv_path)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if as_json:
        click.echo(
            json.dumps(
                {"file": run.name, "period_s": run.period, "metrics": run.metrics.to_dict()},
                indent=2,
            )
        )
        return
    _out.print(f"{run.name}: {run.t.size} samples of {run.period * 1e6:g} us")
    _out.print(_metrics_table({run.name: run.metrics}))


@cli.group()
def studies() -> None:
    """Look into a study store (read-only; works while a run is writing)."""


def _read_store(url: str):
    from .study import Store, StoreError

    try:
        return Store(url, readonly=True)
    except StoreError as exc:
        raise UserError(f"{exc}") from None


@studies.command("list")
@click.argument("store_url", metavar="URL")
@click.option("--json", "as_json", is_flag=True)
def studies_list(store_url: str, as_json: bool) -> None:
    """The studies in the store at URL (sqlite:///path.db)."""
    with _read_store(store_url) as st:
        rows = []
        for study in st.studies():
            runs = st.runs(study.id)
            n = sum(st.counts(r.id)[0] for r in runs)
            rows.append(
                {
                    "name": study.name,
                    "state": study.state,
                    "command": study.provenance.get("command"),
                    "runs": len(runs),
                    "evaluations": n,
                    "started": study.started,
                    "ended": study.ended,
                }
            )
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    table = Table()
    for col in ("name", "state", "command", "runs", "evaluations", "started", "ended"):
        table.add_column(col, justify="right" if col in ("runs", "evaluations") else "left")
    for r in rows:
        table.add_row(
            *[
                str(r[c] if r[c] is not None else "")
                for c in ("name", "state", "command", "runs", "evaluations", "started", "ended")
            ]
        )
    _out.print(table)


def _study_or_fail(st, name: str):
    study = st.study(name)
    if study is None:
        names = ", ".join(s.name for s in st.studies()) or "none"
        raise UserError(f"there is no study {name!r} in {st.url}; studies: {names}")
    return study


@studies.command("show")
@click.argument("store_url", metavar="URL")
@click.argument("name")
@click.option("--json", "as_json", is_flag=True)
def studies_show(store_url: str, name: str, as_json: bool) -> None:
    """A study's provenance and its runs: state, evaluations and best point so far."""
    with _read_store(store_url) as st:
        study = _study_or_fail(st, name)
        runs = []
        for r in st.runs(study.id):
            n, it = st.counts(r.id)
            best = None
            batches = st.batches(r.id)
            if batches:
                X = np.vstack([b[0] for b in batches.values()])
                c = np.concatenate([b[1] for b in batches.values()])
                M = np.vstack([b[2] for b in batches.values()])
                i = int(np.argmin(c))
                best = {
                    "cost": float(c[i]),
                    "max_error": float(M[i, 0]),
                    "gains": dict(zip(GAIN_NAMES, X[i].tolist(), strict=True)),
                }
            elif r.result:
                best = {
                    "cost": r.result.get("best_cost"),
                    "max_error": r.result.get("metrics", {}).get("max_error"),
                    "gains": r.result.get("best_gains"),
                }
            runs.append(
                {
                    "method": r.method,
                    "seed": r.seed,
                    "state": r.state,
                    "evaluations": n,
                    "iterations": n and it,
                    "best": best,
                    "started": r.started,
                    "ended": r.ended,
                }
            )
    info = {
        "name": study.name,
        "state": study.state,
        "started": study.started,
        "ended": study.ended,
        "provenance": {k: v for k, v in study.provenance.items() if k != "config_toml"},
        "runs": runs,
    }
    if as_json:
        click.echo(json.dumps(info, indent=2))
        return
    p = study.provenance
    _out.print(
        f"study [bold]{study.name}[/]: {study.state}, `twintune {p.get('command')}`, "
        f"twintune {p.get('twintune_version')}, started {study.started}"
        + (f", ended {study.ended}" if study.ended else "")
    )
    table = Table()
    for col in ("method", "seed", "state", "evaluations", "best cost", "best maxE (um)"):
        table.add_column(col, justify="left" if col in ("method", "state") else "right")
    for r in runs:
        b = r["best"] or {}
        table.add_row(
            r["method"],
            str(r["seed"]),
            r["state"],
            str(r["evaluations"]),
            f"{b['cost']:.4g}" if b.get("cost") is not None else "",
            f"{b['max_error'] * 1e6:.3f}" if b.get("max_error") is not None else "",
        )
    _out.print(table)


@studies.command("export")
@click.argument("store_url", metavar="URL")
@click.argument("name")
@click.option(
    "--csv",
    "as_csv",
    is_flag=True,
    required=True,
    help="Every evaluation as CSV (the only format for now).",
)
@click.option(
    "--output",
    "-o",
    "output",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write to this file instead of standard output.",
)
def studies_export(store_url: str, name: str, as_csv: bool, output: str | None) -> None:
    """Every evaluation of a study: method, seed, iteration, index, gains, cost, metrics."""
    import csv
    import io

    with _read_store(store_url) as st:
        cols, rows = st.evaluation_rows(_study_or_fail(st, name).id)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(cols)
    writer.writerows(rows)
    if output:
        Path(output).write_text(buf.getvalue(), encoding="utf-8")
        _out.print(f"{len(rows)} evaluations written to {output}")
    else:
        click.echo(buf.getvalue(), nl=False)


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


def _stop_on_sigterm() -> None:
    """SIGTERM (what batch schedulers and `kill` send) stops a run as Ctrl-C does: the
    batch in flight is dropped and what was found is written."""
    import signal
    import threading

    def handler(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status instead of exiting."""
    args = list(sys.argv[1:] if argv is None else argv)
    if argv is None:  # as a program, not when called from Python
        _stop_on_sigterm()
    try:
        # without standalone mode click *returns* the status of an Exit (e.g. 130)
        status = cli.main(args=args, prog_name="twintune", standalone_mode=False)
        if isinstance(status, int):
            return status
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
