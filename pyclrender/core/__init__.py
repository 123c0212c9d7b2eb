"""Core kernels and their numpy references: RNG, direction sampling, BRDFs, spherical harmonics."""
