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
                           it couples fewer kinds than fluid and dummy walls; terms in the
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

Each composed function is written out as Python source, one statement per term step with
a local variable per channel, and compiled inlined into the shell's loop: the same code as a
fold of small closures would give, at a fraction of numba's compile time (docs/performance.md).
"""
from typing import NamedTuple

from .jit import inline
from .loops import OnceParts, PassParts
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL
from .physics.correction import load_matrix, zero_matrix
from .quantities import pair_builder, particle_builder, resolve
from .state import moment_layout
from .terms import FINISH_ZERO, FLAG, LEAVE, MATRIX, SCALAR, VECTOR, Output, finish_needs_of, needs_of
from .vec import axpy, zeros


class OnceForm(NamedTuple):
    parts: OnceParts
    scratch_columns: int  # columns of the scratch array after the outputs (0: none)


def _width(shape, dim):
    return dim if shape == VECTOR else dim * dim if shape == MATRIX else 1


class _Code:
    """The Python source of one composed function, and the objects it names."""

    def __init__(self, name, signature, names):
        self.name = name
        self.lines = [f"def {name}({signature}):"]
        self.names = dict(names)

    def ref(self, obj, hint):
        """A name for `obj` in the function's globals."""
        for key, value in self.names.items():
            if value is obj:
                return key
        key = f"{hint}_{len(self.names)}"
        self.names[key] = obj
        return key

    def add(self, line, depth=1):
        self.lines.append("    " * depth + line)

    def compile(self):
        namespace = dict(self.names)
        exec(compile("\n".join(self.lines) + "\n", f"<sphnb.compose {self.name}>", "exec"), namespace)
        return inline(namespace[self.name])


def _kind_test(couples):
    """The test of j's kind a term needs ("" for one of fluid and dummy walls; repulsive walls
    are handled apart)."""
    if FLUID in couples and DUMMY_WALL in couples:
        return ""
    if tuple(couples) == (FLUID,):
        return "q.kind == FLUID_KIND"
    if tuple(couples) == (DUMMY_WALL,):
        return "q.kind == DUMMY_KIND"
    raise ValueError(f"no kind test for {couples}")


def _values(names):
    """Source of a term's channel values: one name, or a tuple of them."""
    return names[0] if len(names) == 1 else "(" + ", ".join(names) + ")"


def _targets(names):
    return names[0] if len(names) == 1 else ", ".join(names)


def carried_channels(spec):
    """The channels of `spec` that its composed code carries, in the pass's order: those a term
    of this feature set sums, reads or writes, or an output stores (the others stay out of
    the compiled code)."""
    used = {n for t in spec.terms for n in t.sums + t.reads + t.writes} | {o.channel for o in spec.outputs}
    return tuple(c for c in spec.channels if c.name in used)


