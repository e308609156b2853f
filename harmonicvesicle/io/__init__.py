"""I/O stage: crash-safe files, the run writer and reader."""
