"""Measured vesicles: the records of a measurement (one row per frame, as a run's records).

Stage: measured. Owns :class:`MeasuredRecords`, what the contour detection or a contour file gives the
observers: time, frame status, radius about the centroid, centroid, and what the detection measured.
Imports numpy and the measured settings only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harmonicvesicle.measured.settings import FRAME_OK


@dataclass
class MeasuredRecords:
    """The records of a measurement: per frame time [s], status (FRAME_STATUS), the radius about the centroid
    [um] at n_phi angles (NaN rows where missing), the centroid [um] in frame axes, the area [um^2]; and what
    the detection measured (contrast, edge slope, pixel noise) with the settings that produced them."""

    time: np.ndarray
    status: np.ndarray
    radius: np.ndarray
    centroid: np.ndarray
    source: str
    pixel_size_um: float | None
    frame_interval_s: float
    kind: str                                   # "frames" or "contours"
    settings: dict = field(default_factory=dict)
    contrast: np.ndarray | None = None
    slope: np.ndarray | None = None
    noise: np.ndarray | None = None
    notes: list = field(default_factory=list)

    @property
    def missing(self) -> np.ndarray:
        return self.status != FRAME_OK
