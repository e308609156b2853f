"""Figures: run reports, comparisons, renders, phase diagrams."""

from harmonicvesicle.plots.compare import (compare_files)
from harmonicvesicle.plots.phase_diagram import (experimental_dividers, plot_spectral_sweep, plot_sweep)
from harmonicvesicle.plots.render import (RenderSettings, render_run)
from harmonicvesicle.plots.report import (write_report)

__all__ = ['RenderSettings', 'compare_files', 'experimental_dividers', 'plot_spectral_sweep',
           'plot_sweep', 'render_run', 'write_report']
