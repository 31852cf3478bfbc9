"""From a pass's list of term records to the functions a loop shell runs.

`gather_parts(spec, ...)` gives the `PassParts` of the gather shell (every particle sums
its neighbours) and `once_parts(spec, ...)` the `OnceParts` of the each-pair-once shell
(every pair once, its share added to both): both are composed from the same `PassSpec`
(sphnb.terms), so a term written once runs in either form.

How a pass is put together, per particle i:
    own  = the particle quantities its terms read (sphnb.quantities)
    sums = each channel's initial value (zero, or a term's `start`)
    for each neighbour j:  q = the pair quantities; each term in list order adds its
                           contribution to its channels, behind a test of j's kind where
                           it couples fewer kinds than can occur; terms in the
                           along-gradient form add to one factor per channel, multiplied
                           by grad_i W_ij after the last of them
    then each term's finish in list order, and the outputs are stored
A repulsive-wall neighbour meets only the terms that couple it. Terms with a `within`
range run in a second, shorter sweep of the gather form (the shell's `near`), and
behind the range test in the each-pair-once form.

In the each-pair-once form each channel that collects pair sums keeps them in a row of
memory, its home: the output it ends in, or a column of a scratch array the caller passes
after the outputs (`OnceForm.scratch_columns`), so that the shares of a particle's other
pairs can be added to it.

The tuples of sums and factors are rebuilt with static slices (`sums[:K] + (v,) + sums[K1:]`
with K a closure constant), which compile to register moves; every function here is
inlined into the shell's loop.
"""
from typing import NamedTuple

from .jit import inline
from .loops import OnceParts, PassParts
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL
from .physics.correction import zero_matrix
from .quantities import pair_builder, particle_builder, resolve, zero_particle_maker
from .state import moment_columns
from .physics.correction import load_matrix
from .terms import FINISH_ZERO, FLAG, LEAVE, MATRIX, SCALAR, VECTOR, Output, finish_needs_of, needs_of
from .vec import axpy, zeros


class OnceForm(NamedTuple):
    parts: OnceParts
    scratch_columns: int  # columns of the scratch array after the outputs (0: none)


# ------------------------------------------------------------------ tuples of channels


def _zero_maker(shape, dim):
    DIM = dim
    if shape in (SCALAR, FLAG):
        @inline
        def zero():
            return 0.0
    elif shape == VECTOR:
        @inline
        def zero():
            return zeros(DIM)
    else:
        @inline
        def zero():
            return zero_matrix(DIM)
    return zero


def _tuple_maker(makers):
    """() -> (makers[0](), makers[1](), ...)."""
    if not makers:
        @inline
        def empty():
            return ()
        return empty
    head, rest = makers[0], _tuple_maker(makers[1:])

    @inline
    def make():
        return (head(),) + rest()
    return make


def _getter(idx):
    """sums -> sums[idx[0]] for one index, else the tuple of sums[k] for k in idx."""
    if len(idx) == 1:
        K = idx[0]

        @inline
        def get(sums):
            return sums[K]
        return get
    K, rest = idx[0], _getter(idx[1:])
    if len(idx) == 2:
        @inline
        def get_pair(sums):
            return (sums[K], rest(sums))
        return get_pair

    @inline
    def get_many(sums):
        return (sums[K],) + rest(sums)
    return get_many


def _setter(k):
    K, K1 = k, k + 1

    @inline
    def put(sums, value):
        return sums[:K] + (value,) + sums[K1:]
    return put


def _putter(idx):
    """(sums, values) -> sums with sums[idx[n]] = values[n] (values a single value for one index)."""
    first = _setter(idx[0])
    if len(idx) == 1:
        return first
    rest = _putter(idx[1:])
    if len(idx) == 2:
        @inline
        def put_pair(sums, values):
            return rest(first(sums, values[0]), values[1])
        return put_pair

    @inline
    def put_many(sums, values):
        return rest(first(sums, values[0]), values[1:])
    return put_many


def _chain(steps):
    """Compose steps (q, own, prm, state) -> state in order."""
    if not steps:
        @inline
        def same(q, own, prm, state):
            return state
        return same
    head, rest = steps[0], _chain(steps[1:])

    @inline
    def step(q, own, prm, state):
        return rest(q, own, prm, head(q, own, prm, state))
    return step


