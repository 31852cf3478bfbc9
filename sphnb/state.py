"""Particle state: the arrays that define a run at one instant, and the work buffers.

Arrays are kept in cell order (they are physically reordered every step);
`pid` maps each row back to the particle's permanent id. Everything needed to
continue a run bit-identically is in `CHECKPOINT_ARRAYS` plus `t` and `step`.
"""
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .passes import LIST_CAPACITY

CHECKPOINT_ARRAYS = ("x", "v", "rho", "m", "kind", "pid", "acc", "drho", "xsph")


@dataclass
class State:
    x: np.ndarray  # (N, dim) positions
    v: np.ndarray  # (N, dim) velocities
    rho: np.ndarray  # densities
    m: np.ndarray  # masses
    kind: np.ndarray  # int8: 0 fluid, 1 dummy wall, 2 repulsive boundary
    pid: np.ndarray  # int64 permanent particle ids
    acc: np.ndarray  # (N, dim) dv/dt at the last evaluation
    drho: np.ndarray  # drho/dt at the last evaluation
    xsph: np.ndarray  # (N, dim) XSPH velocity correction at the last evaluation
    t: float = 0.0
    step: int = 0
    work: dict = field(default_factory=dict)

    @classmethod
    def from_scene(cls, scene):
        n, dim = scene.x.shape
        s = cls(
            x=np.ascontiguousarray(scene.x, dtype=np.float64),
            v=np.ascontiguousarray(scene.v, dtype=np.float64),
            rho=np.ascontiguousarray(scene.rho, dtype=np.float64),
            m=np.ascontiguousarray(scene.m, dtype=np.float64),
            kind=np.ascontiguousarray(scene.kind, dtype=np.int8),
            pid=np.arange(n, dtype=np.int64),
            acc=np.zeros((n, dim)),
            drho=np.zeros(n),
            xsph=np.zeros((n, dim)),
        )
        return s

    @classmethod
    def from_arrays(cls, arrays, t, step):
        return cls(**{k: np.ascontiguousarray(arrays[k]) for k in CHECKPOINT_ARRAYS}, t=float(t), step=int(step))

    @property
    def n(self):
        return self.x.shape[0]

    @property
    def dim(self):
        return self.x.shape[1]

    def allocate_work(self, n_cells):
        """Buffers reused by every step (no allocation inside the time loop)."""
        n, dim = self.x.shape
        self.work = dict(
            vh=np.zeros((n, dim)),
            rhoh=np.zeros(n),
            p=np.zeros(n),
            c=np.zeros(n),
            cell_of=np.zeros(n, np.int64),
            cell=np.zeros(n, np.int64),
            order=np.zeros(n, np.int64),
            cell_start=np.zeros(n_cells + 1, np.int64),
            tmp2=np.zeros((n, 3 * dim + 3)),  # the reorder's gather buffer (grid.gather_particles)
            tmp1=np.zeros(n),
            tmp_kind=np.zeros(n, np.int8),
            tmp_pid=np.zeros(n, np.int64),
            nbr=np.zeros((nb.config.NUMBA_NUM_THREADS, 2, LIST_CAPACITY), np.int64),  # neighbour lists per thread
            colour=np.zeros((n, dim + 1)),  # colour gradient g_i and div r_i (passes.colour_gradient)
        )

    def checkpoint_arrays(self):
        return {k: getattr(self, k) for k in CHECKPOINT_ARRAYS}

    def in_id_order(self):
        """Permutation that puts rows in id order (for output)."""
        return np.argsort(self.pid, kind="stable")
