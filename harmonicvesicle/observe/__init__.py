"""Observers: the equatorial section, theta, A_q, the regime rule and its codes. Imports model only."""

from harmonicvesicle.observe.regimes import (REGIME_FLAG_MEANINGS, REGIME_FLAG_VALUES, REGIME_NAMES, TR, TT,
                                             TT_NEGATIVE_PSI, TU, UNDETERMINED, flag_attrs, regime_name)
from harmonicvesicle.observe.section import (PERIOD_METHODS, PERIOD_REASONS, contour_observables, equatorial_radius,
                                             equilibrium_section_spectrum, projected_section_spectrum,
                                             regime_from_inclination, section_observables, summarize_stretch,
                                             thermal_spectrum, uniform_phi)

__all__ = ['PERIOD_METHODS', 'PERIOD_REASONS', 'REGIME_FLAG_MEANINGS', 'REGIME_FLAG_VALUES', 'REGIME_NAMES', 'TR',
           'TT', 'TT_NEGATIVE_PSI', 'TU', 'UNDETERMINED', 'contour_observables', 'equatorial_radius',
           'equilibrium_section_spectrum', 'flag_attrs', 'projected_section_spectrum', 'regime_from_inclination',
           'regime_name', 'section_observables', 'summarize_stretch', 'thermal_spectrum', 'uniform_phi']
