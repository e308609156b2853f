"""harmonicvesicle: lipid vesicles in shear and planar linear flows.

The package holds the runtime library and the command line: parameters and
packages by stage (each opening docstring says what it owns and what it may import):
config (scene, parameters) -> model (spectral drift, exact geometry) -> kernels (the
verified tables of a truncation; codegen on a cache miss) -> solvers -> observe ->
analysis -> io -> runtime (plan, the one run loop) -> sweeps, measured -> plots -> cli;
reduced holds the reference two-ODE models. The symbolic derivation of the spectral model
is the build stage, the top-level :mod:`codegen` package, which imports nothing of this one.
"""

__version__ = "0.1.0"

from harmonicvesicle.errors import ParameterError  # noqa: E402
from harmonicvesicle.config import (DimensionlessGroups, Medium, PlanarFlow, Vesicle,  # noqa: E402
                                               dimensionless_groups, flow_from_groups, resolve)

__all__ = ["ParameterError", "Vesicle", "Medium", "PlanarFlow", "DimensionlessGroups", "dimensionless_groups",
           "flow_from_groups", "resolve", "__version__"]
