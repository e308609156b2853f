"""Measured vesicles: frames, contours, the same observers and analysis as a run."""
