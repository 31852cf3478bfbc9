"""The per-step health checks judge a fluid particle against where each wall model really is,
and periodic positions wrap into [0, L) for every input."""
import numpy as np
import pytest

from sphnb.grid import wrap_into_period
from sphnb.integrate import FAIL_DOMAIN, FAIL_WALL
from sphnb.options import FLUID
from sphnb.solver import Simulation

from conftest import case_from


def corner_particle(sim):
    """The fluid row nearest the lower left corner."""
    s = sim.state
    fluid = np.flatnonzero(s.kind == FLUID)
    return int(fluid[np.argmin(s.x[fluid, 0] + s.x[fluid, 1])])


def health_with(sim, row, position):
    s = sim.state
    saved = s.x[row].copy()
    s.x[row] = position
    code, _, _ = sim.integrator.inspect(s.particles, sim.prm, s.work.materials, sim.ctl, sim.report,
                                        s.work.cell_of, False)
    s.x[row] = saved
    return code


@pytest.mark.parametrize("wall", ["dummy", "repulsive"])
def test_wall_check_allows_what_the_wall_model_allows(tmp_path, wall):
    """Dummy walls: a fluid particle may reach the first dummy layer, half a layer spacing dw
    behind the wall line (the classic dam break was stopped by a particle 6 micrometres past
    x = 0). Repulsive row: a quarter of the nearest spacing behind it. Beyond that, and below
    the floor, the run stops; above the walls' top a splash may rise inside the wall lines,
    and one beyond them has gone over the wall and left the domain."""
    sim = Simulation.from_case(case_from("hydrostatic", "lattice.spacing=0.04", f"tank.wall={wall}"),
                               out_dir=tmp_path)
    sim.initialise()
    i = corner_particle(sim)
    y = sim.state.x[i, 1]
    allowed = 0.5 * sim.scene.wall_spacing if wall == "dummy" else 0.25 * sim.case.nearest_spacing
    assert health_with(sim, i, (-6e-6, y)) == 0
    assert health_with(sim, i, (-0.9 * allowed, y)) == 0
    assert health_with(sim, i, (-1.1 * allowed, y)) == FAIL_WALL
    assert health_with(sim, i, (sim.case.tank.width + 1.1 * allowed, y)) == FAIL_WALL
    assert health_with(sim, i, (0.5, -1.1 * allowed)) == FAIL_WALL
    assert health_with(sim, i, (0.5 * allowed, sim.case.tank.height + 0.1)) == 0  # above the tank
    assert health_with(sim, i, (-1.1 * allowed, sim.case.tank.height + 0.1)) == FAIL_DOMAIN  # over the wall


@pytest.mark.parametrize("x", [-1e-17, -0.0, 0.0, 1.0, 1.0 - 1e-17, -1e-300, 3.0, -2.5, 1.0 - 2 ** -53])
def test_periodic_wrap_lands_in_the_period(x):
    """x - L floor(x/L) turned -1e-17 into L, which the grid rejects as outside the domain."""
    y = wrap_into_period(x, 1.0)
    assert 0.0 <= y < 1.0


def test_a_particle_just_below_a_periodic_seam_stays_in_the_domain(tmp_path):
    """Through the compiled drift and the sort: a particle at x = -1e-17 in a periodic box (the
    Taylor-Green box with the coarse Taylor-Green test's scheme, so the suite compiles it once)."""
    sim = Simulation.from_case(case_from("validation/taylor_green", "lattice.spacing=0.05", "physics.scheme=riemann-limited",
                                         "physics.declumping=0"), out_dir=tmp_path)
    sim.initialise()
    s = sim.state
    s.x[0] = (-1e-17, -1e-17)
    s.v[0] = 0.0
    s.drift[0] = 0.0
    s.acc[0] = 0.0
    sim.integrator.drift_half(s.particles, sim.grid_params, sim.ctl, 0.0, True)  # Verlet's drift
    length = sim.case.tank.width
    assert np.all((s.x >= 0.0) & (s.x < length))
    bad, _ = sim.integrator.sort_particles(s.particles, s.work, sim.grid_params, s.v, s.rho)
    assert bad == -1


def test_nearest_distance_is_exact():
    from sphnb.diagnostics import nearest_distance

    rng = np.random.default_rng(5)
    for n, dim in ((2, 2), (40, 2), (400, 2), (200, 3)):
        x = rng.random((n, dim))
        d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
        d[np.diag_indices(n)] = np.inf
        assert nearest_distance(x) == pytest.approx(d.min(), rel=1e-12)
    assert nearest_distance(np.zeros((1, 2))) == np.inf
