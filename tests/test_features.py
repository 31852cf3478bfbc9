"""Disabled physics is not compiled: the generated code of the fused pass changes."""
import numpy as np
import pytest

from sphnb.passes import make_passes
from sphnb.solver import Simulation, features_for

from conftest import COARSE_SPLASH, case_from


def compiled_pair_loop(tmp_path, *overrides):
    case = case_from("splash", *COARSE_SPLASH, *overrides)
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.initialise()
    passes = make_passes(features_for(case), cache=False)  # uncached, so the IR can be inspected
    s, w = sim.state, sim.state.work
    passes.fluid_rates(s.x, s.v, s.rho, w["p"], w["c"], s.m, s.kind, w["cell"], w["cell_start"], sim.prm,
                       s.acc, s.drho, s.xsph, w["nbr"])
    ir = "\n".join(passes.fluid_rates.inspect_llvm().values())
    return ir, s.acc.copy(), s.xsph.copy()


def test_surface_tension_off_compiles_no_pair_force(tmp_path):
    """The pair force (its cosine polynomial and force sums) disappears without surface tension."""
    with_st, acc_on, _ = compiled_pair_loop(tmp_path / "a")
    without, acc_off, _ = compiled_pair_loop(tmp_path / "b", "physics.surface_tension=0")
    poly = lambda ir: ir.count("fmul") + ir.count("fadd")
    assert poly(with_st) >= poly(without) + 8  # measured: 104 against 92
    assert len(with_st) > 1.02 * len(without)
    assert not np.array_equal(acc_on, acc_off)


@pytest.mark.parametrize("override", ["physics.xsph=0", "physics.alpha=0"])
def test_disabled_terms_shrink_the_pair_loop(tmp_path, override):
    full, _, _ = compiled_pair_loop(tmp_path / "a")
    reduced, _, xsph = compiled_pair_loop(tmp_path / "b", override)
    assert full.count("fmul") > reduced.count("fmul")
    if override == "physics.xsph=0":
        assert not np.any(xsph)


def test_viscosity_on_grows_the_pair_loop(tmp_path):
    plain, _, _ = compiled_pair_loop(tmp_path / "a")
    viscous, _, _ = compiled_pair_loop(tmp_path / "b", "physics.viscosity=0.001")
    assert viscous.count("fmul") > plain.count("fmul")
