"""Loop shells: how a pass visits particles and their neighbours on the CPU.

A pass is a set of small functions of one particle i and one neighbour j (composed by
sphnb.compose from the term records of sphnb.physics); a shell turns them into a compiled
loop. `gather_pass` is the CPU shell: a `prange` loop over the particles in which every
thread lists the neighbours of its particle into its own row of a scratch buffer (the
one neighbour walk, sphnb.grid) and folds the pair function over that list. Each
iteration writes only the rows of its own particle i and sums its neighbours in a fixed
order, so the results do not depend on the number of threads. Another shell (a GPU
kernel, one thread per particle) can take the same functions.

The functions a pass provides (`PassParts`), all compiled with `inline="always"`:
    select(i, S, prm)            -> bool: does particle i take part
    skip(i, S, prm, out)         what to write for a particle that does not
    begin(i, S, prm)             -> (mine, sums): the particle's own values, and zeroed sums
    pair(i, j, d, r2, S, prm, mine, sums) -> sums: add neighbour j (d = x_i - x_j, r2 = |d|^2)
    end(i, mine, sums, S, prm, out)  write the result for particle i
and optionally a second, shorter sweep over the neighbours for which
    near(j, r2, S, prm)          -> bool
holds, folded with `near_pair` (same signature as `pair`) after the first: the pairwise
surface-tension force acts over a quarter of the support, and its own list keeps its
polynomial off the other neighbours.

`pair_once_pass` is the other CPU shell, for passes whose pair terms are symmetric: it
visits every pair once, from the particle listed first (sphnb.grid's forward walk), and
adds the pair's share to both particles' sums. The blocks of cells of one colour
(sphnb.grid.block_schedule) run on the threads at once; their writes never meet, and each
particle's sums are added in an order fixed by the grid alone, so these results too are
the same for any number of threads. Such a pass provides (`OnceParts`)
    zero(i, S, prm, out)         clear the sums of row i in `out` (every row is cleared)
    begin(i, S, prm)             -> (mine, sums): fluid i's own values, and zeroed sums
    terms(i, j, d, r2, S, prm, mine, sums) -> (sums, share): fluid i's sums with neighbour j
                                 added, and j's share of the pair (used where j is fluid;
                                 d = x_i - x_j)
    add(out, i, sums)            add sums (as begin and terms give them) to the sums of row i
    finish(i, S, prm, out)       turn the sums of row i into the pass's result
A fluid particle keeps its own values and sums in registers over its listed neighbours;
a wall particle listed first hands each fluid neighbour that neighbour's share.

`S` is a named tuple of the arrays the pass reads and `out` a plain tuple of the arrays
it writes. Two numba pitfalls shape this: stores through a named tuple's attribute
inside `prange` are lost, and so are stores to an array bound by tuple unpacking
(`a, b = out`: numba's dead-code elimination does not see that `a` aliases an argument).
So arrays that are written are always bound one per statement (`a = out[0]`).
"""
from typing import NamedTuple

import numba as nb
import numpy as np

from .grid import grid_lengths, make_neighbour_walk
from .jit import FASTMATH
from .options import FLUID
from .vec import load, norm2, sub, wrap_separation

# particles per call of a pass's compiled block function
BLOCK = 32


def parallel_jit(cache=True):
    return nb.njit(parallel=True, cache=cache, fastmath=FASTMATH, error_model="numpy")


def block_jit(cache=True, runtime=False):
    """The compiler of a pass's block function: without numba's reference counting (the
    block allocates nothing, and the counting's calls on the arrays of S, left inside the
    neighbour loop, kept LLVM from part of its work: on the running splash at 1 thread the
    dummy-wall pass took 0.174 against 0.217 ms, the moments pass 2.96 against 3.04 to 3.08 and
    the momentum pass 5.84 to 5.90 against 6.00 to 6.12), unless its terms call into the runtime."""
    return nb.njit(cache=cache, fastmath=FASTMATH, error_model="numpy", _nrt=runtime)


class PassParts(NamedTuple):
    """The functions of one gather pass (see the module docstring)."""

    select: object
    skip: object
    begin: object
    pair: object
    end: object
    near: object = None
    near_pair: object = None
    wants: object = None


class OnceParts(NamedTuple):
    """The functions of one each-pair-once pass (see the module docstring)."""

    zero: object
    begin: object
    terms: object
    add: object
    finish: object


