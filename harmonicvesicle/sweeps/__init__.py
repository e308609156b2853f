"""Sweeps: grids of reduced-model points or of spectral-model scenes, computed through the runtime's executor
(in this process, a local pool or dask) into one netCDF file.

Stage: sweeps (studies front end; above runtime, below the cli and the plots, which import only the names
exported here). Modules: ``common`` (axes, [numerics], output checks, shared by both kinds), ``reduced``
(the reduced-model sweep), ``spectral_spec`` / ``spectral_parse`` (the spectral sweep file),
``spectral_points`` (the points' scenes), ``search_point`` / ``noisy_point`` (one point),
``point_store`` (the crash-safe partial store), ``spectral_dataset`` (the file) and ``spectral`` (one
point computed, the sweep run)."""

from harmonicvesicle.sweeps.common import (NUMERICS, Axis, check_numeric, check_writable, write_atomic)
from harmonicvesicle.sweeps.point_store import (PointStore, failed_record, partial_dir)
from harmonicvesicle.sweeps.reduced import (Sweep, classify_grid, load_sweep, model_parameter_grid, run_sweep,
                                            sweep_from_dict, tt_boundaries)
from harmonicvesicle.sweeps.spectral import (compute_point, ensure_kernels, run_spectral_sweep)
from harmonicvesicle.sweeps.spectral_dataset import (assemble, flow_kind, summary_counts)
from harmonicvesicle.sweeps.spectral_parse import (load_spectral_sweep, spectral_sweep_from_dict)
from harmonicvesicle.sweeps.spectral_points import (point_scene)
from harmonicvesicle.sweeps.spectral_spec import (DEFAULT_RETRIES, SearchOptions, SpectralSweep, options_dict)

__all__ = ['Axis', 'DEFAULT_RETRIES', 'NUMERICS', 'PointStore', 'SearchOptions', 'SpectralSweep', 'Sweep', 'assemble',
           'check_numeric', 'check_writable', 'classify_grid', 'compute_point', 'ensure_kernels', 'failed_record',
           'flow_kind', 'load_spectral_sweep', 'load_sweep', 'model_parameter_grid', 'options_dict', 'partial_dir', 'point_scene',
           'run_spectral_sweep', 'run_sweep', 'spectral_sweep_from_dict', 'summary_counts', 'sweep_from_dict',
           'tt_boundaries', 'write_atomic']
