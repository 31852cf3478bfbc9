"""Linked-cell neighbour grid: cells, the counting sort into cell order, and the one neighbour walk.

Particles are binned into cells whose sides are at least the kernel support 2h divided
by REACH, and the particle arrays are physically reordered into cell order (a gather),
so that the neighbours of a particle lie in contiguous index ranges: one per row of
the block of (2 REACH + 1)^dim cells around it (5 rows in 2-D, 25 in 3-D), a row
running along x. The grid carries REACH empty padding cells on every side, so the block
never needs bounds checks.

With REACH = 2 (cells of half the support) the 5 x 5 block covers 25 h^2 against the
36 h^2 of a 3 x 3 block of full-support cells, for the 4 pi h^2 of the support disc:
a third fewer candidates to test.

Along a periodic axis the cells tile the period exactly (at least 2 REACH + 1 of them),
the padding cells stay empty, the walk wraps cell indices, and separations are minimum
images.

`make_neighbour_walk` builds the neighbour walks of sphnb: every pass, the test helper
`grid_pairs` and the diagnostics list their neighbours through it. Its `forward_walk`
lists only the half of a particle's neighbours that come after it (later rows of its own
cell and the next REACH cells of its x-row, then the rows of the block above), so that every
pair is found once: the walk of the each-pair-once passes (sphnb.loops.pair_once_pass),
which run over the blocks of `block_schedule`.
"""
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb

from .jit import closure, disk_cached, specialise, term
import numpy as np

from .vec import load, norm2, sub, take, wrap_separation
from .options import REMOVED

OUT_OF_DOMAIN = -1
#: cells per kernel support: neighbours lie within REACH cells in each direction
REACH = 2
SIDE = 2 * REACH + 1
#: the smallest side, in cells, of a block of the each-pair-once passes (block_schedule)
BLOCK_CELLS = 2 * REACH


class GridParams(NamedTuple):
    """What compiled code needs to know of the grid, per axis (flat: numba's parallel loops
    cannot take a named tuple that holds tuples). In 2-D the z entries are inert."""

    ox: float  # lower corner of the valid domain (m)
    oy: float
    oz: float
    ux: float  # upper corner (m)
    uy: float
    uz: float
    ix: float  # 1 / cell side (1/m)
    iy: float
    iz: float
    nx: int  # cells per axis, padding included
    ny: int
    nz: int
    lx: float  # extent along each axis (m): the period where the axis is periodic
    ly: float
    lz: float


@term
def grid_lengths(g, dim):
    return take(g.lx, g.ly, g.lz, dim)


@dataclass(frozen=True)
class GridSpec:
    """The fixed geometry of a run's grid (the tank does not move)."""

    origin: tuple
    upper: tuple
    cell: tuple  # cell sides (m), each >= kernel support / REACH
    counts: tuple  # cells per axis, including REACH padding cells on each side
    periodic: tuple

    @property
    def dim(self):
        return len(self.origin)

    @property
    def n_cells(self):
        return math.prod(self.counts)

    def params(self):
        pad = lambda values, inert: [float(v) for v in values] + [inert] * (3 - self.dim)
        ox, oy, oz = pad(self.origin, 0.0)
        ux, uy, uz = pad(self.upper, 1.0)
        ix, iy, iz = pad([1.0 / c for c in self.cell], 1.0)
        nx, ny, nz = [int(n) for n in self.counts] + [1] * (3 - self.dim)
        lx, ly, lz = pad([u - o for o, u in zip(self.origin, self.upper)], 1.0)
        return GridParams(ox, oy, oz, ux, uy, uz, ix, iy, iz, nx, ny, nz, lx, ly, lz)

    def block_cells(self):
        """Cells in the block around a cell: neighbour candidates per cell occupancy."""
        return SIDE ** self.dim


