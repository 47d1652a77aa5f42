"""The ``twintune`` command line. The only module that parses arguments or prints.

Every command returns normally or raises; ``main`` turns any error in the user's input into
one line on stderr and exit status 2 (an interrupted run exits 130). A traceback reaching a
user is a bug.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from typing import Any

import click
from rich.console import Console
from rich.table import Table

from . import references
from .metrics import DISPLAY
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
    return 0


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run()
