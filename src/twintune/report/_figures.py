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


def plot_bode(result, path: str | Path, *, K_t: float, T_s2: float) -> Path:
    """Bode diagram of a Fine Tune run: the measured plant, its fit, the designed open loop,
    and the coherence, with the crossover, the anti-resonance and the resonance marked."""
    import numpy as np

    from ..finetune._frf import coherent_band
    from ..twin._linear import pi_response

    path = Path(path)
    frf, ident, vel = result.frf, result.identification, result.velocity
    f = frf.f
    L = pi_response(vel.Kp_vel, vel.Ki_vel, f, T_s2) * frf.G
    fig = Figure(figsize=(10, 8))
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1.4, 0.8]})

    def db(x):
        return 20 * np.log10(np.maximum(np.abs(x), 1e-300))

    coherent = coherent_band(frf)
    f_top = float(f[coherent][-1])

    def deg(x):
        # phase is meaningful only where the measurement is coherent: elsewhere it is not drawn
        out = np.full(x.shape, np.nan)
        out[coherent] = np.degrees(np.unwrap(np.angle(x[coherent])))
        return out

    model = ident.model(f, K_t)
    ax_m.semilogx(f, db(frf.G), lw=1.0, label="plant G measured (speed / current)")
    ax_m.semilogx(f, db(model), "--", lw=1.0, label="two-mass fit")
    ax_m.semilogx(
        f, db(L), lw=1.0, label=f"open velocity loop, Kp={vel.Kp_vel:.3g}, Tn={vel.Tn * 1e3:.3g} ms"
    )
    ax_m.axhline(0.0, color="0.5", lw=0.6)
    ax_m.set_ylabel("magnitude (dB, (rad/s)/A)")
    ax_p.semilogx(f, deg(frf.G), lw=1.0, label="plant G")
    ax_p.semilogx(f, deg(L), lw=1.0, label=f"open loop: PM {vel.phase_margin:.1f}°")
    ax_p.axhline(-180.0, color="0.5", lw=0.6)
    ax_p.set_ylabel("phase (deg)")
    ax_c.semilogx(f, frf.coherence, lw=1.0, color="0.3")
    ax_c.set_ylim(0, 1.05)
    ax_c.set_ylabel("coherence")
    ax_c.set_xlabel("frequency (Hz)")
    for ax in (ax_m, ax_p, ax_c):
        for fx, name, style in (
            (ident.f_anti, "anti-resonance", ":"),
            (ident.f_res, "resonance", "-."),
            (vel.measured_crossover_hz, "crossover", "--"),
        ):
            ax.axvline(
                fx,
                color="tab:red" if name == "crossover" else "tab:purple",
                ls=style,
                lw=0.8,
                label=f"{name} {fx:.1f} Hz" if ax is ax_m else None,
            )
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(f[0], f_top)

    ax_m.legend(fontsize=8, loc="lower left")
    ax_p.legend(fontsize=8, loc="lower left")
    fig.suptitle(
        f"Fine Tune: velocity-loop frequency response (PRBS around {frf.speed_offset:g} rad/s)"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
