"""Dual-criteria stepping (time.stepping = "dual"): the split of the momentum pass, agreement with
single stepping, runs cut into calls and resumed, and outflow removed at the advective step's end."""
import dataclasses

import numpy as np
import pytest

from sphnb.case import CaseError, parse_case
from sphnb.gates import gate_case
from sphnb.options import FLUID, Stepping
from sphnb.output import list_frames, load_checkpoint, read_frame
from sphnb.solver import Simulation

from conftest import COARSE_SPLASH, SQUARE_LATTICE, case_from, case_text, resumed_through_checkpoint, same_state, whole_and_cut

DUAL = ['time.stepping="dual"']


def test_dual_stepping_needs_the_verlet_integrator():
    with pytest.raises(CaseError, match='time.stepping = "dual" needs time.integrator = "verlet"'):
        case_from("splash", *COARSE_SPLASH, *DUAL, 'time.integrator="predictor-corrector"')


def test_the_acoustic_and_advective_passes_add_up_to_the_momentum_pass(tmp_path):
    """On one state of the coarse splash (pressure, artificial viscosity, pairwise surface
    tension, XSPH, declumping, gravity), the two halves of the split give the momentum pass's
    dv/dt and position-correction velocity to round-off, and the split puts the pressure force
    in the acoustic half and gravity in the advective one."""
    sim = Simulation.from_case(case_from("splash", *COARSE_SPLASH, *DUAL), out_dir=tmp_path)
    P, W = sim.state.particles, sim.state.work
    it, prm, g = sim.integrator, sim.prm, sim.grid_params
    it.sort_particles(P, W, g, P.v, P.rho)
    rng = np.random.default_rng(5)
    fluid = P.kind == FLUID
    P.v[fluid] += 0.2 * rng.standard_normal((int(fluid.sum()), 2))  # every velocity term acts
    P.rho[fluid] *= 1.0 + 0.002 * rng.standard_normal(int(fluid.sum()))
    it.equation_of_state(P, W, prm)
    it.prepare(P, W, prm, g, W.nbr)
    S = it.fields(P, W)
    passes = it.passes
    acc, drift = np.zeros_like(P.acc), np.zeros_like(P.drift)
    passes.momentum_rates(S, prm, g, (acc, drift), W.nbr)
    held, held_drift = np.zeros_like(P.acc), np.zeros_like(P.drift)
    passes.momentum_advective(S, prm, g, (held, held_drift), W.nbr)
    split = held.copy()
    passes.momentum_acoustic(S, prm, g, (split,), W.nbr)
    scale = np.max(np.abs(acc[fluid]))
    assert np.max(np.abs(split[fluid] - acc[fluid])) < 1e-12 * scale
    assert np.max(np.abs(held_drift[fluid] - drift[fluid])) < 1e-12 * np.max(np.abs(drift[fluid]))
    assert np.max(np.abs(held_drift[fluid])) > 0.0
    pool = fluid & (P.x[:, 1] < 0.8)  # the acoustic half: the pool's pressure holds it up against g
    assert np.mean((split - held)[pool, 1]) == pytest.approx(9.81, rel=0.1)  # the densities carry 0.2 % noise
    assert np.mean(held[pool, 1]) == pytest.approx(-9.81, rel=0.1)


def test_the_coarse_splash_with_dual_stepping_follows_the_single_stepped_one(tmp_path):
    """Through contact and the first crater (to 0.45 s): the droplet's lowest point and the pool's
    kinetic energy agree with single stepping, with at most 1.06 times its steps (the sub-steps
    are planned 0.95 of the acoustic limit) and far fewer advective steps."""
    ends = {}
    for label, extra in (("single", []), ("dual", DUAL)):
        case = case_from("splash", *COARSE_SPLASH, *extra, "output.times=[0.45]", "output.checkpoint_interval=0")
        sim = Simulation.from_case(case, out_dir=tmp_path / label)
        sim.run(t_end=0.45)
        f = read_frame(sim.run_path, -1)
        fluid = f["kind"] == FLUID
        drop = fluid & (f["id"] >= 0)
        first = read_frame(sim.run_path, 0)
        was_drop = (first["kind"] == FLUID) & (first["x"][:, 1] > 1.5)
        ids = set(first["id"][was_drop])
        drop = np.isin(f["id"], list(ids))
        kinetic = 0.5 * np.sum(f["m"][fluid] * np.sum(f["v"][fluid] ** 2, axis=1))
        ends[label] = (float(np.min(f["x"][drop, 1])), kinetic, sim.state.step)
    dx = 0.04 / np.sqrt(2.0)
    assert abs(ends["dual"][0] - ends["single"][0]) < 0.1 * dx
    assert ends["dual"][1] == pytest.approx(ends["single"][1], rel=0.02)
    assert ends["single"][2] <= ends["dual"][2] <= 1.06 * ends["single"][2]