def _kind_test(couples):
    """(kind) -> bool for the kinds a term couples, or None for a term of fluid and dummy walls
    (repulsive walls are handled apart)."""
    if FLUID in couples and DUMMY_WALL in couples:
        return None
    if tuple(couples) == (FLUID,):
        @inline
        def is_fluid(kind):
            return kind == FLUID
        return is_fluid
    if tuple(couples) == (DUMMY_WALL,):
        @inline
        def is_dummy(kind):
            return kind == DUMMY_WALL
        return is_dummy
    raise ValueError(f"no kind test for {couples}")


# ------------------------------------------------------------------ a pass


class _Layout:
    """Channel indices, the along-gradient factors and the quantity builders of one pass."""

    def __init__(self, spec, dim, features, once=False):
        self.spec, self.dim = spec, dim
        self.index = {c.name: k for k, c in enumerate(spec.channels)}
        self.shape = {c.name: c.shape for c in spec.channels}
        for t in spec.terms:
            for name in t.sums + t.reads + t.writes:
                if name not in self.index:
                    raise ValueError(f"{spec.name}: term {t.name!r} uses channel {name!r}, which the pass lacks")
        # one factor per channel with terms in the along-gradient form, flushed after the last
        along = [t.sums[0] for t in spec.terms if t.along_gradient]
        self.factor = {name: n for n, name in enumerate(dict.fromkeys(along))}
        self.last_along = {name: max(k for k, t in enumerate(spec.terms) if t.along_gradient and t.sums[0] == name)
                           for name in self.factor}
        columns = moment_columns(dim, features.velocity_gradient)
        main = [t for t in spec.terms if t.couples != (REPULSIVE_WALL,)]
        walls = [t for t in spec.terms if t.couples == (REPULSIVE_WALL,)]
        # particle i's quantities: what the pair parts read, before the sweep; in the gather
        # form what only the finishes read after it (not held in registers through the sweep)
        own = needs_of(spec.terms, mirror=once)[0] | (finish_needs_of(spec.terms) if once else frozenset())
        own_fields, pair_fields = resolve(own, needs_of(main)[1])
        all_fields = own_fields | resolve(finish_needs_of(spec.terms), ())[0]
        zero_particle = zero_particle_maker(dim)
        begin = particle_builder(dim, own_fields, features, columns)
        complete = particle_builder(dim, all_fields, features, columns, given=own_fields)
        every = particle_builder(dim, all_fields, features, columns)

        @inline
        def make_own(i, S, prm):
            return begin(i, S, prm, zero_particle())

        @inline
        def make_end(i, S, prm, own):
            return complete(i, S, prm, own)

        @inline
        def make_all(i, S, prm):
            return every(i, S, prm, zero_particle())

        self.make_own, self.make_end, self.make_all = make_own, make_end, make_all
        self.make_pair = pair_builder(dim, pair_fields, features, columns, pressure_last=once, accepts=spec.accepts)
        self.make_wall_pair = pair_builder(dim, resolve((), needs_of(walls)[1])[1], features, columns)
        self.repulsive = REPULSIVE_WALL in spec.present
        self.zeros = _tuple_maker([_zero_maker(c.shape, dim) for c in spec.channels])
        self.no_factors = _tuple_maker([_zero_maker(SCALAR, dim) for _ in self.factor])

    def steps(self, terms, mirror):
        """The fold of `terms` over the state (sums, factors) or, with `mirror`, over
        (sums, share, factors, share factors)."""
        out = []
        for k, t in enumerate(terms):
            if t.pair is None:
                continue
            if mirror and t.mirror is None and FLUID in t.couples:
                raise ValueError(f"{self.spec.name}: term {t.name!r} has no mirrored share for the each-pair-once form")
            step = self._term_step(t, mirror)
            test = _kind_test(t.couples) if t.couples != (REPULSIVE_WALL,) else None
            if test is not None:
                step = _guarded(step, test)
            if t.within is not None and mirror:
                step = _in_range(step, t.within)
            out.append(step)
            if t.along_gradient and self.spec.terms.index(t) == self.last_along[t.sums[0]]:
                out.append(self._flush(t.sums[0], mirror))
        return _chain(out)

    def _term_step(self, t, mirror):
        pair, share_fn = t.pair, t.mirror
        if t.along_gradient:
            F = self.factor[t.sums[0]]
            put_f = _setter(F)
            if not mirror:
                @inline
                def along(q, own, prm, state):
                    sums, f = state
                    return sums, put_f(f, f[F] + pair(q, own, prm))
                return along

            @inline
            def along_once(q, own, prm, state):
                sums, share, f, fs = state
                return sums, share, put_f(f, f[F] + pair(q, own, prm)), put_f(fs, fs[F] + share_fn(q, own, prm))
            return along_once
        idx = tuple(self.index[c] for c in t.sums)
        get, put = _getter(idx), _putter(idx)
        if not mirror:
            @inline
            def add(q, own, prm, state):
                sums, f = state
                return put(sums, pair(q, own, prm, get(sums))), f
            return add
        if share_fn is None:  # a wall-only term: walls take no share
            @inline
            def add_own(q, own, prm, state):
                sums, share, f, fs = state
                return put(sums, pair(q, own, prm, get(sums))), share, f, fs
            return add_own

        @inline
        def add_both(q, own, prm, state):
            sums, share, f, fs = state
            return put(sums, pair(q, own, prm, get(sums))), put(share, share_fn(q, own, prm, get(share))), f, fs
        return add_both

    def _flush(self, channel, mirror):
        K, F = self.index[channel], self.factor[channel]
        put = _setter(K)
        if not mirror:
            @inline
            def flush(q, own, prm, state):
                sums, f = state
                return put(sums, axpy(sums[K], f[F], q.grad)), f
            return flush

        @inline
        def flush_once(q, own, prm, state):
            sums, share, f, fs = state
            return put(sums, axpy(sums[K], f[F], q.grad)), put(share, axpy(share[K], fs[F], q.grad)), f, fs
        return flush_once

    def initial(self):
        """(own, prm) -> the sums at the start: zeros, and each term's `start`."""
        zeros_ = self.zeros
        steps = []
        for t in self.spec.terms:
            if t.start is not None:
                put, start = _putter(tuple(self.index[c] for c in t.sums)), t.start

                @inline
                def from_start(own, prm, sums, put=put, start=start):
                    return put(sums, start(own, prm))
                steps.append(from_start)
        return _initial_chain(zeros_, steps)

    def finishes(self):
        """(own, prm, sums) -> sums after every term's finish, in list order."""
        steps = []
        for t in self.spec.terms:
            if t.finish is None:
                continue
            get = _getter(tuple(self.index[c] for c in t.reads))
            put = _putter(tuple(self.index[c] for c in t.writes))
            fn = t.finish

            @inline
            def finish(own, prm, sums, get=get, put=put, fn=fn):
                return put(sums, fn(own, prm, get(sums)))
            steps.append(finish)
        return _acc_chain(steps)

    def store(self):
        """(i, sums, out) storing the outputs of the spec."""
        steps = [_store_one(self.index[o.channel], self.shape[o.channel], o, self.dim) for o in self.spec.outputs]
        return _out_chain(steps)