class _Layout:
    """Channel indices, the along-gradient factors and the quantity builders of one pass."""

    def __init__(self, spec, dim, features, once=False):
        self.spec, self.dim = spec, dim
        declared = {c.name for c in spec.channels}
        for t in spec.terms:
            for name in t.sums + t.reads + t.writes:
                if name not in declared:
                    raise ValueError(f"{spec.name}: term {t.name!r} uses channel {name!r}, which the pass lacks")
        self.channels = carried_channels(spec)
        self.index = {c.name: k for k, c in enumerate(self.channels)}
        self.shape = {c.name: c.shape for c in self.channels}
        # one factor per channel with terms in the along-gradient form, flushed after the last
        along = [t.sums[0] for t in spec.terms if t.along_gradient]
        self.factor = {name: n for n, name in enumerate(dict.fromkeys(along))}
        self.last_along = {name: max(k for k, t in enumerate(spec.terms) if t.along_gradient and t.sums[0] == name)
                           for name in self.factor}
        columns = moment_layout(features)
        main = [t for t in spec.terms if t.couples != (REPULSIVE_WALL,)]
        walls = [t for t in spec.terms if t.couples == (REPULSIVE_WALL,)]
        # particle i's quantities: what the pair parts read, before the sweep; in the gather
        # form what only the finishes read after it (not held in registers through the sweep)
        own = needs_of(spec.terms, mirror=once)[0] | (finish_needs_of(spec.terms) if once else frozenset())
        own_fields, pair_fields = resolve(own, needs_of(main)[1])
        all_fields = own_fields | resolve(finish_needs_of(spec.terms), ())[0]
        make_own = particle_builder(dim, own_fields, features, columns)
        make_end = particle_builder(dim, all_fields, features, columns, given=own_fields)
        make_all = particle_builder(dim, all_fields, features, columns)
        self.finish_loads = all_fields != own_fields  # the gather form's end loads more of i
        self.repulsive = REPULSIVE_WALL in spec.present
        self.filtered = spec.accepts is not None
        self.names = {
            "make_own": make_own, "make_end": make_end, "make_all": make_all,
            "make_pair": pair_builder(dim, pair_fields, features, columns, pressure_last=once, accepts=spec.accepts),
            "make_wall_pair": pair_builder(dim, resolve((), needs_of(walls)[1])[1], features, columns),
            "axpy": axpy, "zeros": zeros, "zero_matrix": zero_matrix, "load_matrix": load_matrix,
            "FLUID_KIND": FLUID, "DUMMY_KIND": DUMMY_WALL, "REPULSIVE_KIND": REPULSIVE_WALL, "DIM": dim,
        }
        self.main, self.walls = main, walls

    # -------------------------------------------------------------- pieces of source

    def channel(self, name):
        return f"c{self.index[name]}"

    def zero_of(self, name):
        shape = self.shape[name]
        return "0.0" if shape in (SCALAR, FLAG) else "zeros(DIM)" if shape == VECTOR else "zero_matrix(DIM)"

    def all_channels(self, prefix="c"):
        return ", ".join(f"{prefix}{k}" for k in range(len(self.channels))) + ("," if len(self.channels) == 1 else "")

    def unpack(self, code, tuple_name, prefix="c", depth=1):
        for k in range(len(self.channels)):
            code.add(f"{prefix}{k} = {tuple_name}[{k}]", depth)

    def zero_all(self, code, prefix="c", depth=1):
        for c in self.channels:
            code.add(f"{prefix}{self.index[c.name]} = {self.zero_of(c.name)}", depth)

    def steps(self, code, terms, mirror, q="q", depth=1):
        """One statement per term contribution, in list order."""
        for t in terms:
            if t.pair is None:
                continue
            if mirror and t.mirror is None and FLUID in t.couples:
                raise ValueError(f"{self.spec.name}: term {t.name!r} has no mirrored share for the each-pair-once form")
            inner = depth
            test = _kind_test(t.couples) if t.couples != (REPULSIVE_WALL,) else ""
            if test:
                code.add(f"if {test.replace('q.', q + '.')}:", inner)
                inner += 1
            if t.within is not None and mirror:
                code.add(f"if {code.ref(t.within, 'within')}({q}.r2, prm):", inner)
                inner += 1
            pair = code.ref(t.pair, "pair")
            if t.along_gradient:
                f = self.factor[t.sums[0]]
                code.add(f"f{f} = f{f} + {pair}({q}, own, prm)", inner)
                if mirror:
                    code.add(f"g{f} = g{f} + {code.ref(t.mirror, 'mirror')}({q}, own, prm)", inner)
            else:
                own_c = [self.channel(c) for c in t.sums]
                code.add(f"{_targets(own_c)} = {pair}({q}, own, prm, {_values(own_c)})", inner)
                if mirror and t.mirror is not None:
                    share_c = ["s" + c[1:] for c in own_c]
                    code.add(f"{_targets(share_c)} = {code.ref(t.mirror, 'mirror')}({q}, own, prm, {_values(share_c)})",
                             inner)
            if t.along_gradient and self.spec.terms.index(t) == self.last_along[t.sums[0]]:
                c, f = self.channel(t.sums[0]), self.factor[t.sums[0]]
                code.add(f"{c} = axpy({c}, f{f}, {q}.grad)", depth)
                if mirror:
                    code.add(f"s{c[1:]} = axpy(s{c[1:]}, g{f}, {q}.grad)", depth)

    def initial(self, code, depth=1):
        """The channels at the start of a particle's sums: zeros, and each term's `start`."""
        self.zero_all(code, depth=depth)
        self.starts(code, depth)

    def starts(self, code, depth=1):
        for t in self.spec.terms:
            if t.start is not None:
                code.add(f"{_targets([self.channel(c) for c in t.sums])} = {code.ref(t.start, 'start')}(own, prm)",
                         depth)

    def finishes(self, code, depth=1):
        for t in self.spec.terms:
            if t.finish is not None:
                code.add(f"{_targets([self.channel(c) for c in t.writes])} = {code.ref(t.finish, 'finish')}(own, prm, "
                         f"{_values([self.channel(c) for c in t.reads])})", depth)

    def store(self, code, outputs, depth=1, add=None):
        """Store (or add) the channels into their outputs (one array per statement: numba loses
        stores to arrays unpacked from a tuple)."""
        for o in outputs:
            c, width = self.channel(o.channel), _width(self.shape[o.channel], self.dim)
            adding = o.add if add is None else add
            flag = self.shape[o.channel] == FLAG and adding
            code.add(f"a = out[{o.array}]", depth)
            if o.column is None and width == 1:
                code.add(f"a[i] += {c}" if adding else f"a[i] = {c}", depth)
                continue
            col = 0 if o.column is None else o.column
            for n in range(width):
                value = c if width == 1 else f"{c}[{n}]"
                at = f"a[i, {col + n}]"
                if flag:
                    code.add(f"{at} = max({at}, {value})", depth)
                else:
                    code.add(f"{at} += {value}" if adding else f"{at} = {value}", depth)

    def load(self, code, homes, depth=1):
        """The channels from their homes."""
        for o in homes:
            c, shape = self.channel(o.channel), self.shape[o.channel]
            width = _width(shape, self.dim)
            col = 0 if o.column is None else o.column
            if o.column is None and width == 1:
                code.add(f"{c} = out[{o.array}][i]", depth)
            elif width == 1:
                code.add(f"{c} = out[{o.array}][i, {col}]", depth)
            elif shape == VECTOR:
                code.add(f"a = out[{o.array}]", depth)
                code.add(f"{c} = (" + ", ".join(f"a[i, {col + n}]" for n in range(width)) + ")", depth)
            else:
                code.add(f"{c} = load_matrix(out[{o.array}], i, {col}, DIM)", depth)


