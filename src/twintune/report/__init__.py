"""Figures and reports. Plotting never runs the twin; it draws what it is given."""

from ._figures import plot_bode, plot_simulation

__all__ = ["plot_bode", "plot_simulation"]
