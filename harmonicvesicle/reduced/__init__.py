"""The reference two-variable models (LTV, KFM, DBPVM): right-hand sides, a compiled
integrator, fixed points, regime classification and bifurcation lines."""

from .integrate import solve, solve_many
from .models import MODELS, model_parameters
from .regimes import ClassifyOptions, classify, classify_batch

__all__ = ["ClassifyOptions", "classify", "classify_batch", "solve", "solve_many", "MODELS", "model_parameters"]
