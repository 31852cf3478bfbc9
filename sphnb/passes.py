"""The compiled pair passes of one feature set: the scheme's pass specs (sphnb.scheme), composed
into loop forms (sphnb.compose) and wrapped by the CPU shells (sphnb.loops).

`make_passes(features)` returns a `Passes` whose attributes run the passes:

    wall_state        dummy-wall p, rho, c                          out = (p, rho, c)
    shepard_density   Shepard-corrected density                     out = (rho,)
    volume_moments    g_i, div r_i, B_i [, grad v_i]                out = (moments,)
    pair_potential    each fluid particle's pairwise surface energy out = (energy,)
    momentum_rates    dv/dt and u (Verlet's first pass)             out = (acc, xsph)
    momentum_acoustic the acoustic forces, added to dv/dt           out = (acc,)
    momentum_advective the other forces and u                       out = (acc, xsph)
                      (these two with dual-criteria stepping)
    continuity_rates  drho/dt                                       out = (drho,)
    fluid_rates       both in one sweep (predictor-corrector)       out = (drho, acc, xsph)
    surface_normals   the surface normal, weight and depth          out = (moments,)
    surface_curvature the curvature at the surface                  out = (moments,)
    surface_force     the surface-tension model's own force, added  out = (acc,)
                      to dv/dt (these three where the model has them: CSF)
    momentum_once, continuity_once, moments_once
                      the same three with each pair visited once (sphnb.loops.pair_once_pass;
                      the time loop runs continuity in this form), out as above plus, where
                      `scratch_columns[name]` > 0, a scratch array of that many columns

Each gather pass is called as run(S, prm, grid, out, nbr) and each each-pair-once pass as
run(S, prm, grid, out, nbr, schedule) (Work.schedule), with S a `Fields`. `parts[name]`
keeps the composed functions, for another shell or a test.
"""
import functools
from typing import NamedTuple

import numpy as np

from .compose import gather_parts, once_parts
from .jit import disk_cached
from .loops import OnceParts, gather_pass, pair_once_pass
from .scheme import feature_specs, geometry_specs
from .state import moment_layout

# the compiled name of each pass: (spec, form)
GATHER = {"momentum_rates": "momentum", "continuity_rates": "continuity", "fluid_rates": "rates",
          "surface_normals": "surface_normals", "surface_curvature": "surface_curvature",
          "surface_force": "surface_force", "momentum_acoustic": "momentum_acoustic",
          "momentum_advective": "momentum_advective"}
ONCE = {"momentum_once": "momentum", "continuity_once": "continuity", "moments_once": "volume_moments"}
OUTPUT_ARRAYS = {"momentum": 2, "continuity": 1, "volume_moments": 1}


class Fields(NamedTuple):
    """The arrays the passes read (rows in cell order)."""

    x: np.ndarray  # (N, dim) positions
    v: np.ndarray  # (N, dim) velocities
    rho: np.ndarray  # densities
    p: np.ndarray  # pressures
    c: np.ndarray  # sound speeds
    m: np.ndarray  # masses
    kind: np.ndarray  # particle kinds (sphnb.options)
    material: np.ndarray  # material ids (rows of the material table, physics.eos)
    cell: np.ndarray  # cell of each row
    cell_start: np.ndarray  # first row of each cell
    moments: np.ndarray  # (N, >= width): the volume moments (sphnb.state.MomentColumns)
    materials: np.ndarray  # the material table (physics.eos), rows by material id


class Passes:
    """The compiled passes of one feature set (attributes named as in the module docstring)."""

    def __init__(self, features, specs, parts, scratch_columns, compiled):
        self.features = features
        self.specs = specs
        self.parts = parts
        self.scratch_columns = scratch_columns
        for name, run in compiled.items():
            setattr(self, name, run)

    @staticmethod
    def fields(particles, work):
        """The Fields of a state's particles and work buffers."""
        return Fields(particles.x, particles.v, particles.rho, work.p, work.c, particles.m, particles.kind,
                      particles.material, work.cell, work.cell_start, work.moments, work.materials)

    def colour_gradient(self, state, prm, grid):
        """Run the moments pass on a (sorted) State: (g_i (N, dim), div r_i (N,)), views into its
        moments buffer, which the next step fills anew anyway."""
        work = state.work
        self.volume_moments(self.fields(state.particles, work), prm, grid, (work.moments,), work.nbr)
        col = moment_layout(self.features)
        return work.moments[:, col.gradient:col.gradient + state.dim], work.moments[:, col.div_r]

    def per_particle(self, name, state, prm, grid):
        """A gather pass with one value per particle (pair_potential) on a State."""
        out = np.zeros(state.n)
        getattr(self, name)(self.fields(state.particles, state.work), prm, grid, (out,), state.work.nbr)
        return out


def _compile(parts, dim, periodic, tag, cache, runtime=frozenset()):
    """Wrap every pass of `parts` in its CPU shell (gather_pass, or pair_once_pass for OnceParts),
    with disk-cache entries under `tag`; the passes named in `runtime` keep numba's runtime
    (PassSpec.runtime)."""
    compiled = {}
    for name, p in parts.items():
        shell = pair_once_pass if isinstance(p, OnceParts) else gather_pass
        run, block = shell(dim, periodic, *p, cache=cache, runtime=name in runtime)
        disk_cached(block, f"passes.{name}.block:{tag}")
        compiled[name] = disk_cached(run, f"passes.{name}:{tag}")
    return compiled


@functools.lru_cache(maxsize=None)
def geometry_passes(features, cache=True):
    """(specs, parts, compiled) of the passes whose terms depend only on the dimension, the
    periodic axes and the materials (wall state, Shepard, volume moments, pair potential): one compilation serves
    every feature set of that geometry. `features` is the geometry's canonical feature set."""
    specs = geometry_specs(features.dim)
    parts = {name: gather_parts(spec, features.dim, features) for name, spec in specs.items()}
    tag = f"dim={features.dim},periodic={tuple(features.periodic)},materials={features.materials}"
    return specs, parts, _compile(parts, features.dim, tuple(features.periodic), tag, cache)


def geometry_features(features):
    """The feature set the geometry passes are composed with: only the dimension, the periodic
    axes and the number of materials of `features` (their terms read nothing else)."""
    return type(features)(dim=features.dim, periodic=tuple(features.periodic), materials=features.materials)


def make_passes(features, cache=True):
    """Compile (or load from numba's cache) the passes of one feature set.

    `cache=False` skips the disk cache, so that the generated code can be inspected."""
    specs = feature_specs(features)
    parts, scratch = {}, {}
    for name, spec_name in GATHER.items():
        if spec_name in specs:
            parts[name] = gather_parts(specs[spec_name], features.dim, features)
    if "volume_moments" in specs:
        parts["volume_moments"] = gather_parts(specs["volume_moments"], features.dim, features)
    shared_specs, shared_parts, shared = geometry_passes(geometry_features(features), cache)
    all_specs = {**shared_specs, **specs}
    for name, spec_name in ONCE.items():
        form = once_parts(all_specs[spec_name], features.dim, features, OUTPUT_ARRAYS[spec_name])
        parts[name] = form.parts
        scratch[name] = form.scratch_columns
    runtime = {name for name, spec_name in {**GATHER, **ONCE}.items()
               if name in parts and all_specs[spec_name].runtime}
    compiled = _compile(parts, features.dim, tuple(features.periodic), features.tag(), cache, runtime)
    return Passes(features, all_specs, {**shared_parts, **parts}, scratch, {**shared, **compiled})
