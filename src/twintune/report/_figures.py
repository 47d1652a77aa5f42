"""Matplotlib figures with axes, units and legends, saved as PNG.

Figures are built on ``matplotlib.figure.Figure`` directly, not pyplot, so drawing a report
never changes the caller's backend or global state.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["plot_simulation"]


def plot_simulation(
    results: Mapping[str, object], path: str | Path, *, title: str | None = None
) -> Path:
    """Reference, following error and current of ``SimulationResult``s, by label.

    Three stacked panels sharing the time axis: the reference position (mm), the
    following error (um) and the commanded current (A), one line per result.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"plot file must end in .png, got {str(path)!r}")
    fig = Figure(figsize=(10, 7.5))
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1.4, 1.4]})
    if not results:
        raise ValueError("plot_simulation needs at least one result")
    first_result = next(iter(results.values()))
    first = first_result.traces
    axes[0].plot(first.t, first.x_ref * 1e3, color="0.2", lw=1.0, label="reference")
    axes[0].set_ylabel("position (mm)")
    for name, res in results.items():
        label = _label(name, res)
        axes[1].plot(res.traces.t, res.traces.error * 1e6, lw=0.7, label=label)
        axes[2].plot(res.traces.t, res.traces.i_cmd, lw=0.7, label=label)
    axes[1].set_ylabel("following error (µm)")
    axes[2].set_ylabel("current command (A)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or f"Twin simulation on reference '{first_result.reference_name}'")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _label(name: str, res) -> str:
    m = res.metrics
    text = f"{name}: maxE {m.max_error * 1e6:.2f} µm"
    return text + (" (aborted)" if m.aborted else "")
