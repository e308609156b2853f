"""Observe stage: what a microscope sees of a shape: the equatorial section, theta, A_q, the regime rule
on theta and the regime codes (and their names and colours). Imports errors and model only; the
statistics of a recorded stretch are the analysis stage's (harmonicvesicle.analysis)."""

from harmonicvesicle.observe.regimes import (REGIME_COLORS, REGIME_FLAG_MEANINGS, REGIME_FLAG_VALUES, REGIME_NAMES,
                                             TR, TT, TT_NEGATIVE_PSI, TU, UNDETERMINED, flag_attrs, regime_color,
                                             regime_name)
from harmonicvesicle.observe.section import (ContourObservables, as_mode_table, contour_observables,
                                             equatorial_factor, equatorial_harmonics, equatorial_radius,
                                             regime_from_inclination, section_map, section_observables,
                                             uniform_phi, volume_u00)

__all__ = ['ContourObservables', 'REGIME_COLORS', 'REGIME_FLAG_MEANINGS', 'REGIME_FLAG_VALUES', 'REGIME_NAMES',
           'TR', 'TT', 'TT_NEGATIVE_PSI', 'TU', 'UNDETERMINED', 'as_mode_table', 'contour_observables',
           'equatorial_factor', 'equatorial_harmonics', 'equatorial_radius', 'flag_attrs', 'regime_color',
           'regime_from_inclination', 'regime_name', 'section_map', 'section_observables', 'uniform_phi',
           'volume_u00']
