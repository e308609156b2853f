"""Model stage: the spectral drift, tension and constraint, exact geometry. Imports kernels (tables) only."""
