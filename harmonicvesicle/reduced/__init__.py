"""The reference two-variable models (LTV, KFM, DBPVM): right-hand sides, a compiled
integrator, fixed points, regime classification and bifurcation lines."""

from .regimes import ClassifyOptions, classify, classify_batch  # noqa: F401
from .integrate import solve, solve_many  # noqa: F401
from .models import MODELS, model_parameters  # noqa: F401
