"""sphnb: weakly compressible SPH with an acoustic Riemann solver, compiled with Numba."""

__version__ = "0.1.0"
