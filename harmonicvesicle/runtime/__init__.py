"""Runtime stage: the plan (made once from a scene; nothing reads the scene after it), the one run
loop (advance -> monitor -> observe -> consumers), the monitors, the executor of many tasks, and
``run_scene``, the main job. May import every stage below it: config, kernels, model, solvers,
observe, analysis, io."""

from harmonicvesicle.runtime.executor import (SCHEDULER_TIMEOUT_S, TaskFailedError, connect_scheduler, error_message,
                                             one_line, run_tasks)
from harmonicvesicle.runtime.loop import Chunk, LoopState, RecordBuffer, run_loop
from harmonicvesicle.runtime.monitors import EXTRA_RECORDS, EnergyMonitor, apply_energy_monitor, expansion_errors
from harmonicvesicle.runtime.plan import RunPlan, make_plan
from harmonicvesicle.runtime.progress import progress_bar
from harmonicvesicle.runtime.run import PartialEnsembleError, RunFailedError, failure_summary, read_partial, run_scene
from harmonicvesicle.runtime.step_choice import accuracy_step, cached_accuracy_step, pilot_key

__all__ = ['SCHEDULER_TIMEOUT_S', 'TaskFailedError', 'connect_scheduler', 'error_message', 'one_line', 'run_tasks',
           'Chunk', 'EXTRA_RECORDS', 'EnergyMonitor', 'LoopState', 'PartialEnsembleError', 'RecordBuffer', 'RunFailedError', 'RunPlan',
           'accuracy_step', 'apply_energy_monitor', 'cached_accuracy_step', 'pilot_key', 'expansion_errors', 'failure_summary', 'make_plan',
           'progress_bar', 'read_partial', 'run_loop', 'run_scene']
