"""Linked-cell neighbour grid built by counting sort.

Particles are binned into square cells whose side is at least the kernel
support 2h divided by REACH, then the particle arrays are physically reordered
into cell order (a gather), so that the neighbours of a particle lie in 2 REACH + 1
contiguous index ranges: one per row of the block of (2 REACH + 1)^2 cells around
it. The grid carries REACH empty padding cells on every side, so the block never
needs bounds checks.

With REACH = 2 (cells of half the support) the 5 x 5 block covers 25 (h)^2 against
the 36 h^2 of a 3 x 3 block of full-support cells, for the 4 pi h^2 of the support
disc: a third fewer candidates to test (benchmarks/throughput.py).

The grid geometry is fixed for a run (the tank does not move): `GridSpec` holds
the origin, the cell sizes and the cell counts. Along a periodic axis the cells
tile the period exactly (at least 2 REACH + 1 of them), the padding cells stay
empty, and the passes wrap cell indices and use minimum-image separations.
"""
from dataclasses import dataclass

import numba as nb
import numpy as np

OUT_OF_DOMAIN = -1
#: cells per kernel support: neighbours lie within REACH cells in each direction
REACH = 2


@dataclass(frozen=True)
class GridSpec:
    origin: tuple  # lower-left corner of the valid domain (m)
    upper: tuple  # upper-right corner of the valid domain (m)
    cell: tuple  # cell sides (m) in x and y, each >= kernel support / REACH
    nx: int  # cells per row, including the REACH padding cells on each side
    ny: int
    periodic: tuple = (False, False)

    @property
    def n_cells(self):
        return self.nx * self.ny


def make_grid_spec(lower, upper, support, periodic=(False, False)):
    """Cells of side >= `support` / REACH covering [lower, upper], plus REACH padding
    cells per side.

    A periodic axis must span at least 2 REACH + 1 cells, so that the block around
    a cell never holds the same cell twice.
    """
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    extent = upper - lower
    side = support / REACH
    counts = np.maximum(np.floor(extent / side).astype(np.int64), 1)
    cells = []
    for axis in range(2):
        if periodic[axis]:
            if counts[axis] < 2 * REACH + 1:
                raise ValueError(f"a periodic length of {extent[axis]:g} m holds fewer than "
                                 f"{(2 * REACH + 1) / REACH:g} kernel supports ({support:g} m): make the domain "
                                 "longer or h smaller")
            cells.append(float(extent[axis] / counts[axis]))
        else:
            cells.append(float(np.max(extent / counts)))
    counts = np.array([int(np.ceil(extent[a] / cells[a] - 1e-9)) for a in range(2)])
    return GridSpec(
        origin=(float(lower[0]), float(lower[1])),
        upper=(float(upper[0]), float(upper[1])),
        cell=(cells[0], cells[1]),
        nx=int(counts[0]) + 2 * REACH,
        ny=int(counts[1]) + 2 * REACH,
        periodic=(bool(periodic[0]), bool(periodic[1])),
    )


@nb.njit(parallel=True, cache=True)
def assign_cells(x, ox, oy, ux, uy, inv_cx, inv_cy, nx, cell_of):
    """Cell index of every particle (padding offset included); OUT_OF_DOMAIN outside."""
    for i in nb.prange(x.shape[0]):
        xi = x[i, 0]
        yi = x[i, 1]
        if xi >= ox and xi < ux and yi >= oy and yi < uy:
            cx = int((xi - ox) * inv_cx) + REACH
            cy = int((yi - oy) * inv_cy) + REACH
            cell_of[i] = cy * nx + cx
        else:  # also catches NaN, for which every comparison is false
            cell_of[i] = OUT_OF_DOMAIN


