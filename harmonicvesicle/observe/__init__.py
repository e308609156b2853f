"""Observers: the equatorial section, theta, A_q, the regime rule and its codes. Imports model only."""
