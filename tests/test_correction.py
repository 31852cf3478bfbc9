"""Kernel gradient correction (physics.correction): the matrix algebra against NumPy, and the
pressure force of a pool at rest, which the correction makes exact in the interior."""
import numpy as np
import numba as nb
import pytest

from sphnb.options import FLUID
from sphnb.physics import correction as C
from sphnb.solver import Simulation
from sphnb.state import moment_columns

from conftest import case_from


@nb.njit
def _compiled(m, v, w, d, s):
    return C.inverse(m), C.matvec(m, v), C.blend(m, w), C.outer_axpy(m, s, d), C.mean_matvec(m, C.inverse(m), v)


@pytest.mark.parametrize("dim", [2, 3])
def test_matrix_helpers_agree_with_numpy_compiled_and_plain(dim):
    rng = np.random.default_rng(dim)
    a = rng.normal(size=(dim, dim)) + 3 * np.eye(dim)
    v, d = rng.normal(size=dim), rng.normal(size=dim)
    m, w, s = tuple(a.ravel()), 0.3, -0.7
    expect = (np.linalg.inv(a).ravel(), a @ v, (w * a + (1 - w) * np.eye(dim)).ravel(),
              (a + s * np.outer(d, d)).ravel(), 0.5 * (a + np.linalg.inv(a)) @ v)
    for got in (_compiled(m, tuple(v), w, tuple(d), s),
                (C.inverse(m), C.matvec(m, v), C.blend(m, w), C.outer_axpy(m, s, d), C.mean_matvec(m, C.inverse(m), v))):
        for g, e in zip(got, expect):
            assert np.allclose(g, e, rtol=1e-12, atol=1e-12)


@nb.njit
def _compiled_products(a, b, s, u, w):
    return C.matmul(a, b), C.outer2_axpy(a, s, u, w), C.velocity_gradient(a, b)


@pytest.mark.parametrize("dim", [2, 3])
def test_matrix_products_agree_with_numpy_compiled_and_plain(dim):
    rng = np.random.default_rng(10 + dim)
    a, b = rng.normal(size=(2, dim, dim))
    u, w = rng.normal(size=(2, dim))
    s = 0.4
    expect = ((a @ b).ravel(), (a + s * np.outer(u, w)).ravel(), (a @ b).ravel())
    args = (tuple(a.ravel()), tuple(b.ravel()), s, tuple(u), tuple(w))
    for got in (_compiled_products(*args), (C.matmul(*args[:2]), C.outer2_axpy(args[0], s, u, w),
                                            C.velocity_gradient(*args[:2]))):
        for g, e in zip(got, expect):
            assert np.allclose(g, e, rtol=1e-12, atol=1e-12)


def test_support_weight_blends_from_the_surface_to_the_interior():
    assert C.support_weight(0.7 * 2, 2) == 0.0
    assert C.support_weight(0.96 * 2, 2) == 1.0
    assert 0.0 < C.support_weight(0.85 * 2, 2) < 1.0


def _rest_accelerations(tmp_path, *overrides, walls=False):
    case = case_from("validation/hydrostatic", "lattice.spacing=0.04", *overrides)
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.initialise()  # a fresh run: sorts, then evaluates the rates of the initial state
    s = sim.state
    f = s.kind == FLUID
    x, y = s.x[f, 0], s.x[f, 1]
    # beyond the reach of the walls and the surface, whose one-sided sums the correction blends out
    interior = (y > 3 * case.h) & (y < 1.0 - 3 * case.h) & (x > 3 * case.h) & (x < case.tank.width - 3 * case.h)
    if walls:  # everything out of the surface's reach, the rows at the floor and walls included
        interior = y < 1.0 - 3 * case.h
    return s.acc[f][interior], s.work.moments[f][interior]


def test_a_pool_at_rest_is_in_equilibrium_with_the_correction(tmp_path):
    """On the square lattice at h = 1.3 dx the kernel's moment matrix is 0.974 I, so without
    the correction the interior of a pool at its hydrostatic density accelerates downwards at
    2.6 % of g (measured 0.256 m/s^2 with physics.kernel_correction = false; the pool then
    settles by compressing; the 0.974 is checked through B_i below). With it the interior is in
    equilibrium to round-off, and B_i is the inverse of 0.974 I there. Down to
    the floor and beside the walls too: the walls enter with their tile areas (with m_w / rho_w
    the floor row fell at 0.23 g)."""
    acc, colour = _rest_accelerations(tmp_path / "corrected", "physics.kernel_correction=true")
    assert np.max(np.abs(acc)) < 1e-6 * 9.81
    near_walls, _ = _rest_accelerations(tmp_path / "walls", "physics.kernel_correction=true", walls=True)
    assert np.max(np.abs(near_walls)) < 3e-4 * 9.81  # measured 1.1e-3 m/s^2 in the floor row
    col = moment_columns(2, True)
    b = colour[:, col.correction:col.correction + 4]
    assert np.allclose(b[:, [1, 2]], 0.0, atol=1e-10)
    assert np.allclose(b[:, [0, 3]], 1 / 0.97392, rtol=2e-4)