def _guarded(step, test):
    @inline
    def guarded(q, own, prm, state):
        if test(q.kind):
            return step(q, own, prm, state)
        return state
    return guarded


def _in_range(step, within):
    @inline
    def in_range(q, own, prm, state):
        if within(q.r2, prm):
            return step(q, own, prm, state)
        return state
    return in_range


def _initial_chain(zeros_, steps):
    if not steps:
        @inline
        def initial(own, prm):
            return zeros_()
        return initial
    head, rest = steps[0], _initial_chain(zeros_, steps[1:])

    @inline
    def initial_step(own, prm):
        return head(own, prm, rest(own, prm))
    return initial_step


def _acc_chain(steps):
    if not steps:
        @inline
        def same(own, prm, sums):
            return sums
        return same
    head, rest = steps[0], _acc_chain(steps[1:])

    @inline
    def step(own, prm, sums):
        return rest(own, prm, head(own, prm, sums))
    return step


def _out_chain(steps):
    if not steps:
        @inline
        def nothing(i, sums, out):
            pass
        return nothing
    head, rest = steps[0], _out_chain(steps[1:])

    @inline
    def step(i, sums, out):
        head(i, sums, out)
        rest(i, sums, out)
    return step


def _width(shape, dim):
    return dim if shape == VECTOR else dim * dim if shape == MATRIX else 1


def _store_one(k, shape, output, dim):
    """Store (or add) sums[k] into out[output.array] (one array per statement: numba loses stores
    to arrays unpacked from a tuple)."""
    K, A, W, ADD = k, output.array, _width(shape, dim), output.add
    if output.column is None and W == 1:
        @inline
        def store_scalar(i, sums, out):
            a = out[A]
            if ADD:
                a[i] += sums[K]
            else:
                a[i] = sums[K]
        return store_scalar
    C = 0 if output.column is None else output.column
    if W == 1:
        @inline
        def store_column(i, sums, out):
            a = out[A]
            if ADD:
                a[i, C] += sums[K]
            else:
                a[i, C] = sums[K]
        return store_column

    @inline
    def store_row(i, sums, out):
        a = out[A]
        v = sums[K]
        for n in range(W):
            if ADD:
                a[i, C + n] += v[n]
            else:
                a[i, C + n] = v[n]
    return store_row


