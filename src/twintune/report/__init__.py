"""Figures and reports. Plotting never runs the twin; it draws what it is given."""

from ._figures import plot_bode, plot_simulation
from ._study import FIGURES, ReportError, render_report

__all__ = ["FIGURES", "ReportError", "plot_bode", "plot_simulation", "render_report"]