@nb.njit(inline="always", cache=True)
def _nothing_near(j, r2, S, prm):
    return False


@nb.njit(inline="always", cache=True)
def _unchanged(i, j, d, r2, S, prm, mine, sums):
    return sums


@nb.njit(inline="always", cache=True)
def _any_neighbour(j, S):
    return True


def gather_pass(dim, periodic, select, skip, begin, pair, end, near=None, near_pair=None, wants=None,
                cache=True, runtime=False):
    """The CPU shell: (run, block) for one pass (see the module docstring).

    run(S, prm, grid, out, nbr) is the parallel loop over every particle, in blocks of BLOCK
    rows; `nbr` is the (threads, LISTS, capacity) scratch buffer, capacity at least the
    neighbour candidates of any particle (sphnb.grid.make_neighbour_walk).
    block(i0, i1, S, prm, grid, out, lists) does the rows i0 to i1 - 1, a compiled function of
    its own: numba's parallel analysis never sees the tuple arithmetic of the terms (it
    fails on it), and one call per block instead of one per particle saved 4 % of the
    splash's pair loop.

    By default the neighbours are listed first, without a branch, and the pair terms run
    over the list (and the short list of `near`): that keeps the unpredictable distance
    test away from the expensive terms, for passes whose particles have many neighbours.
    With `wants(j, S)` given, the cells are walked directly and the pair terms run on the
    neighbours it wants, behind the distance test: for the dummy walls, which have few
    fluid neighbours among many candidates, that measured 2.7 times faster."""
    periodic = tuple(bool(p) for p in periodic)
    neighbours = make_neighbour_walk(dim, periodic)
    walk = neighbours.walk
    row_range = neighbours.row_range
    RANGES = neighbours.ranges
    direct = wants is not None
    if wants is None:
        wants = _any_neighbour
    second_sweep = near is not None
    if near is None:
        near, near_pair = _nothing_near, _unchanged

    # The particle's work is written into the loop of `block` itself: as a function of its own,
    # inlined or not, it ran the wall pass 6 times slower (2.2 against 0.33 ms).
    jit = block_jit(cache, runtime)

    if direct:
        @jit
        def block(i0, i1, S, prm, grid, out, lists):
            """The wanted neighbours, behind the distance test, as the cells are walked."""
            x = S.x
            lengths = grid_lengths(grid, dim)
            for i in range(i0, i1):
                if select(i, S, prm):
                    xi = load(x, i, dim)
                    mine, sums = begin(i, S, prm)
                    for k in range(RANGES):
                        first, last = row_range(S.cell[i], k, grid, S.cell_start)
                        for j in range(first, last):
                            if wants(j, S):
                                d = wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic)
                                r2 = norm2(d)
                                if r2 < prm.support2 and r2 > 0.0:
                                    sums = pair(i, j, d, r2, S, prm, mine, sums)
                    end(i, mine, sums, S, prm, out)
                else:
                    skip(i, S, prm, out)
    else:
        @jit
        def block(i0, i1, S, prm, grid, out, lists):
            """The neighbours listed without a branch, then the pair terms over the list."""
            x = S.x
            lengths = grid_lengths(grid, dim)
            lst = lists[0]
            short = lists[1]
            for i in range(i0, i1):
                if select(i, S, prm):
                    xi = load(x, i, dim)
                    mine, sums = begin(i, S, prm)
                    count = walk(xi, S.cell[i], x, S.cell_start, grid, prm.support2, lst)
                    for k in range(count):
                        j = lst[k]
                        d = wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic)
                        sums = pair(i, j, d, norm2(d), S, prm, mine, sums)
                    if second_sweep:
                        n_short = 0
                        for k in range(count):  # the short list, without a branch
                            j = lst[k]
                            d = wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic)
                            short[n_short] = j
                            n_short += np.int64(near(j, norm2(d), S, prm))
                        for k in range(n_short):
                            j = short[k]
                            d = wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic)
                            sums = near_pair(i, j, d, norm2(d), S, prm, mine, sums)
                    end(i, mine, sums, S, prm, out)
                else:
                    skip(i, S, prm, out)

    @parallel_jit(cache)
    def run(S, prm, grid, out, nbr):
        n = S.x.shape[0]
        for b in nb.prange((n + BLOCK - 1) // BLOCK):
            i0 = np.int64(b) * BLOCK  # prange indices are unsigned: keep integer arithmetic signed
            block(i0, min(n, i0 + BLOCK), S, prm, grid, out, nbr[nb.get_thread_id()])

    return run, block


def pair_once_pass(dim, periodic, zero, begin, terms, add, finish, cache=True, runtime=False):
    """The each-pair-once CPU shell: (run, block) for one pass (see the module docstring).

    run(S, prm, grid, out, nbr, sched) clears every row's sums, then visits the blocks of
    `sched` = (blocks, colour_start, owner) colour by colour (sphnb.grid.block_schedule;
    `owner` is an int64 scratch array of one entry per block), and finishes every row.
    Within a colour each of the nbr.shape[0] workers takes a run of consecutive blocks
    holding about its share of the particles, counted afresh at every call. Which thread
    runs a block does not change what it computes.
    block(b, S, prm, grid, out, lst, blocks) visits the pairs found from the particles of block b."""
    periodic = tuple(bool(p) for p in periodic)
    forward_walk = make_neighbour_walk(dim, periodic).forward_walk
    jit = block_jit(cache, runtime)

    @jit
    def block(b, S, prm, grid, out, lst, blocks):
        x = S.x
        kind = S.kind
        cell_start = S.cell_start
        lengths = grid_lengths(grid, dim)
        for cz in range(blocks[b, 4], blocks[b, 5]):
            for cy in range(blocks[b, 2], blocks[b, 3]):
                row = (cz * grid.ny + cy) * grid.nx
                for i in range(cell_start[row + blocks[b, 0]], cell_start[row + blocks[b, 1]]):
                    xi = load(x, i, dim)
                    count = forward_walk(i, xi, S.cell[i], x, cell_start, grid, prm.support2, lst)
                    if kind[i] == FLUID:
                        mine, sums = begin(i, S, prm)
                        for k in range(count):
                            j = lst[k]
                            d = wrap_separation(sub(xi, load(x, j, dim)), lengths, periodic)
                            sums, share = terms(i, j, d, norm2(d), S, prm, mine, sums)
                            if kind[j] == FLUID:
                                add(out, j, share)
                        add(out, i, sums)
                    else:  # a wall particle: its fluid neighbours' shares, seen from them
                        for k in range(count):
                            j = lst[k]
                            if kind[j] == FLUID:
                                d = wrap_separation(sub(load(x, j, dim), xi), lengths, periodic)
                                mine, sums = begin(j, S, prm)
                                sums, share = terms(j, i, d, norm2(d), S, prm, mine, sums)
                                add(out, j, sums)

    @jit
    def particles_in(b, grid, cell_start, blocks):
        n = 0
        for cz in range(blocks[b, 4], blocks[b, 5]):
            for cy in range(blocks[b, 2], blocks[b, 3]):
                row = (cz * grid.ny + cy) * grid.nx
                n += cell_start[row + blocks[b, 1]] - cell_start[row + blocks[b, 0]]
        return n

    @jit
    def share_out(b0, b1, grid, cell_start, blocks, owner, workers):
        """owner[b] = the worker of block b: runs of consecutive blocks, about equal in particles
        (owner first holds the particles before each block)."""
        total = 0
        for b in range(b0, b1):
            owner[b] = total
            total += particles_in(b, grid, cell_start, blocks)
        for b in range(b0, b1):
            owner[b] = min(workers - 1, (owner[b] * workers) // max(total, 1))

    @parallel_jit(cache)
    def run(S, prm, grid, out, nbr, sched):
        blocks = sched[0]
        colour_start = sched[1]
        owner = sched[2]
        n = S.x.shape[0]
        for i in nb.prange(n):
            zero(i, S, prm, out)
        workers = nbr.shape[0]  # one list per thread (numba's get_num_threads would keep this off the disk cache)
        for c in range(colour_start.shape[0] - 1):
            b0 = colour_start[c]
            b1 = colour_start[c + 1]
            share_out(b0, b1, grid, S.cell_start, blocks, owner, workers)
            for t in nb.prange(workers):
                lst = nbr[nb.get_thread_id(), 0]
                for b in range(b0, b1):
                    if owner[b] == t:
                        block(b, S, prm, grid, out, lst, blocks)
        for i in nb.prange(n):
            finish(i, S, prm, out)

    return run, block