# ------------------------------------------------------------------ the gather form


@inline
def _leave(i, S, prm, out):
    pass


@inline
def _nothing_near(j, r2, S, prm):
    return False


def gather_parts(spec, dim, features):
    """The PassParts of `spec` for the gather shell (sphnb.loops.gather_pass)."""
    L = _Layout(spec, dim, features)
    sweep = [t for t in spec.terms if t.within is None and t.couples != (REPULSIVE_WALL,)]
    walls = [t for t in spec.terms if t.couples == (REPULSIVE_WALL,)]
    near_terms = [t for t in spec.terms if t.within is not None]
    if len({t.within for t in near_terms}) > 1:
        raise ValueError(f"{spec.name}: terms with different ranges")
    fold, wall_fold = L.steps(sweep, False), L.steps(walls, False)
    make_own, make_end, make_pair, make_wall_pair = L.make_own, L.make_end, L.make_pair, L.make_wall_pair
    initial, finishes, store, no_factors = L.initial(), L.finishes(), L.store(), L.no_factors
    REPULSIVE = L.repulsive

    @inline
    def begin(i, S, prm):
        own = make_own(i, S, prm)
        return own, initial(own, prm)

    @inline
    def pair(i, j, d, r2, S, prm, own, sums):
        k = S.kind[j]
        if REPULSIVE and k == REPULSIVE_WALL:
            return wall_fold(make_wall_pair(own, j, d, r2, k, S, prm)[1], own, prm, (sums, no_factors()))[0]
        taken, q = make_pair(own, j, d, r2, k, S, prm)
        if not taken:
            return sums
        return fold(q, own, prm, (sums, no_factors()))[0]

    @inline
    def end(i, own, sums, S, prm, out):
        store(i, finishes(make_end(i, S, prm, own), prm, sums), out)

    near, near_pair = _near_sweep(L, near_terms, dim, features) if near_terms else (None, None)
    wants = _wanted(spec) if spec.direct else None
    return PassParts(spec.select, _rest(spec, L), begin, pair, end, near, near_pair, wants)


def _near_sweep(L, near_terms, dim, features):
    """(near, near_pair) of the gather shell: the fluid neighbours within the terms' range, and
    those terms over them."""
    within, no_factors = near_terms[0].within, L.no_factors
    near_fold = L.steps(near_terms, False)
    make_near_pair = pair_builder(dim, resolve((), needs_of(near_terms)[1])[1], features,
                                  moment_columns(dim, features.velocity_gradient))

    @inline
    def near(j, r2, S, prm):
        return within(r2, prm) & (S.kind[j] == FLUID)

    @inline
    def near_pair(i, j, d, r2, S, prm, own, sums):
        return near_fold(make_near_pair(own, j, d, r2, FLUID, S, prm)[1], own, prm, (sums, no_factors()))[0]

    return near, near_pair


def _wanted(spec):
    """wants(j, S) of the direct walk: the fluid neighbours (the only ones its terms couple)."""
    if set().union(*(t.couples for t in spec.terms)) != {FLUID}:
        raise ValueError(f"{spec.name}: the direct walk takes fluid neighbours only")

    @inline
    def wants(j, S):
        return S.kind[j] == FLUID

    return wants


def _rest(spec, L):
    """What the pass writes for a particle it does not select."""
    if spec.rest == LEAVE:
        return _leave
    if spec.rest != FINISH_ZERO:
        return spec.rest
    make_all, zeros_, finishes, store = L.make_all, L.zeros, L.finishes(), L.store()

    @inline
    def rest(i, S, prm, out):
        store(i, finishes(make_all(i, S, prm), prm, zeros_()), out)
    return rest


# ------------------------------------------------------------------ the each-pair-once form