# ------------------------------------------------------------------ the gather form


@inline
def _leave(i, S, prm, out):
    pass


def gather_parts(spec, dim, features):
    """The PassParts of `spec` for the gather shell (sphnb.loops.gather_pass)."""
    L = _Layout(spec, dim, features)
    sweep = [t for t in L.main if t.within is None]
    near_terms = [t for t in spec.terms if t.within is not None]
    if len({t.within for t in near_terms}) > 1:
        raise ValueError(f"{spec.name}: terms with different ranges")
    factors = [f"f{n} = 0.0" for n in L.factor.values()]

    code = _Code("begin", "i, S, prm", L.names)
    code.add("own = make_own(i, S, prm)")
    L.initial(code)
    code.add(f"return own, ({L.all_channels()})")
    begin = code.compile()

    code = _Code("pair", "i, j, d, r2, S, prm, own, sums", L.names)
    L.unpack(code, "sums")
    code.add("k = S.kind[j]")
    if L.repulsive:
        code.add("if k == REPULSIVE_KIND:")
        if L.walls:
            code.add("qw = make_wall_pair(own, j, d, r2, k, S, prm)[1]", 2)
            L.steps(code, L.walls, False, q="qw", depth=2)
            code.add(f"return ({L.all_channels()})", 2)
        else:
            code.add("return sums", 2)
    code.add("taken, q = make_pair(own, j, d, r2, k, S, prm)")
    if L.filtered:
        code.add("if not taken:")
        code.add("return sums", 2)
    for line in factors:
        code.add(line)
    L.steps(code, sweep, False)
    code.add(f"return ({L.all_channels()})")
    pair = code.compile()

    code = _Code("end", "i, own, sums, S, prm, out", L.names)
    if L.finish_loads:
        code.add("own = make_end(i, S, prm, own)")
    L.unpack(code, "sums")
    L.finishes(code)
    L.store(code, spec.outputs)
    end = code.compile()

    near, near_pair = _near_sweep(L, near_terms, dim, features) if near_terms else (None, None)
    wants = _wanted(spec) if spec.direct else None
    return PassParts(spec.select, _rest(spec, L), begin, pair, end, near, near_pair, wants)


