"""Continuum surface force (physics.csf, the pass surface_force): static-droplet Laplace test.

A 2-D droplet of radius R at rest in a fully periodic box (no walls, no gravity)
has the interior pressure sigma / R above the free surface (p = 0 outside). The
recovered surface tension is dp * R, with dp the mean pressure of the fluid within
0.5 R of the droplet centroid in the last frame.
"""
import math

import numpy as np
import pytest

from sphnb.case import parse_case
from sphnb.output import read_frame
from sphnb.physics.csf import CSF, CSF_FREE_SURFACE_FACTOR
from sphnb.solver import Simulation
from sphnb.state import moment_columns

SIGMA = 1.0  # N/m
VISCOSITY = 0.2  # Pa s: damps the spurious currents and the capillary modes within the run


def droplet_case(radius, spacing, model="csf", end=1.0):
    return parse_case(f"""
[case]
name = "laplace"
[tank]
width = 1.0
height = 1.0
periodic = [true, true]
[lattice]
kind = "square"
spacing = {spacing}
[smoothing]
ratio = 1.5
[[droplet]]
centre = [0.5, 0.5]
radius = {radius}
[physics]
c0 = 16.0
gravity = [0.0, 0.0]
alpha = 0.0
viscosity = {VISCOSITY}
xsph = 0.0
shepard_interval = 0
surface_tension = {SIGMA}
surface_tension_model = "{model}"
[time]
end = {end}
[output]
interval = {end}
""")


def laplace(case, tmp_path):
    """(recovered sigma, max speed, density range) of the last frame of a run."""
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.run()
    frame = read_frame(sim.run_path, -1)
    x, v, p, rho = frame["x"], frame["v"], frame["p"], frame["rho"]
    r = np.hypot(*(x - x.mean(axis=0)).T)
    radius = case.droplets[0].radius
    dp = float(np.mean(p[r < 0.5 * radius]))
    rho0 = case.physics.rho0
    return dp * radius, float(np.max(np.hypot(*v.T))), (float(rho.min() / rho0), float(rho.max() / rho0)), sim


@pytest.mark.parametrize("radius, spacing, tolerance", [
    # measured dp R / sigma at t = 1 s: 1.015 (h/R = 0.10, 716 particles)
    (0.15, 0.01, 0.05),
    # measured 1.037 (h/R = 0.15, 316 particles): the O(h/R) excess of the curvature in the
    # band of valid normals grows on coarse droplets
    (0.10, 0.01, 0.08),
])
def test_csf_static_droplet_recovers_laplace_pressure(tmp_path, radius, spacing, tolerance):
    """CSF: dp R within `tolerance` of sigma; spurious speeds (measured max |v| 0.016 and
    0.017 m/s, against the capillary speed sigma/mu = 5 m/s) below 0.03 m/s; density
    changes far below 1 %."""
    sigma, vmax, (rho_lo, rho_hi), sim = laplace(droplet_case(radius, spacing), tmp_path)
    assert abs(sigma / SIGMA - 1.0) < tolerance
    assert vmax < 0.03
    assert 0.999 < rho_lo and rho_hi < 1.002


def test_csf_turns_the_pair_force_off(tmp_path):
    """With model "csf" the pair strength and its stiffness limit are off and sigma, times the
    free-surface factor, goes to the CSF passes, which run."""
    sim = Simulation.from_case(droplet_case(0.1, 0.02, end=0.01), out_dir=tmp_path)
    sim.run()
    assert sim.prm.pair_strength == 0.0 and sim.prm.csf_sigma == pytest.approx(CSF_FREE_SURFACE_FACTOR * SIGMA)
    assert math.isinf(sim.limits["pair stiffness"]) and math.isfinite(sim.limits["capillary"])
    assert sim.features.tension is CSF
    col = moment_columns(sim.case.dimension, sim.features.velocity_gradient)
    moments = sim.state.work.moments  # the colour gradient g_i and div r_i of the last evaluation
    g = np.linalg.norm(moments[:, col.gradient:col.gradient + sim.case.dimension], axis=1)
    assert 0.5 < np.max(g) * sim.case.h < 1.0  # measured 0.70 at the outer row
    assert np.max(moments[:, col.div_r]) > 1.5  # div r, about 2 inside the droplet


def test_capillary_time_step_uses_the_applied_surface_tension(tmp_path):
    """The capillary limit 0.25 sqrt(rho h^3 / (2 pi sigma_applied)) takes the force CSF applies,
    f sigma with the free-surface factor f, not sigma alone."""
    csf = Simulation.from_case(droplet_case(0.1, 0.02, end=0.01), out_dir=tmp_path / "csf")
    pair = Simulation.from_case(droplet_case(0.1, 0.02, model="pairwise", end=0.01), out_dir=tmp_path / "pair")
    h, rho0 = csf.case.h, csf.case.physics.rho0
    expected = 0.25 * math.sqrt(rho0 * h ** 3 / (2 * math.pi * CSF_FREE_SURFACE_FACTOR * SIGMA))
    assert csf.limits["capillary"] == pytest.approx(expected, rel=1e-12)
    assert pair.limits["capillary"] == pytest.approx(expected * math.sqrt(CSF_FREE_SURFACE_FACTOR), rel=1e-12)
