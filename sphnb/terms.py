"""Term records: every physical term of a pair pass written once.

A pair pass sums, for each particle i of a set (the fluid, the dummy walls), contributions
from its neighbours j, then turns the sums into results (docs/method.md). A `Term` is one
such contribution as a record:

    couples     the kinds of neighbour j it acts with (fluid, dummy walls, repulsive walls)
    own, needs  the quantities of particle i and of the pair that `pair` and `start` read
                (sphnb.quantities)
    mirror_own  the further quantities of i that `mirror` reads
    finish_own  the quantities of i that `finish` reads: in the gather form those that no
                pair part reads are loaded after the sweep over the neighbours, not held
                through it
    sums        the channels its pair part adds to
    pair        (q, own, prm, sums) -> sums: i's sums with neighbour j added
    mirror      (q, own, prm, share) -> share: the same pair's contribution to j, for the
                each-pair-once form (None: the term runs in gather passes only, or couples
                walls only, which take no share)
    start       (own, prm) -> the initial value of its sums (default zero; Shepard's own
                particle)
    reads, writes, finish
                (own, prm, read) -> written: the per-particle step after the sums
    along_gradient
                `pair` and `mirror` return the scalar factor F of F grad_i W_ij instead of
                adding to the sums themselves: the terms of a channel in this form share one
                multiply by the kernel gradient, in list order
    within      (r2, prm) -> bool: the term acts only this close (the pairwise surface
                tension's range); gather passes give it a second, shorter sweep
    acoustic    the term changes on the acoustic time scale (the pressure force, artificial
                viscosity, stiff repulsive walls): dual-criteria stepping evaluates it at every
                sub-step, and holds the others over the advective step (docs/method.md,
                "Dual-criteria stepping")

`sums` and the values `pair`, `mirror`, `start` and `finish` take and return are a single
value for one channel and a tuple for several, in the order listed. Inside `pair`, `q` is
the pair (d = x_i - x_j, grad = grad_i W_ij) and `own` particle i; inside `mirror` the
share is j's, from the same `q` and `own`, so grad_j W_ji = -q.grad.

A `PassSpec` lists a pass's channels, outputs and terms; sphnb.scheme builds them from the
compile-time features, and sphnb.compose turns one spec into the gather and the
each-pair-once loop forms. Nothing here is compiled but `is_fluid`, the fluid set's selector.
"""
from typing import NamedTuple

from .jit import inline
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL

# channel shapes: a number, a dim-vector, a flat dim x dim matrix, a 0/1 flag that
# combines by max (in the each-pair-once form)
SCALAR, VECTOR, MATRIX, FLAG = "scalar", "vector", "matrix", "flag"

# the kinds a term couples with
FLUID_ONLY = (FLUID,)
FLUID_AND_WALLS = (FLUID, DUMMY_WALL)  # the particles that carry volume and pressure
REPULSIVE_ONLY = (REPULSIVE_WALL,)

# what a pass does to the rows of particles it does not select
LEAVE = "leave"  # nothing
FINISH_ZERO = "finish zero"  # the finish of zero sums (a wall row gets B = I, g = 0, ...)


class Channel(NamedTuple):
    """A named sum or result of a pass."""

    name: str
    shape: str = SCALAR


class Output(NamedTuple):
    """Where a channel's final value goes: out[array] (an (N,) array when column is None,
    else columns from `column` on), stored or added."""

    channel: str
    array: int
    column: int = None
    add: bool = False


class Term(NamedTuple):
    """One physical term of a pass (see the module docstring)."""

    name: str
    couples: tuple = FLUID_AND_WALLS
    own: frozenset = frozenset()
    needs: frozenset = frozenset()
    mirror_own: frozenset = frozenset()
    finish_own: frozenset = frozenset()
    sums: tuple = ()
    pair: object = None
    mirror: object = None
    start: object = None
    reads: tuple = ()
    writes: tuple = ()
    finish: object = None
    along_gradient: bool = False
    within: object = None
    acoustic: bool = False


class PassSpec(NamedTuple):
    """A pass: the particles it visits, its channels, where results go, and its terms in the
    order their contributions are added.

    `select(i, S, prm)` picks the particles (compiled); `present` the kinds a neighbour can
    have in this scene; `rest` what unselected rows get (LEAVE, FINISH_ZERO or a compiled
    `(i, S, prm, out)`; the each-pair-once form clears the outputs it sums in for every row
    first, so there LEAVE leaves zeros); `accepts(kind, colour_grad_j, prm)`, if given, the neighbours the pass takes,
    tested on j's kind and colour gradient before the other pair quantities are loaded;
    `direct` walks the cells without listing the
    neighbours first (for a set with few wanted neighbours among many candidates: the dummy
    walls); `runtime` says that its terms call into numba's runtime (np.interp over a table),
    so that its loop keeps numba's reference counting, which the other passes' loops compile
    without (sphnb.loops)."""

    name: str
    select: object
    channels: tuple
    outputs: tuple
    terms: tuple
    present: tuple = (FLUID, DUMMY_WALL)
    rest: object = LEAVE
    accepts: object = None
    direct: bool = False
    runtime: bool = False


@inline
def is_fluid(i, S, prm):
    """The `select` of a pass over the fluid particles."""
    return S.kind[i] == FLUID


def needs_of(terms, mirror=False):
    """(particle quantities, pair quantities) the terms' pair parts (and with `mirror` their
    mirrored shares) read."""
    own, pair = set(), set()
    for t in terms:
        own |= set(t.own) | (set(t.mirror_own) if mirror else set())
        pair |= set(t.needs)
    return frozenset(own), frozenset(pair)


def finish_needs_of(terms):
    """The particle quantities the terms' finishes read."""
    return frozenset().union(*(t.finish_own for t in terms))
