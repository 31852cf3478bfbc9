"""The pair Riemann solvers pass the unit checks of docs/method.md ("Pair states") and reduce to classic WCSPH."""
import numpy as np
import pytest

from sphnb.output import list_frames, read_frame
from sphnb.physics.riemann import reconstructed_jump, riemann_acoustic, riemann_limited, riemann_reconstructed
from sphnb.solver import Simulation

from conftest import case_from

RHO, C = 1000.0, 40.0


def acoustic(ul, ur, pl, pr, rl=RHO, rr=RHO):
    return riemann_acoustic(ul, ur, pl, pr, rl * C, rr * C)


def limited(ul, ur, pl, pr, rl=RHO, rr=RHO):
    return riemann_limited(ul, ur, pl, pr, 0.5 * (rl + rr), C)


SOLVERS = [acoustic, limited]


@pytest.mark.parametrize("solver", SOLVERS)
def test_equal_states_give_the_state(solver):
    p, u = solver(0.7, 0.7, 1234.0, 1234.0)
    assert p == pytest.approx(1234.0) and u == pytest.approx(0.7)


@pytest.mark.parametrize("solver, expected", [
    (acoustic, 600.0 + 0.5 * RHO * C * 2.0),  # p* = mean p + Z (U_L - U_R) / 2 for equal impedances
    (limited, 600.0 + 0.5 * RHO * 6.0 * 2.0),  # beta = 3 (U_L - U_R) = 6 m/s < c
])
def test_approaching_pair_raises_pressure(solver, expected):
    p, u = solver(1.0, -1.0, 500.0, 700.0)  # U_L - U_R > 0: approaching
    assert p == pytest.approx(expected, rel=1e-14)
    assert u == pytest.approx(-200.0 / (2 * RHO * C), rel=1e-14)  # the mean speed 0 plus the pressure jump's


def test_the_limiter_caps_the_dissipation_at_the_acoustic_value():
    p, _ = limited(30.0, -30.0, 500.0, 700.0)  # 3 (U_L - U_R) = 180 m/s > c: beta = c
    assert p == pytest.approx(acoustic(30.0, -30.0, 500.0, 700.0)[0], rel=1e-14)


def test_expanding_pair_limited_has_no_dissipation():
    p, _ = limited(-1.0, 1.0, 500.0, 700.0)
    assert p == pytest.approx(600.0)
    p_ac, _ = acoustic(-1.0, 1.0, 500.0, 700.0)
    assert p_ac < 600.0


