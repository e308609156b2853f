"""Analysis stage: the statistics of recorded observables: spectra, periods, intermittency, the
summary of a stretch and the window of a segment (and, in summary, the per-segment and ensemble
analysis of a run). May import errors, observe, numpy, scipy and xarray; never runtime, io or later
stages. The legacy Burg period rule (analysis.legacy_burg, needs statsmodels) is not imported here."""

from harmonicvesicle.analysis.intermittency import Intermittency, dwell_runs, intermittency, regime_windows
from harmonicvesicle.analysis.periods import (PEAK_ALPHA, PEAK_NW, PERIOD_METHODS, PERIOD_REASONS, SpectralPeak,
                                              StretchPeriod, WindingPeriod, multitaper_spectrum, oscillation_period,
                                              pi_passage_times, spectral_peak, stretch_period, unwrap_inclination,
                                              winding_period)
from harmonicvesicle.analysis.spectra import (equilibrium_mode_variances, equilibrium_section_spectrum,
                                              large_S_tension, projected_section_spectrum, stretch_spectra,
                                              thermal_spectrum, thermal_spectrum_large_q)
from harmonicvesicle.analysis.stretch import StretchSummary, segment_window, summarize_stretch
from harmonicvesicle.analysis.summary import (REGIME_CLASSES, AnalysisSpec, analyse, as_dataset, as_variables,
                                              summary_variables)

__all__ = ['AnalysisSpec', 'REGIME_CLASSES', 'analyse', 'as_dataset', 'as_variables', 'summary_variables',
           'Intermittency', 'PEAK_ALPHA', 'PEAK_NW', 'PERIOD_METHODS', 'PERIOD_REASONS', 'SpectralPeak',
           'StretchPeriod', 'StretchSummary', 'WindingPeriod', 'dwell_runs', 'equilibrium_mode_variances',
           'equilibrium_section_spectrum', 'intermittency', 'large_S_tension', 'multitaper_spectrum',
           'oscillation_period', 'pi_passage_times', 'projected_section_spectrum', 'regime_windows',
           'segment_window', 'spectral_peak', 'stretch_period', 'stretch_spectra', 'summarize_stretch',
           'thermal_spectrum', 'thermal_spectrum_large_q', 'unwrap_inclination', 'winding_period']
