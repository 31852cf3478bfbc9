"""sphnb: weakly compressible SPH with an acoustic Riemann solver, compiled with Numba."""
import os

__version__ = "0.1.0"

# OpenMP worker threads spin-wait between parallel regions. When another process takes
# a core, the spinning thread holds it while the one with work waits: a step ran 14x
# slower that way. Spinning briefly and then sleeping keeps the idle speed within a few
# per cent and the contended slowdown near the 2x of losing a core
# (benchmarks/threading_layers.py). Set before numba starts its threads; a user's own
# setting wins.
if "GOMP_SPINCOUNT" not in os.environ and "OMP_WAIT_POLICY" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = "3000"
