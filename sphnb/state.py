"""Particle state: the arrays that define a run at one instant, and the buffers the time loop reuses.

Rows are kept in cell order (they are physically reordered every step); `pid` maps each
row back to the particle's permanent id. Everything needed to continue a run
bit-identically is in `Particles` plus `t` and `step`: that is what a checkpoint holds.
"""
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from .grid import SIDE, block_schedule
from .options import FLUID


# scratch lists per thread: the neighbour list and the shorter list of the second sweep (sphnb.loops)
LISTS = 2


class Particles(NamedTuple):
    """The state of every particle (each field is checkpointed)."""

    x: np.ndarray  # (N, dim) positions
    v: np.ndarray  # (N, dim) velocities
    rho: np.ndarray  # densities
    m: np.ndarray  # masses
    kind: np.ndarray  # int8 particle kinds (sphnb.options.Kind)
    material: np.ndarray  # int8 material ids: rows of the material table (physics.eos)
    pid: np.ndarray  # int64 permanent ids
    acc: np.ndarray  # (N, dim) dv/dt at the last evaluation
    drho: np.ndarray  # drho/dt at the last evaluation
    drift: np.ndarray  # (N, dim) position-correction velocity u (XSPH, shifting, declumping) at the last evaluation


CHECKPOINT_ARRAYS = Particles._fields
# what a checkpoint may lack, and the value its particles then take: material ids came with the
# material table (the one fluid of earlier checkpoints is material 0)
CHECKPOINT_DEFAULTS = {"material": np.int8(0)}
# checkpointed arrays that earlier checkpoints hold under another name
CHECKPOINT_RENAMED = {"xsph": "drift"}


def missing_checkpoint_arrays(arrays):
    """The checkpointed arrays that `arrays` (as a checkpoint stores them) lacks."""
    have = {CHECKPOINT_RENAMED.get(k, k) for k in arrays}
    return [k for k in CHECKPOINT_ARRAYS if k not in have and k not in CHECKPOINT_DEFAULTS]


class MomentColumns(NamedTuple):
    """The columns of the volume-moments buffer (Work.moments) in `dim` dimensions: what the
    moments pass writes (passes "volume_moments"), what the surface-geometry passes of the
    continuum surface force add (physics.csf), and every reader takes from it."""

    gradient: int  # the colour gradient g_i: dim columns from here
    div_r: int  # div r_i
    correction: int  # the kernel correction B_i: dim^2 columns from here
    velocity_gradient: int  # grad v_i: dim^2 columns from here, where the scheme reads it
    surface: int  # the surface geometry: unit normal (dim), weight, depth, curvature, where read
    width: int  # the columns the moments fill


SURFACE_COLUMNS_BEYOND_NORMAL = 3  # the surface weight, depth and curvature after the normal


def moment_columns(dim, velocity_gradient, surface=False):
    """The layout of the moments buffer: g_i, div r_i, B_i [, grad v_i] [, the surface geometry]."""
    grad_v = dim + 1 + dim * dim
    surface_col = grad_v + (dim * dim if velocity_gradient else 0)
    return MomentColumns(gradient=0, div_r=dim, correction=dim + 1, velocity_gradient=grad_v, surface=surface_col,
                         width=surface_col + (dim + SURFACE_COLUMNS_BEYOND_NORMAL if surface else 0))


def moment_layout(features):
    """The moments buffer's layout for a feature set."""
    return moment_columns(features.dim, features.velocity_gradient, features.tension.surface_geometry)


def reorder_columns(dim):
    """Columns the sort's reorder gathers through the moments buffer: x, v, dv/dt, rho, drho/dt,
    m, and the kind and material in one (integrate.reorder)."""
    return 3 * dim + 4


class Work(NamedTuple):
    """Buffers reused by every step: nothing is allocated inside the time loop."""

    vh: np.ndarray  # (N, dim) half-step velocity (predictor-corrector), or the advective step's held
    # acceleration (dual-criteria stepping); no rows otherwise
    rhoh: np.ndarray  # half-step density (predictor-corrector; no rows with Verlet)
    p: np.ndarray  # pressure
    c: np.ndarray  # sound speed
    cell_of: np.ndarray  # cell of each row before the sort (the sort's cursor), then the reorder's id buffer
    cell: np.ndarray  # int32 cell of each row after the sort
    order: np.ndarray  # int32 sorted row -> previous row
    cell_start: np.ndarray  # first row of each cell, then of the parking bin of removed particles (n_cells + 2)
    moments: np.ndarray  # (N, moments_buffer_columns): g_i, div r_i, B_i [, grad v_i] [, surface] (MomentColumns); from the
    # sort to the moments pass the reorder's gather buffer, and Shepard's densities
    nbr: np.ndarray  # (threads, LISTS, capacity) per-thread neighbour lists
    blocks: np.ndarray  # (n_blocks, 6) the cell blocks of the each-pair-once passes (grid.block_schedule) ...
    colour_start: np.ndarray  # ... sorted by colour, colour c from row colour_start[c]
    block_owner: np.ndarray  # (n_blocks,) scratch: the thread that runs each block
    materials: np.ndarray  # (materials, 4) the run's material table (physics.eos), rows by material id

    @property
    def schedule(self):
        """What an each-pair-once pass takes (sphnb.loops.pair_once_pass)."""
        return self.blocks, self.colour_start, self.block_owner


