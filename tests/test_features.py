"""Disabled physics is not compiled: the generated code of the fused pass's pair terms changes.

The pair function of `fluid_rates` (and, with pairwise surface tension, its short-range
sweep) is compiled on its own, without the disk cache, for the splash's feature set and
for variants with one term switched off or on; the LLVM IR shows the term's arithmetic
appear and disappear, and the pair's result changes accordingly.
"""
import struct

import numba as nb
import numpy as np
import pytest

from sphnb.features import features_for
from sphnb.options import FLUID
from sphnb.passes import Fields, make_passes
from sphnb.physics.eos import tait_pressure, tait_sound_speed
from sphnb.physics.surface_tension import _COS_EVEN
from sphnb.solver import Simulation

from conftest import COARSE_SPLASH, case_from


def compiled_pair(tmp_path, *overrides, config="splash"):
    """(IR of the pair terms, IR of the short-range sweep or "", the pair's sums) for one
    fluid particle and its nearest fluid neighbour (of the coarse splash by default)."""
    base = COARSE_SPLASH if config == "splash" else ["lattice.spacing=0.05"]
    sim = Simulation.from_case(case_from(config, *base, *overrides), out_dir=tmp_path)
    s, prm = sim.state, sim.prm
    fluid = np.flatnonzero(s.kind == FLUID)
    s.v[fluid] = np.random.default_rng(5).normal(0.0, 0.3, (len(fluid), 2))  # approaching and shearing pairs
    p = tait_pressure(s.rho, prm.rho0, prm.b, prm.gamma)
    c = tait_sound_speed(s.rho, prm.rho0, prm.c0, prm.gamma)
    S = Fields(s.x, s.v, s.rho, p, c, s.m, s.kind, s.work.cell, s.work.cell_start, s.work.colour)
    parts = make_passes(features_for(sim.case), cache=False).parts["fluid_rates"]
    begin, pair = parts.begin, parts.pair

    @nb.njit
    def one_pair(i, j, S, prm):
        d = (S.x[i, 0] - S.x[j, 0], S.x[i, 1] - S.x[j, 1])
        mine, acc = begin(i, S, prm)
        return pair(i, j, d, d[0] * d[0] + d[1] * d[1], S, prm, mine, acc)

    i = int(fluid[len(fluid) // 2])
    j = int(fluid[np.argsort(np.linalg.norm(s.x[fluid] - s.x[i], axis=1))[1]])
    result = one_pair(i, j, S, prm)
    ir = one_pair.inspect_llvm(one_pair.signatures[0])
    near_ir = ""
    if parts.near_pair is not None:
        near_pair = parts.near_pair

        @nb.njit
        def one_near(i, j, S, prm):
            d = (S.x[i, 0] - S.x[j, 0], S.x[i, 1] - S.x[j, 1])
            mine, acc = begin(i, S, prm)
            return near_pair(i, j, d, d[0] * d[0] + d[1] * d[1], S, prm, mine, acc)

        one_near(i, j, S, prm)
        near_ir = one_near.inspect_llvm(one_near.signatures[0])
    return ir, near_ir, result


@pytest.fixture(scope="module")
def splash_pair(tmp_path_factory):
    return compiled_pair(tmp_path_factory.mktemp("splash"))


def flops(ir):
    return ir.count("fmul") + ir.count("fadd") + ir.count("fsub")


def llvm_double(value):
    """A double constant as LLVM's IR writes it (the hex of its bits)."""
    return f"0x{struct.unpack('>Q', struct.pack('>d', value))[0]:016X}"


def test_surface_tension_off_compiles_no_pair_force(splash_pair, tmp_path):
    """The pair force's short sweep, with its cosine polynomial, exists only with pairwise
    surface tension, and the polynomial never enters the main pair terms."""
    ir, near_on, _ = splash_pair
    _, near_off, _ = compiled_pair(tmp_path, "physics.surface_tension=0")
    coefficient = llvm_double(_COS_EVEN[0])  # the polynomial's leading coefficient
    assert coefficient in near_on and flops(near_on) >= 2 * len(_COS_EVEN)
    assert coefficient not in ir
    assert near_off == ""


@pytest.mark.parametrize("override, term", [("physics.xsph=0", "xsph"), ("physics.alpha=0", "viscosity")])
def test_disabled_terms_shrink_the_pair_terms(splash_pair, tmp_path, override, term):
    full, _, full_sums = splash_pair
    reduced, _, sums = compiled_pair(tmp_path, override)
    assert flops(reduced) < flops(full)
    if term == "xsph":  # the XSPH sum stays zero, the momentum sum does not change
        assert sums[3] == (0.0, 0.0) and full_sums[3] != (0.0, 0.0)
        assert sums[1] == full_sums[1]
    else:
        assert sums[1] != full_sums[1]


def test_laminar_viscosity_on_grows_the_pair_terms(splash_pair, tmp_path):
    plain, _, sums = splash_pair
    viscous, _, viscous_sums = compiled_pair(tmp_path, "physics.viscosity=0.001")
    assert flops(viscous) > flops(plain) and viscous_sums[1] != sums[1]


def test_shifting_on_grows_the_pair_terms(tmp_path):
    """Taylor-Green (periodic, no free surface) with and without the shifting sums."""
    plain, _, sums = compiled_pair(tmp_path / "a", "physics.shifting=0", config="validation/taylor_green")
    shifted, _, shifted_sums = compiled_pair(tmp_path / "b", config="validation/taylor_green")
    assert flops(shifted) > flops(plain)
    assert sums[4] == 0.0 and shifted_sums[4] > 0.0  # the kernel sum C_i


def _compiled_names(features):
    """The qualified names of the functions a feature set compiles on its own (the passes, the
    time loop), and of those shared by every feature set of its geometry (the wall state, the
    kicks, the neighbour walk that cached passes embed)."""
    from sphnb.grid import make_neighbour_walk
    from sphnb.integrate import make_integrator

    it = make_integrator(make_passes(features))
    own = {getattr(it, n).py_func.__qualname__ for n in ("evaluate", "advance", "initialise")}
    own |= {getattr(it.passes, n).py_func.__qualname__ for n in ("fluid_rates", "momentum_rates", "continuity_rates",
                                                                  "momentum_once", "continuity_once", "moments_once")}
    walk = make_neighbour_walk(features.dim, tuple(features.periodic))
    geometry = {it.kick_drift.py_func.__qualname__, it.passes.wall_state.py_func.__qualname__,
                walk.walk.py_func.__qualname__}
    return own, geometry


def test_every_specialisation_compiles_under_a_name_of_its_own():
    """numba names a symbol after the module, qualified name and a per-process counter; two
    specialisations from the same factory, compiled in two processes and loaded from the
    disk cache into a third, could share a symbol, and the first loaded then served both
    (measured: the limited splash ran the plain Riemann solver after the plain dam break).
    Nothing is compiled here: the names are fixed when the factories run."""
    base = features_for(case_from("splash", *COARSE_SPLASH))
    own, geometry = _compiled_names(base)
    assert len(own) == 9 and len(geometry) == 3
    for other in (base._replace(scheme=1), base._replace(declumping=False)):
        other_own, other_geometry = _compiled_names(other)
        assert not own & other_own and geometry == other_geometry
    periodic_own, periodic_geometry = _compiled_names(base._replace(periodic=(True, True)))
    assert not (own | geometry) & (periodic_own | periodic_geometry)
