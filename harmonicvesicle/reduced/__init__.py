"""The reference two-variable models (LTV, KFM, DBPVM): right-hand sides, a compiled
integrator, fixed points, regime classification and bifurcation lines."""

from harmonicvesicle.reduced.bifurcation import (bifurcation_lines, boundary_by_bisection)
from harmonicvesicle.reduced.fixedpoints import (FP_CLASS_NAMES, FP_CLASS_NEGATIVE_PSI, FP_CLASS_THETA_NEGATIVE,
                                                 FP_CLASS_TT, has_stable)
from harmonicvesicle.reduced.models import (MODELS, model_parameters, required_parameters)

__all__ = ['FP_CLASS_NAMES', 'FP_CLASS_NEGATIVE_PSI', 'FP_CLASS_THETA_NEGATIVE', 'FP_CLASS_TT', 'MODELS',
           'bifurcation_lines', 'boundary_by_bisection', 'has_stable', 'model_parameters', 'required_parameters']
from harmonicvesicle.reduced.integrate import solve, solve_many
from harmonicvesicle.reduced.models import MODELS, model_parameters
from harmonicvesicle.reduced.regimes import ClassifyOptions, classify, classify_batch

__all__ = ["ClassifyOptions", "classify", "classify_batch", "solve", "solve_many", "MODELS", "model_parameters"]