@pytest.mark.parametrize("solver", SOLVERS)
def test_swapping_i_and_j_leaves_the_interface_state(solver):
    # swapping the pair reverses n, so normal velocities change sign
    ul, ur, pl, pr = 0.3, -0.8, 900.0, 100.0
    p1, u1 = solver(ul, ur, pl, pr, 1001.0, 999.0)
    p2, u2 = solver(-ur, -ul, pr, pl, 999.0, 1001.0)
    assert p1 == pytest.approx(p2, rel=1e-12) and u1 == pytest.approx(-u2, rel=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
def test_pressure_jump_moves_interface_to_low_pressure(solver):
    _, u = solver(0.0, 0.0, 2000.0, 1000.0)  # left high: interface moves right (+n)
    assert u > 0.0
    _, u = solver(0.0, 0.0, 1000.0, 2000.0)
    assert u < 0.0


def test_limiter_caps_at_the_acoustic_value():
    # strong compression: beta = min(3 dU, c) = c, the full acoustic dissipation
    p_l, _ = limited(100.0, -100.0, 0.0, 0.0)
    p_a, _ = acoustic(100.0, -100.0, 0.0, 0.0)
    assert p_l == pytest.approx(p_a)


def test_reduction_to_classic_wcsph():
    """With p* = (p_i + p_j)/2 and v* = (v_i + v_j)/2 the balance terms are classic WCSPH."""
    rng = np.random.default_rng(0)
    vi, vj, grad = rng.normal(size=(3, 2))
    rho_i, rho_j, m_j, p_i, p_j = 1010.0, 990.0, 0.2, 3000.0, 1000.0
    v_star = 0.5 * (vi + vj)
    p_star = 0.5 * (p_i + p_j)
    cont = 2 * rho_i * (m_j / rho_j) * (vi - v_star) @ grad
    assert cont == pytest.approx(rho_i * (m_j / rho_j) * (vi - vj) @ grad)
    mom = -2 * m_j * p_star / (rho_i * rho_j) * grad
    assert np.allclose(mom, -m_j * (p_i + p_j) / (rho_i * rho_j) * grad)


def test_surface_force_polynomial_matches_the_cosine():
    """The pair force evaluates cos(1.5 pi r/R) by a Chebyshev polynomial (physics.py)."""
    import math

    from sphnb.physics.pairwise import pair_surface_force

    for r in np.linspace(0.0, 0.999, 500):
        assert pair_surface_force(r, 1.0, 2.0) == pytest.approx(2.0 * math.cos(1.5 * math.pi * r), abs=1e-14)
    assert pair_surface_force(1.0, 1.0, 2.0) == 0.0


# ------------------------------------------------------------------ reconstructed states

def _linear_pair(grad, r=0.013, angle=0.7, v_i=(0.2, -0.1)):
    """A pair of particles in the velocity field v = v_i + grad (x - x_i)."""
    e = np.array([np.cos(angle), np.sin(angle)])  # e_ij = (x_i - x_j) / r
    x_j = -r * e
    v_j = np.asarray(v_i) + grad @ x_j
    u_l, u_r = -np.dot(v_i, e), -np.dot(v_j, e)
    return u_l - u_r, r, tuple(e), tuple(grad.ravel())


def test_reconstruction_removes_the_jump_of_a_linear_field():
    """du_rec = du + (r/2) e.(G_i + G_j) e vanishes for v = A x, whatever the pair's direction:
    smooth flow (a shear, a compression, a rotation) meets no dissipation."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.normal(scale=5.0, size=(2, 2))
        du, r, e, g = _linear_pair(a, angle=rng.uniform(0, 2 * np.pi))
        assert abs(du) > 1e-4  # the raw states do differ ...
        assert reconstructed_jump(du, r, e, g, g) == pytest.approx(0.0, abs=1e-14)  # ... their reconstruction not


def test_the_limited_reconstructed_jump_keeps_the_raw_sign_and_never_exceeds_it():
    rng = np.random.default_rng(4)
    for _ in range(200):
        du = rng.normal()
        g_i, g_j = (tuple(rng.normal(scale=50.0, size=4)) for _ in range(2))
        e = rng.normal(size=2)
        e = tuple(e / np.linalg.norm(e))
        d = reconstructed_jump(du, 0.02, e, g_i, g_j)
        assert d * du >= 0.0 and abs(d) <= abs(du)


def test_particle_noise_meets_the_plain_solver():
    """A jump no gradient explains (G = 0: a particle moving against still neighbours) gets
    the plain acoustic dissipation, under expansion as well as compression."""
    zero = (0.0,) * 4
    for du in (0.3, -0.3):
        d = reconstructed_jump(du, 0.02, (1.0, 0.0), zero, zero)
        p, u = riemann_reconstructed(du / 2, -du / 2, 500.0, 700.0, d, RHO, C)
        p_a, u_a = acoustic(du / 2, -du / 2, 500.0, 700.0)
        assert p == pytest.approx(p_a) and u == pytest.approx(u_a)


def test_reconstructed_solver_is_symmetric_in_the_pair():
    ul, ur, pl, pr, du = 0.3, -0.8, 900.0, 100.0, 0.6
    p1, u1 = riemann_reconstructed(ul, ur, pl, pr, du, RHO, C)
    p2, u2 = riemann_reconstructed(-ur, -ul, pr, pl, du, RHO, C)  # swapping reverses n; du is U_L - U_R both ways
    assert p1 == pytest.approx(p2, rel=1e-12) and u1 == pytest.approx(-u2, rel=1e-12)


def test_the_reconstructed_riemann_solver_holds_a_nudged_box_at_rest(tmp_path):
    """The pressurised box of `benchmarks/stability.py still` (10 kPa, no gravity, the lattice
    nudged by 1e-3 dx): the limited solver lets the nudge grow into 0.03 m/s of noise by 0.2 s
    (rms 1.2e-3 m/s at 0.1 s, 3.0e-2 at 0.2 s: docs/stability.md); the reconstructed solver
    gives particle-scale noise the plain solver's dissipation and keeps the box at about 8e-5 m/s,
    with no artificial viscosity or Shepard steps to help (the feature set of the diffusion test's
    reference run, so the suite compiles it once). The same run checks the velocity gradient it
    reconstructs with: second-order accurate for a smooth shear."""
    from sphnb.state import moment_columns

    case = case_from("validation/pressurised_box", "physics.scheme=riemann-reconstructed", "time.end=0.3",
                     "physics.alpha=0", "physics.shepard_interval=0")
    sim = Simulation.from_case(case, out_dir=tmp_path / "box")
    sim.run()
    for name, t, _ in list_frames(sim.run_path):
        v = read_frame(sim.run_path, name)["v"]
        assert np.sqrt(np.mean(np.sum(v ** 2, 1))) < 2e-4, t
    s = sim.state
    k = 2 * np.pi / case.tank.width
    s.v[:, 0] = 0.1 * np.sin(k * s.x[:, 1])  # v_x(y): d v_x / d y = 0.1 k cos(k y)
    s.v[:, 1] = 0.0
    sim.passes.colour_gradient(s, sim.prm, sim.grid_params)  # the moments pass, grad v_i included
    col = moment_columns(2, True)
    grad = s.work.moments[:, col.velocity_gradient:col.velocity_gradient + 4]
    exact = 0.1 * k * np.cos(k * s.x[:, 1])
    assert np.max(np.abs(grad[:, 1] - exact)) < 0.01 * 0.1 * k
    assert np.max(np.abs(grad[:, [0, 2, 3]])) < 0.01 * 0.1 * k
