"""The energy budget (sphnb.diagnostics): every energy the discrete equations exchange is
counted, so a run with nothing dissipative keeps its total, and the monitor judges growth
against it."""
import math

import numpy as np
import pytest

from sphnb.case import parse_case
from sphnb.options import FLUID
from sphnb.physics.eos import tait_elastic_energy, tait_pressure
from sphnb.plots import time_series
from sphnb.monitors import SimulationError
from sphnb.solver import Simulation

from conftest import case_text


def droplet_case(sigma, model, end, cfl, integrator):
    """A mode-2 droplet in a periodic box without gravity and without dissipation."""
    return case_text("drop", tank={"width": 0.6, "height": 0.6, "periodic": [True, True]},
                     lattice={"kind": "square", "spacing": 0.01}, smoothing={"ratio": 1.5},
                     droplet=[{"centre": [0.3, 0.3], "radius": 0.1, "velocity_gradient": [[2.0, 0.0], [0.0, -2.0]]}],
                     physics={"gravity": [0.0, 0.0], "c0": 20.0, "scheme": "classic", "alpha": 0.0, "xsph": 0.0,
                              "declumping": 0.0, "shepard_interval": 0, "surface_tension": sigma,
                              # R = h: pairs rest at half a spacing, so pair energy and motion trade
                              # by tens of per cent (at the default 2h the droplet barely stirs)
                              "surface_tension_model": model, "surface_tension_range": 1.0},
                     time={"end": end, "cfl": cfl, "integrator": integrator}, output={"interval": 0.01})


def droplet(tmp_path, sigma=0.05, model="pairwise", end=0.17, cfl=0.15, integrator="verlet"):
    text = droplet_case(sigma, model, end, cfl, integrator)
    sim = Simulation.from_case(parse_case(text), out_dir=tmp_path)
    sim.run()
    return sim, time_series(sim.run_path)


def test_pairwise_droplet_with_nothing_dissipative_keeps_its_total_energy(tmp_path):
    """A free droplet with pairwise cohesion, zero gravity, classic scheme, no viscosity, XSPH,
    declumping or Shepard steps (each moves particles or densities outside the equations' energy
    exchange; declumping on, the monitor stopped it at step 1181, +5.5 %), stretched by a mode-2 velocity field: kinetic, elastic and surface
    (pair-potential) energy trade by tens of per cent of the initial kinetic energy over
    1550 steps, and their sum stays within 1 % of it (measured 0.02 %). Without the pair
    potential the monitor stopped this droplet at step 10 ("total energy grew by 325 %")."""
    sim, s = droplet(tmp_path)
    assert sim.state.step > 1500
    ke0 = s["kinetic_energy"][0]
    moving = s["kinetic_energy"] + s["elastic_energy"]
    assert np.ptp(moving) > 0.2 * ke0 and np.ptp(s["surface_energy"]) > 0.2 * ke0  # a real exchange
    assert np.max(np.abs(s["total_energy"] - s["total_energy"][0])) < 0.01 * ke0


def test_verlet_keeps_the_energy_the_predictor_corrector_gains_at_a_large_step(tmp_path):
    """The same droplet at CFL 0.6 (391 steps). Verlet, symplectic on density and velocity,
    keeps the total within 0.1 % of the initial kinetic energy (measured 0.014 %) and the
    momentum at round-off. The predictor-corrector, whose rates see a predicted state,
    amplifies acoustic modes at any step (docs/method.md, "Integrator"); with nothing
    dissipative to hold them the energy monitor stops it early (measured: step 46, +70 %)."""
    sim, s = droplet(tmp_path / "verlet", cfl=0.6)
    assert sim.state.step > 380
    ke0 = s["kinetic_energy"][0]
    assert np.max(np.abs(s["total_energy"] - s["total_energy"][0])) < 1e-3 * ke0
    fluid = sim.state.kind == FLUID
    mv = sim.state.m[fluid][:, None] * sim.state.v[fluid]
    assert np.all(np.abs(mv.sum(axis=0)) < 1e-12 * np.abs(mv).sum())
    with pytest.raises(SimulationError, match="total energy grew"):
        droplet(tmp_path / "pc", cfl=0.6, integrator="predictor-corrector")


def test_csf_surface_energy_is_sigma_times_the_perimeter(tmp_path):
    """The CSF term of the budget, 2 sigma sum V |g|, is sigma times the droplet's perimeter
    2 pi R to within 5 % on the initial lattice (measured 0.974 at R/dx = 10): the one-sided
    colour gradient integrates to 0.487 of the jump there."""
    # the feature set of tests/test_csf.py (the default scheme, laminar viscosity), compiled there anyway
    case = parse_case(droplet_case(2.0, "csf", 0.01, 0.6, "verlet"),
                      overrides=["physics.scheme=riemann-reconstructed", "physics.declumping=1", "physics.viscosity=0.2"])
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.initialise()
    e = sim.energies()
    assert e["surface_energy"] == pytest.approx(2.0 * 2 * math.pi * 0.1, rel=0.05)
    assert e["total_energy"] == pytest.approx(sum(e[k] for k in ("kinetic_energy", "potential_energy",
                                                                 "elastic_energy", "surface_energy")))


@pytest.mark.parametrize("p_b", [0.0, 5000.0])
def test_elastic_energy_is_the_work_of_the_pressure(p_b):
    """de/drho = p / rho^2 for the Tait pressure plus the background pressure p_b, and e(rho0) = 0."""
    rho0, b, gamma = 1000.0, 1000.0 * 20.0 ** 2 / 7.0, 7.0
    rho = np.linspace(950.0, 1050.0, 11)
    eps = 1e-4
    de = (tait_elastic_energy(rho + eps, rho0, b, gamma, p_b) - tait_elastic_energy(rho - eps, rho0, b, gamma, p_b)) / (2 * eps)
    p = tait_pressure(rho, rho0, b, gamma) + p_b
    assert np.allclose(de, p / rho ** 2, rtol=1e-6)
    assert tait_elastic_energy(rho0, rho0, b, gamma, p_b) == 0.0
