"""Disabled physics is not compiled: the generated code of each pass's pair terms changes.

The pair function of the passes the default step runs (the momentum pass and its
short-range sweep of the pairwise surface tension, the each-pair-once continuity pass, the
volume moments) is compiled on its own, without the disk cache, for a feature set and for
variants with one term switched off or on; the LLVM IR shows the term's arithmetic appear
and disappear, and the pair's sums change accordingly. The sums are read by channel name
from the pass's spec (sphnb.scheme).
"""
import struct

import numba as nb
import numpy as np
import pytest

from sphnb.compose import carried_channels
from sphnb.features import case_materials, features_for
from sphnb.options import FLUID
from sphnb.passes import Fields, make_passes
from sphnb.physics.eos import tait_pressure, tait_sound_speed
from sphnb.physics.pairwise import _COS_EVEN
from sphnb.solver import Simulation

from conftest import COARSE_SPLASH, case_from

# (pass, spec) of the passes compared here
GATHER_SPECS = {"fluid_rates": "rates", "volume_moments": "volume_moments"}


def _pair_setup(tmp_path, overrides, config):
    base = COARSE_SPLASH if config == "splash" else ["lattice.spacing=0.05"]
    sim = Simulation.from_case(case_from(config, *base, *overrides), out_dir=tmp_path)
    s = sim.state
    fluid = np.flatnonzero(s.kind == FLUID)
    s.v[fluid] = np.random.default_rng(5).normal(0.0, 0.3, (len(fluid), 2))  # approaching and shearing pairs
    water = case_materials(sim.case)[0]
    p = tait_pressure(s.rho, water.rho0, water.b, water.gamma)
    c = tait_sound_speed(s.rho, water.rho0, water.c0, water.gamma)
    S = Fields(s.x, s.v, s.rho, p, c, s.m, s.kind, s.material, s.work.cell, s.work.cell_start, s.work.moments,
               s.work.materials)
    i = int(fluid[len(fluid) // 2])
    j = int(fluid[np.argsort(np.linalg.norm(s.x[fluid] - s.x[i], axis=1))[1]])
    return sim, S, i, j


def _one_pair(begin, pair):
    """A compiled call of a pass's pair function (gather or each-pair-once form) for the 2-D pair i, j."""
    @nb.njit
    def one_pair(i, j, S, prm):
        d = (S.x[i, 0] - S.x[j, 0], S.x[i, 1] - S.x[j, 1])
        mine, acc = begin(i, S, prm)
        return pair(i, j, d, d[0] * d[0] + d[1] * d[1], S, prm, mine, acc)

    return one_pair


def _ir(f):
    return f.inspect_llvm(f.signatures[0])


def compiled_pair(tmp_path, *overrides, config="splash", name="fluid_rates"):
    """(IR of the pair terms, IR of the short-range sweep or "", the pair's sums by channel) of a
    gather pass for one fluid particle and its nearest fluid neighbour (of the coarse splash by
    default)."""
    sim, S, i, j = _pair_setup(tmp_path, overrides, config)
    passes = make_passes(features_for(sim.case), cache=False)
    parts = passes.parts[name]
    channels = [c.name for c in carried_channels(passes.specs[GATHER_SPECS[name]])]
    one_pair = _one_pair(parts.begin, parts.pair)
    sums = dict(zip(channels, one_pair(i, j, S, sim.prm)))
    near_ir = ""
    if parts.near_pair is not None:
        one_near = _one_pair(parts.begin, parts.near_pair)
        one_near(i, j, S, sim.prm)
        near_ir = _ir(one_near)
    return _ir(one_pair), near_ir, sums


def compiled_once(tmp_path, *overrides, config="splash", name="continuity_once"):
    """(IR of the pair terms, the pair's (sums, share)) of an each-pair-once pass."""
    sim, S, i, j = _pair_setup(tmp_path, overrides, config)
    parts = make_passes(features_for(sim.case), cache=False).parts[name]
    one_pair = _one_pair(parts.begin, parts.terms)
    result = one_pair(i, j, S, sim.prm)
    return _ir(one_pair), result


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
    if term == "xsph":  # the XSPH sum is not carried at all, the momentum sum does not change
        assert "xsph_sum" not in sums and full_sums["xsph_sum"] != (0.0, 0.0)
        assert sums["accel"] == full_sums["accel"]
    else:
        assert sums["accel"] != full_sums["accel"]


def test_laminar_viscosity_on_grows_the_pair_terms(splash_pair, tmp_path):
    plain, _, sums = splash_pair
    viscous, _, viscous_sums = compiled_pair(tmp_path, "physics.viscosity=0.001")
    assert flops(viscous) > flops(plain) and viscous_sums["accel"] != sums["accel"]


def test_shifting_on_grows_the_pair_terms(tmp_path):
    """Taylor-Green (periodic, no free surface) with and without the shifting sums. The moments
    buffer is zero here, so every neighbour reads as at a free surface."""
    plain, _, sums = compiled_pair(tmp_path / "a", "physics.shifting=0", config="validation/taylor_green")
    shifted, _, shifted_sums = compiled_pair(tmp_path / "b", config="validation/taylor_green")
    assert flops(shifted) > flops(plain)
    assert "shift_sum" not in sums and shifted_sums["shift_sum"] != (0.0, 0.0)
    assert "near_surface" not in sums and shifted_sums["near_surface"] == 1.0


def test_density_diffusion_on_grows_the_continuity_pass(tmp_path):
    """The each-pair-once continuity pass (the one the step runs) with and without delta-SPH:
    both the particle's sum and its neighbour's share change."""
    plain, (sums, share) = compiled_once(tmp_path / "a")
    diffused, (d_sums, d_share) = compiled_once(tmp_path / "b", "physics.density_diffusion=0.1")
    assert flops(diffused) > flops(plain)
    assert d_sums[0] != sums[0] and d_share[0] != share[0]


def test_the_velocity_gradient_sums_only_with_the_reconstructed_scheme(tmp_path):
    """The moments pass sums H_i only for the reconstructed Riemann solver, which reads grad v."""
    plain, _, sums = compiled_pair(tmp_path / "a", "physics.scheme=riemann-limited", name="volume_moments")
    full, _, full_sums = compiled_pair(tmp_path / "b", name="volume_moments")
    assert flops(full) > flops(plain)
    assert "grad_v" not in sums and any(full_sums["grad_v"])
    assert sums["correction"] == full_sums["correction"]


def test_kernel_correction_on_grows_the_continuity_pass(tmp_path):
    plain, (sums, _) = compiled_once(tmp_path / "a", "physics.kernel_correction=false")
    corrected, (c_sums, _) = compiled_once(tmp_path / "b")
    assert flops(corrected) > flops(plain)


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
