"""harmonicvesicle: lipid vesicles in shear and planar linear flows.

The package holds the runtime library and the command line: parameters and
dimensionless groups (:mod:`.parameters`), the reference two-ODE models with
their compiled integrator and regime analysis (:mod:`.reduced`), and
parameter sweeps (:mod:`.sweep`). The symbolic derivation of the spectral
model lives in the top-level :mod:`codegen` package.
"""

__version__ = "0.1.0"

from .errors import ParameterError  # noqa: E402
from .parameters import (DimensionlessGroups, Medium, PlanarFlow, Vesicle, dimensionless_groups,  # noqa: E402
                         flow_from_groups, resolve)

__all__ = ["ParameterError", "Vesicle", "Medium", "PlanarFlow", "DimensionlessGroups", "dimensionless_groups",
           "flow_from_groups", "resolve", "__version__"]
