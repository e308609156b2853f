"""Figures: run reports, comparisons, renders, phase diagrams."""