def make_grid_spec(lower, upper, support, periodic=None):
    """Cells of side >= `support` / REACH covering [lower, upper], plus REACH padding cells
    per side. A periodic axis must span at least 2 REACH + 1 cells, so that the block
    around a cell never holds the same cell twice."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    dim = len(lower)
    periodic = tuple(bool(p) for p in (periodic or (False,) * dim))
    extent = upper - lower
    side = support / REACH
    counts = np.maximum(np.floor(extent / side).astype(np.int64), 1)
    cells = []
    for axis in range(dim):
        if periodic[axis]:
            if counts[axis] < SIDE:
                raise ValueError(f"a periodic length of {extent[axis]:g} m holds fewer than "
                                 f"{SIDE / REACH:g} kernel supports ({support:g} m): make the domain "
                                 "longer or h smaller")
            cells.append(float(extent[axis] / counts[axis]))
        else:
            cells.append(float(np.max(extent / counts)))
    n = [int(np.ceil(extent[a] / cells[a] - 1e-9)) + 2 * REACH for a in range(dim)]
    return GridSpec(origin=tuple(float(v) for v in lower), upper=tuple(float(v) for v in upper),
                    cell=tuple(cells), counts=tuple(n), periodic=periodic)


def block_schedule(spec):
    """Blocks of the grid's cells for the each-pair-once passes, and their colours.

    Along each axis the real cells are cut into blocks at least BLOCK_CELLS wide, coloured
    alternately 0, 1, 0, 1, ... (a periodic axis with an odd number of blocks gives its last
    block colour 2, so that two neighbours across the seam differ). A pass found from a
    particle of a block reaches particles at most REACH cells outside it, so the particles
    written from two blocks of one colour never overlap: the blocks of a colour can run on
    any threads at once, and each particle's sums add up in the same order for any number of
    threads.

    Returns (blocks, colour_start): `blocks` (n, 6) int64, rows [x0, x1, y0, y1, z0, z1) in
    the padded cell coordinates of the grid (z: [0, 1) in 2-D), sorted by colour; the blocks
    of colour c are rows colour_start[c] to colour_start[c + 1] - 1."""
    axes = []
    for a in range(3):
        if a >= spec.dim:
            axes.append(([0, 1], [0], 1))
            continue
        real = spec.counts[a] - 2 * REACH
        n = max(1, real // BLOCK_CELLS)
        edges = [REACH + k * real // n for k in range(n + 1)]
        colours = [k % 2 for k in range(n)]
        if spec.periodic[a] and n > 1 and n % 2 == 1:
            colours[-1] = 2
        axes.append((edges, colours, max(colours) + 1))
    (ex, cx, nx), (ey, cy, ny), (ez, cz, nz) = axes
    rows = []
    for kz in range(len(cz)):
        for ky in range(len(cy)):
            for kx in range(len(cx)):
                colour = (cz[kz] * ny + cy[ky]) * nx + cx[kx]
                rows.append((colour, ex[kx], ex[kx + 1], ey[ky], ey[ky + 1], ez[kz], ez[kz + 1]))
    rows.sort(key=lambda r: r[0])  # stable: within a colour, z, y, x order
    blocks = np.array([r[1:] for r in rows], dtype=np.int64).reshape(-1, 6)
    colours = np.array([r[0] for r in rows], dtype=np.int64)
    colour_start = np.searchsorted(colours, np.arange(nx * ny * nz + 1)).astype(np.int64)
    return blocks, colour_start


# ------------------------------------------------------------------ binning and reordering


@nb.vectorize(["float64(float64, float64)"], cache=True)
def wrap_into_period(x, length):
    """x moved into [0, L): x - L floor(x/L) alone can round to L (x = -1e-17) or to just
    below 0, both outside the grid's last cell."""
    y = x - length * np.floor(x / length)
    if y < 0.0:
        y += length
    if y >= length:
        y -= length
    return y