@nb.njit(cache=True)
def counting_sort(cell_of, n_cells, cell_start, order, cell_sorted):
    """Stable counting sort of particles by cell.

    Fills `cell_start` (n_cells + 1 prefix offsets), `order` (sorted position ->
    old index) and `cell_sorted` (cell of each sorted particle). Returns the
    index of the first particle outside the domain, or -1 if none.
    """
    cell_start[:] = 0
    for i in range(cell_of.shape[0]):
        c = cell_of[i]
        if c < 0:
            return i
        cell_start[c + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    # reuse cell_sorted as the running insertion cursor per cell is not possible
    # (it is per particle), so walk with a copy of the offsets
    cursor = cell_start[:n_cells].copy()
    for i in range(cell_of.shape[0]):
        c = cell_of[i]
        k = cursor[c]
        order[k] = i
        cell_sorted[k] = c
        cursor[c] = k + 1
    return -1


@nb.njit(parallel=True, cache=True)
def gather_particles(order, x, vh, acc, rhoh, drho, m, kind, pid, wide, tmp_kind, tmp_pid):
    """Reorder every per-particle array of the time loop by `order` in two parallel
    loops (gather into the (N, 3 dim + 3) buffer `wide` and the integer buffers, then
    copy back). One loop per array cost two thread wake-ups each, 16 per step."""
    d = x.shape[1]
    for k in nb.prange(order.shape[0]):
        o = order[k]
        for a in range(d):
            wide[k, a] = x[o, a]
            wide[k, d + a] = vh[o, a]
            wide[k, 2 * d + a] = acc[o, a]
        wide[k, 3 * d] = rhoh[o]
        wide[k, 3 * d + 1] = drho[o]
        wide[k, 3 * d + 2] = m[o]
        tmp_kind[k] = kind[o]
        tmp_pid[k] = pid[o]
    for k in nb.prange(order.shape[0]):
        for a in range(d):
            x[k, a] = wide[k, a]
            vh[k, a] = wide[k, d + a]
            acc[k, a] = wide[k, 2 * d + a]
        rhoh[k] = wide[k, 3 * d]
        drho[k] = wide[k, 3 * d + 1]
        m[k] = wide[k, 3 * d + 2]
        kind[k] = tmp_kind[k]
        pid[k] = tmp_pid[k]


@nb.njit(inline="always", cache=True)
def neighbour_span(ci, row, seg, nx, ny, px, py):
    """Cells [a, b) of the block around cell ci, by row (-REACH to REACH) and segment.

    Without periodicity, segment 0 is the whole contiguous row of 2 REACH + 1
    cells (the padding makes it safe at the edges) and segment 1 is empty. Along
    a periodic x a row that wraps splits into its in-range cells (segment 0) and
    the cells from the opposite side (segment 1); a periodic y wraps the row.
    """
    cy = ci // nx
    cx = ci - cy * nx
    ry = cy + row
    if py:
        n_real_y = ny - 2 * REACH
        if ry < REACH:
            ry += n_real_y
        elif ry >= ny - REACH:
            ry -= n_real_y
    base = ry * nx
    if not px:
        if seg == 0:
            return base + cx - REACH, base + cx + REACH + 1
        return 0, 0
    first = REACH  # the first and last real cells of a row
    last = nx - REACH - 1
    if seg == 0:
        return base + max(cx - REACH, first), base + min(cx + REACH, last) + 1
    if cx - REACH < first:  # the row runs off the left: its rest is at the right end
        return base + last + 1 - (first - (cx - REACH)), base + last + 1
    if cx + REACH > last:  # ... off the right: its rest is at the left end
        return base + first, base + first + (cx + REACH - last)
    return 0, 0


@nb.njit(inline="always", cache=True)
def minimum_image(d, length, periodic):
    """Separation along a periodic axis of the given length, wrapped to [-L/2, L/2]."""
    if periodic:
        return d - length * np.rint(d / length)
    return d


def brute_force_pairs(x, radius, lengths=None):
    """All pairs (i < j) closer than `radius`, by direct comparison (for tests);
    `lengths` = (Lx or None, Ly or None) applies minimum-image periodicity."""
    d = x[:, None, :] - x[None, :, :]
    if lengths is not None:
        for axis, length in enumerate(lengths):
            if length:
                d[..., axis] -= length * np.rint(d[..., axis] / length)
    r2 = np.einsum("ijk,ijk->ij", d, d)
    i, j = np.nonzero(np.triu(r2 < radius * radius, k=1))
    return set(zip(i.tolist(), j.tolist()))


@nb.njit(cache=True)
def _grid_pairs(x, cell_sorted, cell_start, nx, ny, px, py, lx, ly, radius, out):
    n = 0
    r2max = radius * radius
    for i in range(x.shape[0]):
        c = cell_sorted[i]
        for row in range(-REACH, REACH + 1):
            for seg in range(2):
                a, b = neighbour_span(c, row, seg, nx, ny, px, py)
                for j in range(cell_start[a], cell_start[b]):
                    if j <= i:
                        continue
                    dx = minimum_image(x[i, 0] - x[j, 0], lx, px)
                    dy = minimum_image(x[i, 1] - x[j, 1], ly, py)
                    if dx * dx + dy * dy < r2max:
                        out[n, 0] = i
                        out[n, 1] = j
                        n += 1
    return n


def grid_pairs(x, spec, radius):
    """Pairs found through the cell grid, as original indices (for tests)."""
    n = x.shape[0]
    cell_of = np.empty(n, np.int64)
    assign_cells(x, spec.origin[0], spec.origin[1], spec.upper[0], spec.upper[1], 1.0 / spec.cell[0],
                 1.0 / spec.cell[1], spec.nx, cell_of)
    cell_start = np.empty(spec.n_cells + 1, np.int64)
    order = np.empty(n, np.int64)
    cell_sorted = np.empty(n, np.int64)
    bad = counting_sort(cell_of, spec.n_cells, cell_start, order, cell_sorted)
    if bad >= 0:
        raise ValueError(f"particle {bad} lies outside the grid")
    xs = x[order]
    out = np.empty((n * (n - 1) // 2 + 1, 2), np.int64)
    px, py = spec.periodic
    lx, ly = spec.upper[0] - spec.origin[0], spec.upper[1] - spec.origin[1]
    k = _grid_pairs(xs, cell_sorted, cell_start, spec.nx, spec.ny, px, py, lx, ly, radius, out)
    pairs = set()
    for a, b in out[:k]:
        i, j = int(order[a]), int(order[b])
        pairs.add((min(i, j), max(i, j)))
    return pairs