def moments_buffer_columns(features):
    """Columns of the moments buffer: the moments, or the reorder's gather, whichever is wider."""
    return max(moment_layout(features).width, reorder_columns(features.dim))


def bytes_per_particle(dim, features):
    """The bytes a particle's rows take in Particles and Work (what allocate_work makes): the
    checkpointed arrays (x, v, acc, drift: dim floats each; rho, m, drho, pid; kind, material), the
    half-step state of the predictor-corrector or the held acceleration of dual-criteria stepping,
    p, c, the sort's three index arrays and the moments buffer."""
    checkpointed = 4 * 8 * dim + 3 * 8 + 8 + 1 + 1
    half_step = 8 * dim if features.dual_stepping else 0 if features.verlet else 8 * dim + 8
    return checkpointed + half_step + 2 * 8 + 8 + 4 + 4 + 8 * moments_buffer_columns(features)


def neighbour_capacity(most_per_cell, dim):
    """List slots that hold every neighbour candidate of a particle: the block of cells
    around it times the fullest cell, with room to spare for compression."""
    return max(64, 2 * max(1, most_per_cell) * SIDE ** dim)


@dataclass
class State:
    particles: Particles
    t: float = 0.0
    step: int = 0
    work: Work = None

    @classmethod
    def from_scene(cls, scene):
        n, dim = scene.x.shape
        return cls(Particles(
            x=np.ascontiguousarray(scene.x, dtype=np.float64),
            v=np.ascontiguousarray(scene.v, dtype=np.float64),
            rho=np.ascontiguousarray(scene.rho, dtype=np.float64),
            m=np.ascontiguousarray(scene.m, dtype=np.float64),
            kind=np.ascontiguousarray(scene.kind, dtype=np.int8),
            material=np.ascontiguousarray(scene.material, dtype=np.int8),
            pid=np.arange(n, dtype=np.int64),
            acc=np.zeros((n, dim)),
            drho=np.zeros(n),
            drift=np.zeros((n, dim)),
        ))

    @classmethod
    def from_arrays(cls, arrays, t, step):
        """A state from checkpointed arrays (CHECKPOINT_DEFAULTS fills what an earlier checkpoint lacks)."""
        arrays = {CHECKPOINT_RENAMED.get(k, k): v for k, v in arrays.items()}
        n = len(arrays["x"])
        full = {k: arrays[k] if k in arrays else np.full(n, CHECKPOINT_DEFAULTS[k]) for k in CHECKPOINT_ARRAYS}
        return cls(Particles(**{k: np.ascontiguousarray(v) for k, v in full.items()}), t=float(t), step=int(step))

    def __getattr__(self, name):  # state.x, state.rho, ... read the particle arrays
        if name in CHECKPOINT_ARRAYS:
            return getattr(self.particles, name)
        raise AttributeError(name)

    @property
    def n(self):
        return self.particles.x.shape[0]

    @property
    def dim(self):
        return self.particles.x.shape[1]

    def allocate_work(self, grid, capacity, features, materials):
        """Buffers for a run on `grid` (a grid.GridSpec) with the given feature set
        (sphnb.features.Features): the moments buffer holds grad v_i where the scheme reads it,
        the half-step state is kept only for the predictor-corrector, vh also for dual-criteria
        stepping (its held acceleration)."""
        n, dim = self.n, self.dim
        blocks, colour_start = block_schedule(grid)
        half_step = 0 if features.verlet else n
        self.work = Work(
            vh=np.zeros((n if features.dual_stepping else half_step, dim)),
            rhoh=np.zeros(half_step),
            p=np.zeros(n),
            c=np.zeros(n),
            cell_of=np.zeros(n, np.int64),
            cell=np.zeros(n, np.int32),
            order=np.zeros(n, np.int32),
            cell_start=np.zeros(grid.n_cells + 2, np.int64),
            moments=np.zeros((n, moments_buffer_columns(features))),
            nbr=np.zeros((nb.config.NUMBA_NUM_THREADS, LISTS, capacity), np.int64),
            blocks=blocks,
            colour_start=colour_start,
            block_owner=np.zeros(blocks.shape[0], np.int64),
            materials=np.ascontiguousarray(materials, dtype=np.float64),
        )

    def grow_neighbour_lists(self, capacity):
        """Replace the neighbour lists by larger ones (the time loop asks when it needed more)."""
        if capacity > self.work.nbr.shape[2]:
            self.work = self.work._replace(
                nbr=np.zeros((nb.config.NUMBA_NUM_THREADS, LISTS, capacity), np.int64))

    def checkpoint_arrays(self):
        """The checkpointed arrays. The rows of drift that belong to walls hold what the sort left
        there (no pass writes them, the walls never drift): they are saved as zeros, so that a
        run and its resumed twin write the same checkpoint."""
        arrays = self.particles._asdict()
        drift = arrays["drift"].copy()
        drift[self.particles.kind != FLUID] = 0.0
        arrays["drift"] = drift
        return arrays

    def in_id_order(self):
        """Permutation that puts rows in id order (for output)."""
        return np.argsort(self.particles.pid, kind="stable")

    def nbytes(self):
        return sum(a.nbytes for a in self.particles) + sum(a.nbytes for a in self.work)