def once_parts(spec, dim, features, outputs):
    """The OnceParts of `spec` for the each-pair-once shell (sphnb.loops.pair_once_pass).
    `outputs` is the number of output arrays the caller passes before the scratch array."""
    L = _Layout(spec, dim, features, once=True)
    if any(t.within is not None for t in spec.terms) and not all(t.pair is not None for t in spec.terms if t.within):
        raise ValueError(f"{spec.name}: a ranged term without a pair part")
    summed = [c for c in spec.channels if any(c.name in t.sums for t in spec.terms if t.pair is not None)]
    homes, scratch = {}, 0
    stored = {o.channel: o for o in spec.outputs if not o.add}
    for c in summed:
        if c.name in stored:
            homes[c.name] = stored[c.name]
        else:
            homes[c.name] = Output(c.name, outputs, scratch)
            scratch += _width(c.shape, dim)
    walls = [t for t in spec.terms if t.couples == (REPULSIVE_WALL,)]
    main = [t for t in spec.terms if t.couples != (REPULSIVE_WALL,)]
    fold, wall_fold = L.steps(main, True), L.steps(walls, True)
    make_own, make_pair, make_wall_pair = L.make_own, L.make_pair, L.make_wall_pair
    zeros_, initial, finishes, store, no_factors = L.zeros, L.initial(), L.finishes(), L.store(), L.no_factors
    # every pair's neighbour is tested for a repulsive wall, whatever the scene's walls: one
    # code layout of the pass for every wall model (its results were validated with it)
    REPULSIVE = True
    select, rest = spec.select, _rest(spec, L)
    FINISH_REST = spec.rest == FINISH_ZERO
    home_store = _out_chain([_store_one(L.index[n], L.shape[n], o, dim) for n, o in homes.items()])
    home_add = _out_chain([_add_one(L.index[n], L.shape[n], o, dim) for n, o in homes.items()])
    home_load = _acc_load_chain([_load_one(L.index[n], L.shape[n], o, dim) for n, o in homes.items()])

    @inline
    def zero(i, S, prm, out):
        home_store(i, initial(make_own(i, S, prm), prm), out)

    @inline
    def begin(i, S, prm):
        return make_own(i, S, prm), zeros_()

    @inline
    def terms(i, j, d, r2, S, prm, own, sums):
        k = S.kind[j]
        if REPULSIVE and k == REPULSIVE_WALL:
            q = make_wall_pair(own, j, d, r2, k, S, prm)[1]
            state = wall_fold(q, own, prm, (sums, zeros_(), no_factors(), no_factors()))
            return state[0], state[1]
        taken, q = make_pair(own, j, d, r2, k, S, prm)
        if not taken:
            return sums, zeros_()
        state = fold(q, own, prm, (sums, zeros_(), no_factors(), no_factors()))
        return state[0], state[1]

    @inline
    def add(out, i, sums):
        home_add(i, sums, out)

    @inline
    def finish(i, S, prm, out):
        if select(i, S, prm) or FINISH_REST:
            own = make_own(i, S, prm)
            store(i, finishes(own, prm, home_load(i, out, zeros_())), out)
        else:
            rest(i, S, prm, out)

    return OnceForm(OnceParts(zero, begin, terms, add, finish), scratch)


def _add_one(k, shape, home, dim):
    K, A, W, FLAGGED = k, home.array, _width(shape, dim), shape == FLAG
    C = 0 if home.column is None else home.column
    if home.column is None and W == 1:
        @inline
        def add_scalar(i, sums, out):
            a = out[A]
            a[i] += sums[K]
        return add_scalar
    if W == 1:
        @inline
        def add_column(i, sums, out):
            a = out[A]
            if FLAGGED:
                a[i, C] = max(a[i, C], sums[K])
            else:
                a[i, C] += sums[K]
        return add_column

    @inline
    def add_row(i, sums, out):
        a = out[A]
        v = sums[K]
        for n in range(W):
            a[i, C + n] += v[n]
    return add_row


def _load_one(k, shape, home, dim):
    """(i, out, sums) -> sums with channel k read from its home."""
    A, W, DIM = home.array, _width(shape, dim), dim
    C = 0 if home.column is None else home.column
    put = _setter(k)
    if home.column is None and W == 1:
        @inline
        def load_scalar(i, out, sums):
            return put(sums, out[A][i])
        return load_scalar
    if W == 1:
        @inline
        def load_column(i, out, sums):
            return put(sums, out[A][i, C])
        return load_column
    if shape == VECTOR and DIM == 2:
        @inline
        def load_vector2(i, out, sums):
            a = out[A]
            return put(sums, (a[i, C], a[i, C + 1]))
        return load_vector2
    if shape == VECTOR:
        @inline
        def load_vector3(i, out, sums):
            a = out[A]
            return put(sums, (a[i, C], a[i, C + 1], a[i, C + 2]))
        return load_vector3

    @inline
    def load_matrix_row(i, out, sums):
        return put(sums, load_matrix(out[A], i, C, DIM))
    return load_matrix_row


def _acc_load_chain(steps):
    if not steps:
        @inline
        def same(i, out, sums):
            return sums
        return same
    head, rest = steps[0], _acc_load_chain(steps[1:])

    @inline
    def step(i, out, sums):
        return rest(i, out, head(i, out, sums))
    return step