def test_a_dual_stepped_run_cut_into_calls_or_resumed_is_bit_identical(tmp_path):
    """A call of the time loop ends only at the end of an advective step, so calls of one step
    each, and a resume from a checkpoint, give the bits of one uninterrupted call."""
    case = case_from("splash", *COARSE_SPLASH, *DUAL, "output.times=[]", "output.checkpoint_interval=0.01")
    whole, cut = whole_and_cut(case, tmp_path / "calls", 0.03, 1)
    assert whole.state.step == cut.state.step > 30
    assert same_state(whole.state.checkpoint_arrays(), cut.state.checkpoint_arrays())

    full = Simulation.from_case(case, out_dir=tmp_path / "full")
    full.run(t_end=0.03)
    a, _ = load_checkpoint(full.checkpoint_path)
    b, attrs = resumed_through_checkpoint(case, tmp_path, 0.02, 0.03)
    assert attrs["t"] == pytest.approx(0.03)
    assert same_state(a, b)


def thrown(stepping):
    """A drop thrown towards the right wall of a shallow pool, with the splash's terms."""
    return case_text("thrown", tank={"width": 1.0, "height": 0.4, "outflow": "remove"}, lattice=SQUARE_LATTICE,
                     smoothing={"ratio": 1.3}, fluid=[{"lower": [0.0, 0.0], "upper": [1.0, 0.2]}],
                     droplet=[{"centre": [0.85, 0.32], "radius": 0.05, "velocity": [2.0, 2.0]}],
                     physics={"c0": 20.0, "alpha": 0.02, "xsph": 0.5, "shepard_interval": 30,
                              "surface_tension": 0.0728, "surface_tension_model": "pairwise", "declumping": 2.0},
                     time={"end": 0.15, "stepping": stepping}, output={"interval": 0.05})


def test_outflow_leaves_at_the_end_of_the_advective_step(tmp_path):
    """A particle that leaves the domain during an advective step is not a failure: it goes on
    as fluid to the step's end, and is removed there; as many leave as with single stepping,
    give or take a few, and every frame accounts for them."""
    removed = {}
    for stepping in ("single", "dual"):
        sim = Simulation.from_case(parse_case(thrown(stepping)), out_dir=tmp_path / stepping)
        sim.run()
        frames = [read_frame(sim.run_path, name) for name, _, _ in list_frames(sim.run_path)]
        n0 = np.count_nonzero(frames[0]["kind"] == FLUID)
        for f in frames:
            assert np.count_nonzero(f["kind"] == FLUID) + f["attrs"]["removed_particles"] == n0
        removed[stepping] = frames[-1]["attrs"]["removed_particles"]
    assert removed["single"] >= 5
    assert abs(removed["dual"] - removed["single"]) <= 3


def test_the_csf_droplet_keeps_its_laplace_pressure_with_dual_stepping(tmp_path):
    """The continuum surface force is an advective force: its three passes run once per advective
    step into the held buffer. The static droplet (R/dx = 15, periodic box) recovers dp R within
    3.5 % of sigma after 0.5 s, as with single stepping (tests/test_csf.py), with spurious speeds
    as small."""
    case = gate_case(0.15, 0.01, end=0.5)
    case = dataclasses.replace(case, time=dataclasses.replace(case.time, stepping=Stepping.DUAL))
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.run()
    frame = read_frame(sim.run_path, -1)
    x, v, p = frame["x"], frame["v"], frame["p"]
    r = np.hypot(*(x - x.mean(axis=0)).T)
    sigma = float(np.mean(p[r < 0.5 * 0.15])) * 0.15
    assert abs(sigma - 1.0) < 0.035
    assert float(np.max(np.hypot(*v.T))) < 0.015
