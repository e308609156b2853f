"""Measured vesicles: frames, contours, the same observers and analysis as a run."""

from harmonicvesicle.measured.frames import (DetectionSettings, FRAME_STATUS, analyse_input)

__all__ = ['DetectionSettings', 'FRAME_STATUS', 'analyse_input']
