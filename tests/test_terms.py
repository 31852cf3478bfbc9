"""A term written once runs in both loop forms (sphnb.terms, sphnb.compose).

Two toy terms, each one record, make a pass of their own: the kernel-weighted mass sum
sum_j m_j W_ij with particle i itself (a `start`), and the volume-weighted kernel gradient
sum_j V_j grad_i W_ij in the along-gradient form. The gather form and the each-pair-once
form are composed from the same list, and both must match a brute-force sum over every
pair of the coarse hydrostatic tank's fluid."""
import numpy as np
import pytest

from sphnb.compose import gather_parts, once_parts
from sphnb.jit import inline
from sphnb.loops import gather_pass, pair_once_pass
from sphnb.options import FLUID
from sphnb.physics.kernel import wendland_c2_constant, wendland_values
from sphnb.scheme import is_fluid
from sphnb.solver import Simulation
from sphnb.terms import FLUID_ONLY, LEAVE, VECTOR, Channel, Output, PassSpec, Term

from conftest import case_from


def toy_terms():
    @inline
    def mass_start(own, prm):
        return own.m * prm.w0

    @inline
    def mass_pair(q, own, prm, s):
        return s + q.m * q.w

    @inline
    def mass_mirror(q, own, prm, s):
        return s + own.m * q.w

    @inline
    def gradient_factor(q, own, prm):  # V_j F(r): times grad_i W_ij / F = x_ij
        return q.vol

    @inline
    def gradient_mirror(q, own, prm):  # j's share along grad_i W_ij: grad_j W_ji = -grad_i W_ij
        return -own.vol

    mass = Term("toy mass sum", FLUID_ONLY, needs={"m", "w"}, mirror_own={"m"}, own={"m"}, sums=("mass",),
                pair=mass_pair, mirror=mass_mirror, start=mass_start)
    gradient = Term("toy gradient", FLUID_ONLY, needs={"vol", "grad"}, mirror_own={"vol"}, sums=("gradient",),
                    pair=gradient_factor, mirror=gradient_mirror, along_gradient=True)
    return PassSpec("toy", is_fluid, (Channel("mass"), Channel("gradient", VECTOR)),
                    (Output("mass", 0), Output("gradient", 1)), (mass, gradient), rest=LEAVE)


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    sim = Simulation.from_case(case_from("hydrostatic", "lattice.spacing=0.05"), out_dir=tmp_path_factory.mktemp("t"))
    P, W = sim.state.particles, sim.state.work
    it = sim.integrator
    it.sort_particles(P, W, sim.grid_params, P.v, P.rho)
    P.rho[:] *= 1.0 + 0.01 * np.sin(np.arange(len(P.rho)))  # densities of their own: V_j = m_j / rho_j
    return sim


def brute_force(sim):
    P = sim.state.particles
    fluid = np.flatnonzero(P.kind == FLUID)
    x, m, vol = P.x[fluid], P.m[fluid], P.m[fluid] / P.rho[fluid]
    d = x[:, None, :] - x[None, :, :]
    r = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
    h = sim.case.h
    w = np.where(r < 2 * h, wendland_values(r, h, 2), 0.0)
    q = r / h
    fw = np.where((r > 0) & (q < 2), -5.0 * wendland_c2_constant(h, 2) * (1 - 0.5 * q) ** 3 / h ** 2, 0.0)
    mass = (w * m[None, :]).sum(1)  # W(0) = a_D: i itself included
    gradient = np.einsum("ij,ijk->ik", fw * vol[None, :], d)
    return fluid, mass, gradient


def test_a_toy_term_runs_in_the_gather_and_the_each_pair_once_form(tank):
    sim = tank
    P, W, f = sim.state.particles, sim.state.work, sim.features
    S = sim.integrator.fields(P, W)
    spec = toy_terms()
    n = P.x.shape[0]
    run, _ = gather_pass(2, (False, False), *gather_parts(spec, 2, f), cache=False)
    gathered = (np.zeros(n), np.zeros((n, 2)))
    run(S, sim.prm, sim.grid_params, gathered, W.nbr)
    form = once_parts(spec, 2, f, 2)
    assert form.scratch_columns == 0  # both channels sum in their outputs
    run_once, _ = pair_once_pass(2, (False, False), *form.parts, cache=False)
    once = (np.zeros(n), np.zeros((n, 2)))
    run_once(S, sim.prm, sim.grid_params, once, W.nbr, W.schedule)
    fluid, mass, gradient = brute_force(sim)
    scale_m, scale_g = np.abs(mass).max(), np.abs(gradient).max()
    assert scale_m > 0 and scale_g > 0
    for result in (gathered, once):
        assert np.allclose(result[0][fluid], mass, rtol=0, atol=1e-12 * scale_m)
        assert np.allclose(result[1][fluid], gradient, rtol=0, atol=1e-12 * scale_g)
    walls = P.kind != FLUID
    gathered[0][walls] = gathered[1][walls] = -1.0  # LEAVE: the gather form does not touch the walls' rows
    run(S, sim.prm, sim.grid_params, gathered, W.nbr)
    assert np.all(gathered[0][walls] == -1.0) and np.all(gathered[1][walls] == -1.0)
    assert not np.any(once[0][walls]) and not np.any(once[1][walls])  # cleared, and no term's start
