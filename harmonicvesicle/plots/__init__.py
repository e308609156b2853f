"""Figures: run reports, comparisons, renders, phase diagrams."""

from harmonicvesicle.plots.compare import (compare_files)
from harmonicvesicle.plots.render import (RenderSettings, render_run)
from harmonicvesicle.plots.report import (write_report)

__all__ = ['RenderSettings', 'compare_files', 'render_run', 'write_report']
