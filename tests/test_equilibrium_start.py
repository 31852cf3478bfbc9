"""Bodies with surface tension start at their mechanical equilibrium (sphnb.scene)."""
import numpy as np
import pytest

from sphnb.options import FLUID
from sphnb.physics.eos import tait_pressure, tait_stiffness
from sphnb.scene import build_scene, case_pair_strength, cohesion_pressure
from sphnb.features import case_tension

from conftest import case_from

LAPLACE = ("validation/laplace", "lattice.spacing=0.01")


@pytest.mark.parametrize("model, settings", [
    ("pairwise", []), ("pairwise", ["physics.surface_tension_range=2.0"]), ("csf", []),
])
def test_a_droplet_starts_with_the_laplace_pressure_in_its_core(model, settings):
    """The core's mechanical pressure, the equation of state's plus the pair virial of the
    particles actually placed, is sigma / R at t = 0 (within 1 % of sigma / R). Started at rho0,
    the core's mechanical pressure would be the virial alone: -121 sigma / R at the default
    range, -32 sigma / R at R_range = 2h (0 for CSF)."""
    case = case_from(*LAPLACE, f"physics.surface_tension_model={model}", *settings)
    scene = build_scene(case)
    fluid = scene.kind == FLUID
    drop = case.droplets[0]
    ph = case.physics
    p = tait_pressure(scene.rho, ph.rho0, tait_stiffness(ph.rho0, ph.c0, ph.gamma), ph.gamma)
    core = fluid & (np.linalg.norm(scene.x - np.asarray(drop.centre), axis=1) < 0.5 * drop.radius)
    virial = case_tension(case).virial_pressure(scene.x[fluid], scene.rho[fluid], scene.m[fluid], core[fluid], case,
                                                case_pair_strength(case))
    virial = virial if model == "pairwise" else 0.0
    laplace = ph.surface_tension / drop.radius
    assert np.mean(p[core] + virial) == pytest.approx(laplace, abs=0.01 * laplace)
    if model == "pairwise":
        assert cohesion_pressure(case) > 10 * laplace  # what rho0 left unbalanced


def test_a_block_starts_at_the_cohesion_pressure_and_without_surface_tension_at_rho0():
    """The Laplace case's flat slab: its equation-of-state pressure holds off the cohesion
    exactly (pairwise) or is zero (CSF, and without surface tension)."""
    for model, expect_positive in (("pairwise", True), ("csf", False)):
        case = case_from(*LAPLACE, f"physics.surface_tension_model={model}")
        scene = build_scene(case)
        ph = case.physics
        slab = (scene.kind == FLUID) & (scene.x[:, 1] < case.fluids[0].upper[1])
        p = tait_pressure(scene.rho[slab], ph.rho0, tait_stiffness(ph.rho0, ph.c0, ph.gamma), ph.gamma)
        assert np.allclose(p, cohesion_pressure(case), rtol=1e-9, atol=1e-9)
        assert (cohesion_pressure(case) > 0) == expect_positive
    case = case_from(*LAPLACE, "physics.surface_tension=0")
    assert np.all(build_scene(case).rho[build_scene(case).kind == FLUID] == case.physics.rho0)