@term
def cell_index(xi, g, dim):
    """Linear cell index of position xi (x fastest), padding offset included, or
    OUT_OF_DOMAIN outside the grid (also for NaN, which fails every comparison)."""
    lower = take(g.ox, g.oy, g.oz, dim)
    upper = take(g.ux, g.uy, g.uz, dim)
    inv = take(g.ix, g.iy, g.iz, dim)
    counts = take(g.nx, g.ny, g.nz, dim)
    c = 0
    stride = 1
    for a in range(dim):
        if not (xi[a] >= lower[a] and xi[a] < upper[a]):
            return OUT_OF_DOMAIN
        c += (int((xi[a] - lower[a]) * inv[a]) + REACH) * stride
        stride *= counts[a]
    return c


def make_sorter(dim):
    """`counting_sort(x, kind, g, cell_of, cell_start, order, cell_sorted)`, compiled for `dim`."""

    @nb.njit(cache=True)
    def counting_sort(x, kind, g, cell_of, cell_start, order, cell_sorted):
        """Stable counting sort of the particles by cell.

        `cell_start` has n_cells + 2 entries: one bin per grid cell and, after them, a parking
        bin that no neighbour walk visits, for particles of kind REMOVED (they sort to the end).
        Fills `cell_start` (bin offsets), `order` (sorted position -> old row) and
        `cell_sorted` (bin of each sorted particle). Returns the first row outside the grid
        (or -1) and the largest number of particles in one grid cell."""
        n_cells = cell_start.shape[0] - 2
        for c in range(n_cells + 2):
            cell_start[c] = 0
        for i in range(x.shape[0]):
            if kind[i] == REMOVED:
                c = n_cells
            else:
                c = cell_index(load(x, i, dim), g, dim)
                if c < 0:
                    return i, 0
            cell_of[i] = c
            cell_start[c + 1] += 1
        most = 0
        for c in range(n_cells + 1):
            if c < n_cells:
                most = max(most, cell_start[c + 1])
            cell_start[c + 1] += cell_start[c]
        # cell_start[c] is the running insertion point of bin c; restored afterwards
        for i in range(x.shape[0]):
            c = cell_of[i]
            k = cell_start[c]
            order[k] = i
            cell_sorted[k] = c
            cell_start[c] = k + 1
        for c in range(n_cells + 1, 0, -1):
            cell_start[c] = cell_start[c - 1]
        cell_start[0] = 0
        return -1, most

    return disk_cached(counting_sort, f"grid.counting_sort:dim={dim}")


# ------------------------------------------------------------------ the neighbour walk


class NeighbourWalk(NamedTuple):
    ranges: int
    row_range: object
    walk: object
    forward_walk: object


