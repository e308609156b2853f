"""The reference two-variable models (LTV, KFM, DBPVM): right-hand sides, a compiled
integrator, fixed points, regime classification and bifurcation lines."""

from harmonicvesicle.reduced.integrate import solve, solve_many
from harmonicvesicle.reduced.models import MODELS, model_parameters
from harmonicvesicle.reduced.regimes import ClassifyOptions, classify, classify_batch

__all__ = ["ClassifyOptions", "classify", "classify_batch", "solve", "solve_many", "MODELS", "model_parameters"]
