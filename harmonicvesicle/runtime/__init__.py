"""Runtime stage: the plan (made once from a scene), the one run loop, the monitors."""