def make_neighbour_walk(dim, periodic):
    """The neighbour walk for a dimension and a tuple of periodic axes (compile-time constants),
    a NeighbourWalk: `ranges`, the number of particle-row ranges of a block of cells, and the
    functions `row_range` and `walk`.

    row_range(ci, k, g, cell_start) gives the k-th range (see there); a pass that folds its
    pair terms straight into the walk iterates them itself.

    walk(xi, ci, x, cell_start, g, radius2, out) writes to `out` the rows j of every
    particle with 0 < |x_i - x_j|^2 < radius2 (minimum images along periodic axes), found in
    the block of cells around cell ci, and returns their count. `out` must hold the
    block's candidates (the largest cell occupancy times SIDE^dim): the listing has no
    branch, so every candidate is written before the count decides whether it stays."""
    periodic = tuple(bool(p) for p in periodic)
    px = periodic[0]
    py = periodic[1]
    pz = periodic[2] if dim == 3 else False
    n_segments = 2 if px else 1  # a row that wraps across a periodic x splits in two
    RANGES = SIDE ** (dim - 1) * n_segments

    @closure
    def row_span(cx, seg, nx):
        """Cells [a, b) along x of one row of the block around column cx (offsets in the row)."""
        if not px:
            if seg == 0:
                return cx - REACH, cx + REACH + 1
            return 0, 0
        first = REACH  # the first and last real cells of a row
        last = nx - REACH - 1
        if seg == 0:
            return max(cx - REACH, first), min(cx + REACH, last) + 1
        if cx - REACH < first:  # the row runs off the left: its rest is at the right end
            return last + 1 - (first - (cx - REACH)), last + 1
        if cx + REACH > last:  # ... off the right: its rest is at the left end
            return first, first + (cx + REACH - last)
        return 0, 0

    @closure
    def wrap_row(r, n, periodic_axis):
        """A cell coordinate of a row, wrapped across a periodic axis of n cells (padding included)."""
        if periodic_axis:
            real = n - 2 * REACH
            if r < REACH:
                return r + real
            if r >= n - REACH:
                return r - real
        return r

    @closure
    def row_range(ci, k, g, cell_start):
        """Particle rows [first, end) of the k-th cell row (0 <= k < RANGES) of the block of
        cells around cell ci: the x-rows of the 5 x 5 (or 5 x 5 x 5) block, a row that wraps
        across a periodic x in two pieces. Every neighbour of a particle in ci is in them."""
        nx = g.nx
        ny = g.ny
        row = k // n_segments
        cx = ci % nx
        rest = ci // nx
        ry = wrap_row(rest % ny + row % SIDE - REACH, ny, py)
        rz = rest // ny
        if dim == 3:
            rz = wrap_row(rz + row // SIDE - REACH, g.nz, pz)
        base = (rz * ny + ry) * nx
        a, b = row_span(cx, k % n_segments, nx)
        return cell_start[base + a], cell_start[base + b]

    @closure
    def within(xi, first, end, x, lengths, radius2, out, count):
        """List rows first to end - 1 after out[count - 1], keeping those within the radius."""
        for j in range(first, end):
            r2 = norm2(wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic))
            out[count] = j
            count += np.int64((r2 < radius2) & (r2 > 0.0))
        return count

    @closure
    def walk(xi, ci, x, cell_start, g, radius2, out):
        lengths = grid_lengths(g, dim)
        count = 0
        for k in range(RANGES):
            first, end = row_range(ci, k, g, cell_start)
            count = within(xi, first, end, x, lengths, radius2, out, count)
        return count

    # the block's rows in row_range's order (dy fastest, then dz): the x-row of the particle's
    # own cell is the middle one, and the rows after it are the block's upper half
    CENTRE = (SIDE ** (dim - 1) - 1) // 2

    @closure
    def forward_walk(i, xi, ci, x, cell_start, g, radius2, out):
        """Like `walk`, for the neighbours j that come after row i: the later rows of i's cell and
        the particles of the next REACH cells along x (wrapped across a periodic x), then every
        row of the block after the middle one. Each pair of neighbours is listed from exactly one
        of its two particles."""
        lengths = grid_lengths(g, dim)
        nx = g.nx
        cx = ci % nx
        base = ci - cx
        last = nx - REACH - 1  # the last real cell of a row
        end_cell = min(cx + REACH, last) if px else cx + REACH
        count = within(xi, i + 1, cell_start[base + end_cell + 1], x, lengths, radius2, out, 0)
        if px and cx + REACH > last:  # the rest of the row, at its left end
            count = within(xi, cell_start[base + REACH], cell_start[base + REACH + cx + REACH - last], x, lengths,
                           radius2, out, count)
        for k in range((CENTRE + 1) * n_segments, RANGES):
            first, end = row_range(ci, k, g, cell_start)
            count = within(xi, first, end, x, lengths, radius2, out, count)
        return count

    key = f"dim={dim},periodic={periodic}"
    for fn in (row_span, wrap_row, row_range, within, walk, forward_walk):
        specialise(fn, key)  # cached passes embed them: a name of their own per geometry
    return NeighbourWalk(RANGES, row_range, walk, forward_walk)


# ------------------------------------------------------------------ checks for the tests


def brute_force_pairs(x, radius, lengths=None):
    """All pairs (i < j) with 0 < r < `radius`, by direct comparison; `lengths` (one entry per
    axis, None where not periodic) applies minimum images. Coincident particles are no
    neighbours, as in the walk: every pair term divides by r."""
    d = x[:, None, :] - x[None, :, :]
    if lengths is not None:
        for axis, length in enumerate(lengths):
            if length:
                d[..., axis] -= length * np.rint(d[..., axis] / length)
    r2 = np.einsum("ijk,ijk->ij", d, d)
    i, j = np.nonzero(np.triu((r2 < radius * radius) & (r2 > 0.0), k=1))
    return set(zip(i.tolist(), j.tolist()))


