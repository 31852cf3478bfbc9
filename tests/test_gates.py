"""Static gates of the continuum surface force (sphnb.gates): the compiled force on a still
droplet, without a run. Each gate fails when the force, its curvature or its consistency
with the pressure force regresses.

Measured with the shipped model (h = 1.5 dx, sigma = 1 N/m, R = 0.1 m): the balance
pressure gives sigma 1.6 % and 0.66 % high on a ring droplet at R/dx = 15 and 30 (0.27 % at
60, 0.12 % at 120); a 0.05 dx jitter moves it by 0.2 % at R/dx = 30; the slope of the
pressure against 1/R over R = 0.1, 0.15 and 0.2 m gives sigma 1.07 % high from R/dx = 30,
0.42 % from 60; the mode-2 stiffness omega^2 is 1.75 % below 6 sigma / (rho R^3) at
R/dx = 20."""
import math

import numpy as np
import pytest

from sphnb import gates

RADIUS = 0.1


@pytest.mark.parametrize("per_radius, tolerance", [(15, 0.025), (30, 0.01)])
def test_ring_droplet_balances_at_its_laplace_pressure(per_radius, tolerance):
    dx = RADIUS / per_radius
    x, volume = gates.ring_droplet(RADIUS, dx)
    sigma = gates.recovered_sigma(gates.gate_case(RADIUS, dx), x, volume)
    assert abs(sigma - 1.0) < tolerance


def test_the_balance_is_linear_in_sigma_and_the_pressure_is_consistent():
    """Doubling sigma doubles the balance pressure exactly, and with every particle at that
    uniform pressure the force left on the band is small: the surface force uses the pressure
    force's own colour gradient (factor 2, no fitted factor)."""
    dx = RADIUS / 15
    x, volume = gates.ring_droplet(RADIUS, dx)
    one = gates.gate_case(RADIUS, dx, sigma=1.0)
    acc, g, _, _ = gates.evaluate_force(one, x, volume)
    pressure = gates.balance_pressure(acc, g, one.physics.rho0)
    two = gates.recovered_sigma(gates.gate_case(RADIUS, dx, sigma=2.0), x, volume)
    assert two == pytest.approx(2.0 * pressure * math.sqrt(np.sum(volume) / math.pi), rel=1e-9)
    residual = acc - 2.0 * pressure * g / one.physics.rho0
    assert np.sqrt(np.mean(np.sum(residual ** 2, axis=1))) < 0.1 * np.sqrt(np.mean(np.sum(acc ** 2, axis=1)))


def test_jitter_moves_the_recovered_sigma_little():
    dx = RADIUS / 30
    case = gates.gate_case(RADIUS, dx)
    still = gates.recovered_sigma(case, *gates.ring_droplet(RADIUS, dx))
    jittered = [gates.recovered_sigma(case, *gates.ring_droplet(RADIUS, dx, jitter=0.05, seed=k)) for k in range(2)]
    assert all(abs(s / still - 1.0) < 0.01 for s in jittered)


def test_sigma_from_the_slope_against_inverse_radius():
    sigma = gates.sigma_from_slope([0.1, 0.15, 0.2], RADIUS / 30)
    assert abs(sigma - 1.0) < 0.015


def test_mode2_stiffness_matches_the_surface_energy():
    dx = RADIUS / 20
    omega2, theory = gates.mode2_stiffness(gates.gate_case(RADIUS, dx), *gates.ring_droplet(RADIUS, dx))
    assert abs(omega2 / theory - 1.0) < 0.03


def test_a_lattice_cut_droplet_is_far_from_balance():
    """The square lattice cut by the circle (a run's start) has a staircase surface whose
    curvature is noise at the particle scale: its balance pressure is off by 10 % or more
    (a run relaxes the staircase first). The gate tells the two arrangements apart."""
    dx = RADIUS / 15
    sigma = gates.recovered_sigma(gates.gate_case(RADIUS, dx), *gates.lattice_droplet(RADIUS, dx))
    assert sigma > 1.1
