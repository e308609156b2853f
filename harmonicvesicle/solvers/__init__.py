"""Solvers stage: the stepper registry and the steppers (exponential, Lawson, Radau, RK). Imports model only."""
