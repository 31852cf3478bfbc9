"""Each pair once equals each pair from both sides.

The each-pair-once passes (sphnb.compose.once_parts; shell sphnb.loops.pair_once_pass; Verlet
runs the continuity one) add each pair's share to both particles; the gather passes
(sphnb.compose.gather_parts; shell gather_pass) sum every particle's neighbours. Both are
composed from the same term records. On running states with
random velocities, both give the same moments, accelerations, position corrections and
density rates to round-off, for feature sets that between them switch on every pair term:
the splash's (kernel correction, reconstructed Riemann solver, artificial viscosity, pairwise
surface tension, XSPH, declumping, free-slip dummy walls), the capillary splash's (periodic,
shifting, laminar viscosity, CSF) and repulsive walls with density diffusion and the plain
Riemann solver.
"""
import numpy as np
import pytest

from sphnb.options import FLUID
from sphnb.solver import Simulation
from sphnb.state import moment_layout

from conftest import COARSE_SPLASH, case_from

CASES = {
    "splash": ("splash", COARSE_SPLASH),
    "capillary": ("capillary_splash", ["lattice.spacing=0.0002"]),
    "repulsive": ("hydrostatic", ["tank.wall=repulsive", "lattice.spacing=0.05", "physics.density_diffusion=0.1",
                                  "physics.scheme=riemann", "physics.xsph=0.3", "physics.shepard_interval=0"]),
}
# a comparison compiles the forms the time loop does not run (about 15 s for all three passes on
# a cold cache): the fast suite checks the splash's continuity pass, whose once form the step
# runs, `pytest -m slow` every pass of all three cases
SLOW = {"capillary", "repulsive"}


def messy_state(name, tmp_path):
    config, overrides = CASES[name]
    sim = Simulation.from_case(case_from(config, *overrides), out_dir=tmp_path / name)
    s = sim.state
    fluid = s.kind == FLUID
    speed = 0.02 * sim.case.physics.c0
    s.v[fluid] += np.random.default_rng(3).normal(0.0, speed, (np.count_nonzero(fluid), s.dim))
    sim.initialise()
    sim.advance(1e9, 3)
    return sim


def close(once, gather, what, nonzero=True):
    scale = np.abs(gather).max()
    assert scale > 0.0 or not nonzero, f"{what}: all zero"
    assert np.abs(once - gather).max() <= 1e-10 * scale, f"{what}: {np.abs(once - gather).max()} of {scale}"


def test_the_continuity_pass_each_pair_once_matches_its_gather_form(tmp_path):
    sim = messy_state("splash", tmp_path)
    it, s, prm, g = sim.integrator, sim.state, sim.prm, sim.grid_params
    P, W = s.particles, s.work
    fluid = P.kind == FLUID
    S = it.fields(P, W)
    n, dim = P.x.shape
    drho = np.zeros(n)
    it.passes.continuity_rates(S, prm, g, (drho,), W.nbr)
    once = np.zeros(n)
    it.passes.continuity_once(S, prm, g, (once,), W.nbr, W.schedule)
    close(once[fluid], drho[fluid], "density rate")


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_each_pair_once_matches_the_gather_passes(name, tmp_path):
    sim = messy_state(name, tmp_path)
    it, s, prm, g = sim.integrator, sim.state, sim.prm, sim.grid_params
    P, W = s.particles, s.work
    passes = it.passes
    fluid = P.kind == FLUID
    S = it.fields(P, W)
    sched = W.schedule
    if sim.features.volume_moments:
        moments = moment_layout(sim.features).width  # the rest is the reorder's scratch
        passes.volume_moments(S, prm, g, (W.moments,), W.nbr)
        gather = W.moments[:, :moments].copy()
        passes.moments_once(S, prm, g, (W.moments,), W.nbr, sched)
        close(W.moments[:, :moments], gather, "volume moments")
    n, dim = P.x.shape
    acc, xsph, drho = np.zeros((n, dim)), np.zeros((n, dim)), np.zeros(n)
    passes.momentum_rates(S, prm, g, (acc, xsph), W.nbr)
    passes.continuity_rates(S, prm, g, (drho,), W.nbr)
    once = np.zeros((n, dim)), np.zeros((n, dim)), np.zeros(n)
    scratch = np.zeros((n, max(1, passes.scratch_columns["momentum_once"])))
    passes.momentum_once(S, prm, g, (once[0], once[1], scratch), W.nbr, sched)
    passes.continuity_once(S, prm, g, (once[2],), W.nbr, sched)
    close(once[0][fluid], acc[fluid], "acceleration")
    if sim.features.xsph or sim.features.shifting or sim.features.declumping:  # declumping alone may find no pair
        close(once[1][fluid], xsph[fluid], "position correction", nonzero=sim.features.xsph or sim.features.shifting)
    close(once[2][fluid], drho[fluid], "density rate")
