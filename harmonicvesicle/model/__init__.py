"""Model stage: the spectral drift, tension and constraint, exact geometry. Imports kernels (tables) only."""

from harmonicvesicle.model.exact_compiled import (exact_evaluate, geometry_tables, single_thread_blas)
from harmonicvesicle.model.mobility import (add_spin_mobility, check_mobility_valid, cholesky_in_place, mobility_and_derivative,
                                            mobility_divergence, mobility_tensor, mobility_valid_excess_area, mobility_validity_error,
                                            noise_mobility, cholesky_upper_in_place, scaled_mobility_upper,
                                            symmetric_force_rows, symmetric_mobility, add_spin_mobility_into, spin_derivative_times, compact_hydro,
                                            compact_hydro_if_possible,
                                            relative_mobility, scaled_mobility_lower,
                                            smallest_eigenvalue_of_relative_mobility, smallest_relative_mobility)
from harmonicvesicle.model.spectral import (EMPTY_COEF2, EMPTY_INDEX4, SpectralProblem, exact_grid, flow_rates,
                                            functional, hessian_diagonal, model_area_hessian_times, model_drift,
                                            apply_mobility, drift_with_mobility, model_gradients, model_gradients_hessian, model_project, noisy_grid_tolerance, onto_area, problem_from_kernel,
                                            real_harmonics, sphere_state, tension)

__all__ = ['EMPTY_COEF2', 'EMPTY_INDEX4', 'SpectralProblem', 'add_spin_mobility', 'apply_mobility', 'check_mobility_valid',
           'cholesky_in_place', 'mobility_and_derivative', 'mobility_divergence', 'mobility_tensor', 'mobility_valid_excess_area', 'mobility_validity_error', 'noise_mobility',
           'cholesky_upper_in_place', 'scaled_mobility_upper', 'symmetric_force_rows', 'symmetric_mobility',
           'add_spin_mobility_into', 'spin_derivative_times', 'compact_hydro', 'compact_hydro_if_possible', 'drift_with_mobility',
           'relative_mobility', 'scaled_mobility_lower', 'smallest_eigenvalue_of_relative_mobility', 'smallest_relative_mobility', 'exact_evaluate', 'exact_grid', 'flow_rates',
           'functional', 'geometry_tables', 'hessian_diagonal', 'model_area_hessian_times', 'model_drift',
           'model_gradients', 'model_gradients_hessian', 'model_project', 'noisy_grid_tolerance', 'onto_area', 'problem_from_kernel', 'real_harmonics',
           'single_thread_blas', 'sphere_state', 'tension']
