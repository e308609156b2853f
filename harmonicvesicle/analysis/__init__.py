"""Analysis stage: per-stretch statistics, spectra, periods, intermittency, summaries."""
