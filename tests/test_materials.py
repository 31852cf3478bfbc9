"""Materials as data (physics.eos): each particle's equation of state reads its material's row
of the run's table, by material id; a run of one material reads the same numbers by value."""
import numpy as np
import pytest

from sphnb.features import case_materials
from sphnb.integrate import FAIL_DENSITY_HIGH, REPORT, make_stepper
from sphnb.physics.eos import material_table, tait_material, tait_pressure, tait_pressure_of, tait_sound_speed
from sphnb.solver import Simulation

from conftest import case_from


def _two_material_state(tmp_path):
    """The coarse hydrostatic tank with every other fluid particle in a second, lighter and
    stiffer material."""
    sim = Simulation.from_case(case_from("hydrostatic", "lattice.spacing=0.05"), out_dir=tmp_path)
    water = case_materials(sim.case)[0]
    oil = tait_material(800.0, 2.0 * water.c0, 7.0)
    P, W = sim.state.particles, sim.state.work
    fluid = np.flatnonzero(P.kind == 0)
    P.material[fluid[::2]] = 1
    W = W._replace(materials=material_table([water, oil]))
    return sim, P, W, water, oil, fluid


def test_the_equation_of_state_reads_each_particles_material(tmp_path):
    sim, P, W, water, oil, fluid = _two_material_state(tmp_path)
    P.rho[fluid[::2]] = 1.01 * oil.rho0
    P.rho[fluid[1::2]] = 1.01 * water.rho0
    stepper = make_stepper(2, (False, False), 2)
    stepper.equation_of_state(P, W, sim.prm)
    for mat, rows in ((oil, fluid[::2]), (water, fluid[1::2])):
        assert np.allclose(W.p[rows], tait_pressure(P.rho[rows], mat.rho0, mat.b, mat.gamma), rtol=1e-14)
        assert np.allclose(W.c[rows], tait_sound_speed(P.rho[rows], mat.rho0, mat.c0, mat.gamma), rtol=1e-14)
    assert np.allclose(tait_pressure_of(P.rho[fluid], P.material[fluid], W.materials, 0.0), W.p[fluid], rtol=1e-14)
    # the stiffer material's pressure at the same compression is (c_oil / c_water)^2 rho0_oil / rho0_water larger
    assert W.p[fluid[0]] / W.p[fluid[1]] == pytest.approx(4.0 * 0.8, rel=1e-12)


def test_the_density_bounds_are_each_materials(tmp_path):
    """1.4 rho0 of water is within the bounds (0.7 to 1.5 rho0); for the oil it is 1.75 rho0_oil."""
    sim, P, W, water, oil, fluid = _two_material_state(tmp_path)
    stepper = make_stepper(2, (False, False), 2)
    report = np.zeros(1, REPORT)
    P.rho[fluid] = 1.4 * water.rho0
    P.material[fluid] = 0
    code, dt, _ = stepper.inspect(P, sim.prm, W.materials, sim.ctl, report, W.cell_of, False)
    assert code == 0 and dt > 0.0
    P.material[fluid[3]] = 1
    code, _, _ = stepper.inspect(P, sim.prm, W.materials, sim.ctl, report, W.cell_of, False)
    assert code == FAIL_DENSITY_HIGH and report[0]["bad"] == fluid[3]
