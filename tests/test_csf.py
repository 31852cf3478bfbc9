"""Continuum surface force (physics.csf; passes surface_normals, surface_curvature and
surface_force): a static droplet run to rest, and what the model hands the rest of sphnb.

A 2-D droplet of radius R at rest in a fully periodic box (no walls, no gravity) has the
interior pressure sigma / R above the free surface (p = 0 outside). The recovered surface
tension is dp R, with dp the mean pressure of the fluid within 0.5 R of the droplet's
centroid in the last frame.
"""
import math

import numpy as np
import pytest

from sphnb.gates import gate_case
from sphnb.output import read_frame
from sphnb.physics.csf import CSF, half_space_colour
from sphnb.solver import Simulation
from sphnb.state import moment_layout

SIGMA = 1.0  # N/m


def laplace(case, tmp_path):
    """(recovered sigma, max speed, density range, sim) of the last frame of a run."""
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
    # measured dp R / sigma at t = 0.5 s: 1.0238 (R/dx = 15, 716 particles)
    (0.15, 0.01, 0.035),
    # measured 1.052 (R/dx = 10, 316 particles): the ringing is larger on the small droplet
    (0.10, 0.01, 0.08),
])
def test_csf_static_droplet_recovers_laplace_pressure(tmp_path, radius, spacing, tolerance):
    """CSF: dp R within `tolerance` of sigma after 0.5 s (the ringing of the start is not yet
    gone; the validation run averages it out over 2 s); spurious speeds (measured at most
    0.007 m/s, against the capillary speed sqrt(sigma / (rho R)) = 0.08 to 0.1 m/s) below
    0.015 m/s; density changes far below 1 %."""
    sigma, vmax, (rho_lo, rho_hi), sim = laplace(gate_case(radius, spacing, end=0.5), tmp_path)
    assert abs(sigma / SIGMA - 1.0) < tolerance
    assert vmax < 0.015
    assert 0.999 < rho_lo and rho_hi < 1.002


def test_csf_runs_its_passes_and_keeps_its_surface_geometry(tmp_path):
    """With model "csf" the pair strength and its stiffness limit are off, sigma itself goes to
    the CSF passes, and the moments buffer holds the surface geometry they wrote: unit normals
    and a weight of 1 on the outer row, none inside, and a positive curvature of the order of
    1 / R there (the lattice's staircase makes it vary from 0.3 to 1.5 / R along the row)."""
    radius = 0.1
    sim = Simulation.from_case(gate_case(radius, 0.01, end=0.01), out_dir=tmp_path)
    sim.run()
    assert sim.prm.pair_strength == 0.0 and sim.prm.csf_sigma == SIGMA
    assert math.isinf(sim.limits["pair stiffness"]) and math.isfinite(sim.limits["capillary"])
    assert sim.features.tension is CSF
    col, dim = moment_layout(sim.features), sim.case.dimension
    moments = sim.state.work.moments[sim.state.kind == 0]
    x = sim.state.x[sim.state.kind == 0]
    r = np.linalg.norm(x - x.mean(axis=0), axis=1)
    normal = moments[:, col.surface:col.surface + dim]
    weight, curvature = moments[:, col.surface + dim], moments[:, col.surface + dim + 2]
    outer, inner = r > radius - 0.6 * 0.01, r < radius - 4 * sim.case.h
    assert np.all(weight[outer] == 1.0) and np.all(weight[inner] == 0.0)
    assert np.allclose(np.linalg.norm(normal[outer], axis=1), 1.0)
    assert np.all(np.sum(normal[outer] * (x[outer] - x.mean(axis=0)), axis=1) > 0.9 * r[outer])  # outward
    assert np.all(curvature[outer] > 0.0) and 0.5 < np.median(curvature[outer]) * radius < 2.0
    assert np.all(curvature[inner] == 0.0)


def test_half_space_colour_table():
    """The colour of a flat free surface: 1/2 on the surface, 0 and 1 a support away, and
    rising monotonically in both dimensions."""
    for dim in (2, 3):
        depth, colour = half_space_colour(dim)
        assert colour[0] == 0.0 and colour[-1] == pytest.approx(1.0)
        assert np.interp(0.0, depth, colour) == pytest.approx(0.5, abs=1e-6)
        assert np.all(np.diff(colour) >= 0.0)


def test_capillary_time_step_uses_sigma():
    """The capillary limit 0.25 sqrt(rho h^3 / (2 pi sigma)) takes sigma itself for both models."""
    case = gate_case(0.1, 0.02, end=0.01)
    csf = Simulation.from_case(case, out_dir=None)
    h, rho0 = csf.case.h, csf.case.physics.rho0
    assert csf.limits["capillary"] == pytest.approx(0.25 * math.sqrt(rho0 * h ** 3 / (2 * math.pi * SIGMA)), rel=1e-12)


def test_mode2_droplet_coarse(tmp_path):
    """The validation case oscillating_droplet at R/dx = 10 (CSF, amplitude 12 % of R, five
    periods; its feature set is this file's): the period within 3.5 % of theory (measured 2.7 %;
    1.8 % at R/dx = 20) and the amplitude decaying (fitted rate 0.19 1/s, the viscous one
    0.08 1/s): the surface force feeds no growth."""
    from sphnb.validation import CASES
    from sphnb.validation_runs import run_one

    case = CASES["oscillating_droplet"]
    r = run_one(case, case.resolutions[0], "csf", tmp_path)
    assert r["status"] == "ok", r["status"]
    m = r["metrics"]
    assert m["period_error"] < 0.035
    assert 0.10 < m["amplitude_over_radius"] < 0.15 and m["periods_recorded"] > 4.5
    assert 0.08 < m["decay_rate"] < 0.3