def _near_sweep(L, near_terms, dim, features):
    """(near, near_pair) of the gather shell: the fluid neighbours within the terms' range, and
    those terms over them."""
    within = near_terms[0].within
    make_near_pair = pair_builder(dim, resolve((), needs_of(near_terms)[1])[1], features,
                                  moment_layout(features))

    @inline
    def near(j, r2, S, prm):
        return within(r2, prm) & (S.kind[j] == FLUID)

    code = _Code("near_pair", "i, j, d, r2, S, prm, own, sums", {**L.names, "make_near_pair": make_near_pair})
    L.unpack(code, "sums")
    code.add("q = make_near_pair(own, j, d, r2, FLUID_KIND, S, prm)[1]")
    L.steps(code, near_terms, False)
    code.add(f"return ({L.all_channels()})")
    return near, code.compile()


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
    code = _Code("rest", "i, S, prm, out", L.names)
    code.add("own = make_all(i, S, prm)")
    L.zero_all(code)
    L.finishes(code)
    L.store(code, spec.outputs)
    return code.compile()


# ------------------------------------------------------------------ the each-pair-once form


def once_parts(spec, dim, features, outputs):
    """The OnceParts of `spec` for the each-pair-once shell (sphnb.loops.pair_once_pass).
    `outputs` is the number of output arrays the caller passes before the scratch array."""
    L = _Layout(spec, dim, features, once=True)
    summed = [c for c in L.channels if any(c.name in t.sums for t in spec.terms if t.pair is not None)]
    homes, scratch = [], 0
    stored = {o.channel: o for o in spec.outputs if not o.add}
    for c in summed:
        if c.name in stored:
            homes.append(stored[c.name])
        else:
            homes.append(Output(c.name, outputs, scratch))
            scratch += _width(c.shape, dim)
    names = {**L.names, "select": spec.select, "rest": _rest(spec, L)}

    code = _Code("zero", "i, S, prm, out", names)
    L.zero_all(code)
    if any(t.start is not None for t in spec.terms):  # a term's own share, for the rows it sums for
        code.add("if select(i, S, prm):")
        code.add("own = make_own(i, S, prm)", 2)
        L.starts(code, depth=2)
    L.store(code, homes, add=False)
    zero = code.compile()

    code = _Code("begin", "i, S, prm", names)
    L.zero_all(code)
    code.add(f"return make_own(i, S, prm), ({L.all_channels()})")
    begin = code.compile()

    code = _Code("terms", "i, j, d, r2, S, prm, own, sums", names)
    L.unpack(code, "sums")
    L.zero_all(code, prefix="s")
    code.add("k = S.kind[j]")
    code.add("if k == REPULSIVE_KIND:")  # tested whatever the scene's walls: one layout for every wall model
    if L.walls:
        code.add("qw = make_wall_pair(own, j, d, r2, k, S, prm)[1]", 2)
        L.steps(code, L.walls, True, q="qw", depth=2)
    code.add(f"return ({L.all_channels()}), ({L.all_channels('s')})", 2)
    code.add("taken, q = make_pair(own, j, d, r2, k, S, prm)")
    if L.filtered:
        code.add("if not taken:")
        code.add(f"return sums, ({L.all_channels('s')})", 2)
    for n in L.factor.values():
        code.add(f"f{n} = 0.0")
        code.add(f"g{n} = 0.0")
    L.steps(code, L.main, True)
    code.add(f"return ({L.all_channels()}), ({L.all_channels('s')})")
    terms = code.compile()

    code = _Code("add", "out, i, sums", names)
    L.unpack(code, "sums")
    if homes:
        L.store(code, homes, add=True)
    else:
        code.add("pass")
    add = code.compile()

    code = _Code("finish", "i, S, prm, out", names)
    code.add(f"if select(i, S, prm) or {spec.rest == FINISH_ZERO}:")
    code.add("own = make_own(i, S, prm)", 2)
    L.zero_all(code, depth=2)
    L.load(code, homes, depth=2)
    L.finishes(code, depth=2)
    L.store(code, spec.outputs, depth=2)
    code.add("else:")
    code.add("rest(i, S, prm, out)", 2)
    finish = code.compile()

    return OnceForm(OnceParts(zero, begin, terms, add, finish), scratch)