def _sorted_for_grid(x, spec):
    """(sorted positions, order, cell of each sorted row, cell_start, the fullest cell) for tests."""
    n = x.shape[0]
    sort = make_sorter(spec.dim)
    cell_of = np.empty(n, np.int64)
    cell_start = np.empty(spec.n_cells + 2, np.int64)
    order = np.empty(n, np.int64)
    cell_sorted = np.empty(n, np.int64)
    bad, most = sort(np.ascontiguousarray(x, dtype=np.float64), np.zeros(n, np.int8), spec.params(), cell_of,
                     cell_start, order, cell_sorted)
    if bad >= 0:
        raise ValueError(f"particle {bad} lies outside the grid")
    return np.ascontiguousarray(x[order], dtype=np.float64), order, cell_sorted, cell_start, most


def grid_pairs(x, spec, radius):
    """Pairs with 0 < r < `radius` found through the grid and the neighbour walk, as original
    row indices (for tests)."""
    xs, order, cell_sorted, cell_start, most = _sorted_for_grid(x, spec)
    found = _pair_finder(spec.dim, spec.periodic)[0](xs, cell_sorted, cell_start, spec.params(), radius * radius,
                                                     max(1, most) * spec.block_cells())
    pairs = set()
    for i, j in found:
        a, b = int(order[i]), int(order[j])
        pairs.add((min(a, b), max(a, b)))
    return pairs


def forward_grid_pairs(x, spec, radius):
    """Every pair the forward walk lists, block by block of block_schedule, as a list of
    (colour, block, i, j) with original row indices i, j (for tests: each pair must come once,
    and the particles two blocks of one colour touch must differ)."""
    xs, order, cell_sorted, cell_start, most = _sorted_for_grid(x, spec)
    blocks, colour_start = block_schedule(spec)
    found = _pair_finder(spec.dim, spec.periodic)[1](xs, cell_sorted, cell_start, spec.params(), radius * radius,
                                                     max(1, most) * spec.block_cells(), blocks)
    colour_of = np.repeat(np.arange(len(colour_start) - 1), np.diff(colour_start))
    return [(int(colour_of[b]), b, int(order[i]), int(order[j])) for b, i, j in found]


@functools.lru_cache(maxsize=None)
def _pair_finder(dim, periodic):
    """Brute listings of every particle's neighbours (all, and forward by block), compiled once
    per kind of grid."""
    neighbours = make_neighbour_walk(dim, periodic)
    walk = neighbours.walk
    forward_walk = neighbours.forward_walk

    @nb.njit
    def all_neighbours(x, cell_sorted, cell_start, g, radius2, capacity):
        out = np.empty(capacity, np.int64)
        pairs = []
        for i in range(x.shape[0]):
            count = walk(load(x, i, dim), cell_sorted[i], x, cell_start, g, radius2, out)
            for k in range(count):
                pairs.append((i, out[k]))
        return pairs

    @nb.njit
    def forward_neighbours(x, cell_sorted, cell_start, g, radius2, capacity, blocks):
        out = np.empty(capacity, np.int64)
        pairs = []
        for b in range(blocks.shape[0]):
            for cz in range(blocks[b, 4], blocks[b, 5]):
                for cy in range(blocks[b, 2], blocks[b, 3]):
                    row = (cz * g.ny + cy) * g.nx
                    for i in range(cell_start[row + blocks[b, 0]], cell_start[row + blocks[b, 1]]):
                        count = forward_walk(i, load(x, i, dim), cell_sorted[i], x, cell_start, g, radius2, out)
                        for k in range(count):
                            pairs.append((b, i, out[k]))
        return pairs

    return all_neighbours, forward_neighbours
