"""Density diffusion, delta-SPH with the hydrostatic correction (physics.diffusion): the sign of
the pair term, mass-weighted conservation (sum_i V_i D_i = 0), that it smooths a noisy density
field, and that a fluid at rest in hydrostatic balance is left alone."""
import numpy as np
import pytest

from sphnb.case import parse_case
from sphnb.physics.diffusion import density_diffusion_pair, hydrostatic_density_difference
from sphnb.physics.kernel import wendland_c2_constant, wendland_dw_over_r
from sphnb.solver import Simulation

from conftest import SQUARE_LATTICE, case_text

def box(delta):
    """A periodic box at rest, without gravity."""
    return case_text("diffusion_box", tank={"width": 0.4, "height": 0.4, "periodic": [True, True]},
                     lattice=SQUARE_LATTICE,
                     fluid=[{"lower": [0.0, 0.0], "upper": [0.4, 0.4], "hydrostatic": False}],
                     physics={"gravity": [0.0, 0.0], "c0": 10.0, "alpha": 0.0, "xsph": 0.0, "shepard_interval": 0,
                              "density_diffusion": delta},
                     time={"end": 0.1})


def tank(delta):
    """A pool at its hydrostatic start."""
    return case_text("diffusion_tank", tank={"width": 0.4, "height": 0.5}, lattice=SQUARE_LATTICE,
                     fluid=[{"lower": [0.0, 0.0], "upper": [0.4, 0.4]}],
                     physics={"c0": 20.0, "density_diffusion": delta}, time={"end": 0.1})


def test_pair_term_signs():
    """A denser neighbour raises rho_i (F < 0); the hydrostatic difference of a neighbour
    below (x_ij = (0, +dy), g = (0, -g)) is positive, and it cancels a matching density jump."""
    f = -3.0
    assert density_diffusion_pair(1000.0, 1001.0, 0.0, 1e-4, f) > 0
    assert density_diffusion_pair(1001.0, 1000.0, 0.0, 1e-4, f) < 0
    rho_h = hydrostatic_density_difference(1000.0, 20.0, 20.0, (0.0, -9.81), (0.0, 0.02))
    assert rho_h == pytest.approx(1000.0 * 9.81 * 0.02 / 400.0)
    assert density_diffusion_pair(1000.0, 1000.0 + rho_h, rho_h, 1e-4, f) == 0.0


def rates(tmp_path, text, delta, perturb=None):
    sim = Simulation.from_case(parse_case(text(delta)), out_dir=tmp_path / f"d{delta}")
    if perturb is not None:
        sim.state.rho[:] = perturb(sim.state)
    sim.initialise()
    return sim.state


def noisy(state):
    return 1000.0 + np.random.default_rng(3).normal(0.0, 2.0, state.n)


def test_diffusion_conserves_volume_weighted_density_and_smooths_it(tmp_path):
    off = rates(tmp_path, box, 0.0, noisy)
    on = rates(tmp_path, box, 0.1, noisy)
    np.testing.assert_array_equal(off.rho, on.rho)
    d = on.drho - off.drho  # the diffusion term D_i alone
    vol = on.m / on.rho
    assert np.max(np.abs(d)) > 1.0  # it acts on a 2 kg/m^3 noise ...
    assert abs(np.sum(vol * d)) < 1e-9 * np.sum(vol * np.abs(d))  # ... conserving sum V_i D_i ...
    assert np.sum((on.rho - on.rho.mean()) * vol * d) < 0  # ... and damping the variance
    assert np.corrcoef(d, on.rho - on.rho.mean())[0, 1] < -0.5


def test_a_hydrostatic_tank_is_not_diffused(tmp_path):
    """At the hydrostatic start the corrected term is a small fraction of what the uncorrected
    delta-SPH term gives beside the free surface and the walls, where its sums are one-sided."""
    off = rates(tmp_path, tank, 0.0)
    on = rates(tmp_path, tank, 0.1)
    fluid = on.kind == 0
    d = (on.drho - off.drho)[fluid]
    x, rho, vol = on.x[fluid], on.rho[fluid], (on.m / on.rho)[fluid]
    h = parse_case(tank(0.1)).h
    a_d = wendland_c2_constant(h, 2)
    # the uncorrected term, by brute force over the fluid: delta h c0 sum_j V_j (-2 F) (rho_j - rho_i)
    r = np.hypot(*(x[:, None, :] - x[None, :, :]).transpose(2, 0, 1))
    f = np.vectorize(lambda q: wendland_dw_over_r(q, h, a_d) if 0 < q < 2 * h else 0.0)(r)
    plain = 0.1 * h * 20.0 * np.sum(vol[None, :] * -2.0 * f * (rho[None, :] - rho[:, None]), axis=1)
    assert np.max(np.abs(plain)) > 0.05
    assert np.max(np.abs(d)) < 0.02 * np.max(np.abs(plain))
