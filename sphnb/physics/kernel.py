"""Wendland C2 smoothing kernel (Wendland 1995), support radius 2h (docs/method.md, "Kernel").

With q = r/h, 0 <= q <= 2:
    W(r)  = a_D (1 - q/2)^4 (2q + 1),   a_D = 7/(4 pi h^2) in 2-D, 21/(16 pi h^3) in 3-D
    W'(r) = -5 a_D q (1 - q/2)^3 / h
so grad_i W_ij = F(r) x_ij with F = W'(r)/r = -(5 a_D/h^2)(1 - q/2)^3 <= 0.
The dimension enters only through a_D.
"""
import math


from ..jit import term
import numpy as np

SUPPORT = 2.0  # kernel support radius in units of h


def wendland_c2_constant(h, dim):
    """Normalisation a_D so that the kernel integrates to one."""
    if dim == 2:
        return 7.0 / (4.0 * math.pi * h * h)
    if dim == 3:
        return 21.0 / (16.0 * math.pi * h ** 3)
    raise ValueError(f"Wendland C2 is implemented for 2-D and 3-D, not dim={dim}")


@term
def wendland_w(r, h, a_d):
    """Kernel value W(r)."""
    q = r / h
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    t2 = t * t
    return a_d * t2 * t2 * (2.0 * q + 1.0)


@term
def wendland_dw_over_r(r, h, a_d):
    """F(r) = W'(r)/r, so that grad_i W_ij = F(r) x_ij (F <= 0)."""
    q = r / h
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    return -5.0 * a_d * t * t * t / (h * h)


def wendland_dw_over_r_values(r, h, dim):
    """F(r) = W'(r)/r for an array of distances (NumPy; 0 beyond the support)."""
    t = np.clip(1.0 - 0.5 * np.asarray(r, dtype=float) / h, 0.0, None)
    return -5.0 * wendland_c2_constant(h, dim) * t ** 3 / (h * h)


def wendland_values(r, h, dim):
    """W(r) for an array of distances (NumPy; for probes, diagnostics and tests)."""
    q = np.asarray(r, dtype=float) / h
    t = np.clip(1.0 - 0.5 * q, 0.0, None)
    return wendland_c2_constant(h, dim) * t ** 4 * (2.0 * q + 1.0)
