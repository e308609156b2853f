"""Runtime stage: the plan (made once from a scene), the one run loop, the monitors."""

from harmonicvesicle.runtime.progress import (progress_bar)
from harmonicvesicle.runtime.run import (REGIME_CLASSES, RunFailedError, _tau_s, _window, analyse,
                                         apply_energy_monitor, expansion_errors, make_plan, run_scene)

__all__ = ['REGIME_CLASSES', 'RunFailedError', '_tau_s', '_window', 'analyse', 'apply_energy_monitor',
           'expansion_errors', 'make_plan', 'progress_bar', 'run_scene']
