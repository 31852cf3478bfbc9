"""The pairwise model's surface stress and rest distance (docs/method.md, "Surface tension").

The flat slab's mechanical surface tension (validation.slab_surface_stress) is checked against
the strain derivative of the pair energy, and its start on the validation slab against the
values the docs quote; a free droplet at the default range keeps its particles apart, while
the paper's R = h, whose pairs rest at half a spacing, collapses into clumps."""
import math

import numpy as np
import pytest

from sphnb.case import load_case
from sphnb.diagnostics import nearest_distance
from sphnb.physics.eos import tait_pressure, tait_stiffness
from sphnb.physics.pairwise import pair_range, pair_surface_potential
from sphnb.scene import build_scene, case_pair_strength
from sphnb.schema import key
from sphnb.solver import Simulation
from sphnb.validation import shipped_case, slab_surface_stress


def slab(overrides=()):
    case = load_case(shipped_case("validation/flat_slab.toml"), overrides=["lattice.spacing=0.02", *overrides])
    scene = build_scene(case)
    ph = case.physics
    frame = {"x": scene.x, "rho": scene.rho, "m": scene.m, "kind": scene.kind,
             "p": tait_pressure(scene.rho, ph.rho0, tait_stiffness(ph.rho0, ph.c0, ph.gamma), ph.gamma)}
    return case, frame, case_pair_strength(case)


def pair_energy(x, lengths, r_range, strength):
    """sum over pairs i < j of phi(r_ij), nearest periodic image on both axes."""
    total = 0.0
    for i in range(len(x)):
        d = x[i] - x[i + 1:]
        d -= lengths * np.round(d / lengths)
        for r in np.sqrt(np.sum(d * d, axis=1)):
            total += pair_surface_potential(r, r_range, strength)
    return total


def test_slab_pair_stress_is_the_strain_derivative_of_the_pair_energy():
    """The virial sum (1/2A) sum (r_n F_n - r_t F_t) of the pair force alone is dE/de / (2A) under
    the area-preserving strain x -> (1 + e) x, y -> y / (1 + e) of the periodic slab: the strain
    adds e A to each of its two surfaces."""
    case, f, strength = slab()
    f = dict(f, p=np.zeros_like(f["p"]))
    pair_share, pressure_share = slab_surface_stress(f, case, strength)
    assert pressure_share == 0.0
    lengths = np.asarray(case.tank.lengths, dtype=float)
    eps = 1e-8  # pairs at exactly r = R (3 dx on the axes) leave the range: a truncation of order eps
    energies = []
    for e in (eps, -eps):
        stretch = np.array([1.0 + e, 1.0 / (1.0 + e)])
        energies.append(pair_energy(f["x"] * stretch, lengths * stretch, pair_range(case), strength))
    derivative = (energies[0] - energies[1]) / (2.0 * eps)
    assert pair_share == pytest.approx(derivative / (2.0 * lengths[0]), rel=1e-6)  # dE = sigma 2 A e
    assert pair_share > 0.5 * case.physics.surface_tension  # the pairs pull along the surface


@pytest.mark.parametrize("overrides, pair, pressure", [
    (["physics.surface_tension_range=2.0"], 0.883, -0.804),
    (["physics.surface_tension_range=1.0"], 2.930, -3.070),
])
def test_slab_start_stress_splits_into_pair_and_pressure_shares(overrides, pair, pressure):
    """On the lattice at rest, held at its cohesion pressure: the pairs carry about their
    calibration (0.88 sigma at R = 2h; 2.9 sigma at R = h, whose lattice sum counts the strongest
    pull once per neighbour) and the SPH pressure force takes nearly all of it back; measured at
    dx = 0.01 (the validation record): 0.883 - 0.804 and 2.930 - 3.070."""
    case, f, strength = slab(overrides)
    shares = slab_surface_stress(f, case, strength) / case.physics.surface_tension
    assert shares[0] == pytest.approx(pair, abs=0.02)
    assert shares[1] == pytest.approx(pressure, abs=0.03)


def free_droplet(tmp_path, overrides):
    """A free pairwise droplet, R/dx = 10, sigma = 1 N/m, c0 = 10 m/s, no viscosity, at rest."""
    case = load_case(shipped_case("validation/oscillating_droplet.toml"), overrides=[
        "physics.surface_tension_model=pairwise", "physics.surface_tension=1", "physics.c0=10",
        "physics.viscosity=0", "time.end=0.3", "lattice.spacing=0.01", "output.interval=0.05",
        "droplet.0.velocity_gradient=[[0.0, 0.0], [0.0, 0.0]]", *overrides])
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.run()
    fluid = sim.state.kind == 0
    gap = float(np.min(nearest_distance(sim.state.x[fluid]))) / case.lattice.spacing
    kinetic = 0.5 * float(np.sum(sim.state.m[fluid] * np.sum(sim.state.v[fluid] ** 2, axis=1)))
    return gap, kinetic / (case.physics.surface_tension * 2.0 * math.pi * case.droplets[0].radius)


def test_free_pairwise_droplet_keeps_apart_at_the_default_range_and_clumps_at_r_equal_h(tmp_path):
    """At 0.3 s. Default range 2h (pairs rest at R/3 = 1.0 dx): smallest gap 0.88 dx, kinetic
    energy 0.0018 sigma L (L the perimeter). R = h (rest 0.5 dx): the droplet has collapsed
    into clumps, gap 0.36 dx (0.19 dx at 0.05 s) and the kinetic energy 5.0 sigma L (measured)."""
    default = key("physics", "surface_tension_range").default  # the case file names R = h
    assert default == 2.0
    gap, kinetic = free_droplet(tmp_path / "default", [f"physics.surface_tension_range={default}"])
    assert gap > 0.75 and kinetic < 0.02
    gap, kinetic = free_droplet(tmp_path / "paper", ["physics.surface_tension_range=1.0"])
    assert gap < 0.5 and kinetic > 1.0
