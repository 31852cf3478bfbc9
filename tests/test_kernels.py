"""Wendland C2 kernel: normalisation, lattice consistency and gradient symmetry (docs/method.md, "Kernel")."""
import math

import numpy as np
import pytest

from sphnb.physics.kernel import (SUPPORT, wendland_c2_constant, wendland_dw_over_r, wendland_dw_over_r_values,
                                  wendland_values, wendland_w)


def radial_integral(h, dim, n=20001):
    r = np.linspace(0.0, SUPPORT * h, n)
    a = wendland_c2_constant(h, dim)
    w = np.array([wendland_w(ri, h, a) for ri in r])
    shell = 2 * math.pi * r if dim == 2 else 4 * math.pi * r ** 2
    return np.trapezoid(w * shell, r)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("h", [0.01, 0.026021529, 1.0])
def test_kernel_integrates_to_one(dim, h):
    assert radial_integral(h, dim) == pytest.approx(1.0, abs=1e-7)


def test_kernel_vanishes_at_support_and_gradient_matches_derivative():
    h = 0.026
    a = wendland_c2_constant(h, 2)
    assert wendland_w(SUPPORT * h, h, a) == 0.0
    assert wendland_dw_over_r(SUPPORT * h, h, a) == 0.0
    for r in np.linspace(0.1 * h, 1.9 * h, 7):
        eps = 1e-7 * h
        numeric = (wendland_w(r + eps, h, a) - wendland_w(r - eps, h, a)) / (2 * eps)
        assert wendland_dw_over_r(r, h, a) * r == pytest.approx(numeric, rel=1e-6)


# measured lattice errors: square h = 1.3 dx: sum VW = 1.0105, gradient identity 0.974;
# the paper's staggered lattice with h = 1.84 dx: 1.000, 0.996
@pytest.mark.parametrize("kind,ratio,tol", [("square", 1.3, 0.03), ("staggered", 1.84, 0.006)])
def test_lattice_partition_of_unity_and_gradient_identity(kind, ratio, tol):
    """sum_j V_j W_ij = 1 and sum_j V_j x_ij (x) grad_i W_ij = -I on a full lattice.

    (the identity is often written with x_ji; with grad_i W_ij pointing from i
    towards j, the sign is -I for x_ij = x_i - x_j and +I for x_ji.)"""
    s = 0.02
    base = np.array([(i, j) for i in range(-8, 9) for j in range(-8, 9)], float) * s
    pts = np.concatenate([base, base + 0.5 * s]) if kind == "staggered" else base
    area = s * s / (2 if kind == "staggered" else 1)
    nearest = s / math.sqrt(2) if kind == "staggered" else s
    h = ratio * nearest
    a = wendland_c2_constant(h, 2)
    r = np.hypot(pts[:, 0], pts[:, 1])
    w = np.array([wendland_w(ri, h, a) for ri in r])
    assert np.sum(area * w) == pytest.approx(1.0, abs=tol)
    f = np.array([wendland_dw_over_r(ri, h, a) for ri in r])
    x_ij = -pts  # particle i at the origin
    grad = f[:, None] * x_ij
    m = np.einsum("j,ja,jb->ab", np.full(len(pts), area), x_ij, grad)
    assert np.allclose(m, -np.eye(2), atol=tol)


def test_gradient_is_antisymmetric():
    rng = np.random.default_rng(1)
    h = 0.03
    a = wendland_c2_constant(h, 2)
    for _ in range(50):
        xi, xj = rng.uniform(0, 0.05, 2), rng.uniform(0, 0.05, 2)
        r = np.linalg.norm(xi - xj)
        g_ij = wendland_dw_over_r(r, h, a) * (xi - xj)
        g_ji = wendland_dw_over_r(r, h, a) * (xj - xi)
        assert np.array_equal(g_ij, -g_ji)


@pytest.mark.parametrize("dim", [2, 3])
def test_numpy_kernel_values_match_the_compiled_ones(dim):
    """wendland_values and wendland_dw_over_r_values (NumPy, for diagnostics) are the compiled
    W and F = W'/r, zero beyond the support."""
    h = 0.013
    r = np.linspace(0.0, 2.5 * h, 51)
    a_d = wendland_c2_constant(h, dim)
    assert np.allclose(wendland_values(r, h, dim), [wendland_w(x, h, a_d) for x in r], rtol=1e-14, atol=0.0)
    assert np.allclose(wendland_dw_over_r_values(r, h, dim), [wendland_dw_over_r(x, h, a_d) for x in r],
                       rtol=1e-14, atol=0.0)
