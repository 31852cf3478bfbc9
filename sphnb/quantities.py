"""The quantities a term reads: particle i's own (`Particle`) and the pair's (`Pair`).

A pass builds them once per particle and once per pair, and only the fields its terms
name (Term.own, Term.needs, and what those depend on) are computed; the others hold
zeros that the compiler drops. Names follow docs/method.md: d = x_ij = x_i - x_j (a
minimum image across periodic axes), r = |d|, grad = grad_i W_ij = F(r) d with
fw = F(r) = W'(r)/r, and the pair state (p*, v*) of physics.riemann.

Particle:
    v, rho, inv_rho = 1/rho, p, c, m, vol = m/rho
    correction      B_i of the kernel correction (identity without it)
    grad_v          grad v_i (the reconstructed Riemann solver)
    full            i's support is full (div r_i, physics.correction)
    at_surface      i is at a free surface (div r_i, physics.shifting)
    colour_grad     the colour gradient g_i, and div_r the div r_i, of the moments buffer
    normal          the outward unit normal -g_i / |g_i| (where g_i is not small)
    surface_normal, surface_weight, surface_depth, curvature
                    the surface geometry of the continuum surface force (physics.csf): the
                    smoothed unit normal, the smooth surface weight, the depth below the
                    surface and the curvature there
    x               i's position
    material        i's Material (physics.eos: rho0, c0, gamma, B)
Pair (of neighbour j):
    j, kind, d, r2, r
    v               v_j as stored;  v_pair: what the pair states see (a wall's mirror image)
    rho, p, c, m, vol (geometric: a wall particle fills its tile, m / prm.wall_rho0, physics.walls)
    fw, grad, w = W(r), rho_bar = (rho_i + rho_j)/2
    p_star, v_star  the pair state of the scheme (reconstructed where `full`)
    grad_c          the gradient of the pressure and continuity terms: B_ij grad_i W_ij
                    with the kernel correction, else grad
    colour_grad     j's colour gradient g_j, and div_r its div r_j
    normal          j's outward unit normal -g_j / |g_j| (where the pass accepts j)
    surface_normal, surface_weight, curvature
                    j's surface geometry (physics.csf)
"""
from collections import namedtuple
from typing import NamedTuple

import numpy as np

from .jit import inline
from .options import FLUID, Scheme
from .physics.balance import gravity
from .physics.correction import (
    FULL_SUPPORT_DIV_R_SHARE, identity, load_matrix, matvec, mean_matvec, zero_matrix,
)
from .physics.eos import Material, material_lookup
from .physics.kernel import wendland_dw_over_r, wendland_w
from .physics.riemann import (
    hydrostatic_half_difference, interface_velocity, reconstructed_jump, riemann_acoustic, riemann_limited,
    riemann_reconstructed,
)
from .physics.shifting import at_free_surface
from .physics.walls import geometric_volume, mirror_velocity, slip_mirror_velocity, wall_side
from .vec import add, dot, load, load_at, norm2, scale, take, zeros


class Particle(NamedTuple):
    i: int
    v: tuple
    rho: float
    inv_rho: float
    p: float
    c: float
    m: float
    vol: float
    correction: tuple
    grad_v: tuple
    full: bool
    at_surface: bool
    colour_grad: tuple
    normal: tuple
    div_r: float
    material: tuple
    surface_normal: tuple
    surface_weight: float
    surface_depth: float
    curvature: float
    x: tuple


class Pair(NamedTuple):
    j: int
    kind: int
    d: tuple
    r2: float
    r: float
    v: tuple
    v_pair: tuple
    rho: float
    p: float
    c: float
    m: float
    vol: float
    fw: float
    grad: tuple
    w: float
    rho_bar: float
    full: bool
    p_star: float
    v_star: tuple
    grad_c: tuple
    colour_grad: tuple
    normal: tuple
    div_r: float
    surface_normal: tuple
    surface_weight: float
    curvature: float


PARTICLE_FIELDS = frozenset(Particle._fields) - {"i"}
PAIR_FIELDS = frozenset(Pair._fields) - {"j", "kind", "d", "r2"}

# what each quantity is computed from (the closure of a term's needs)
_PAIR_DEPENDS = {
    "grad": {"fw"}, "fw": {"r"}, "w": {"r"}, "vol": {"rho", "m"}, "rho_bar": {"rho"},
    # p* reconstructs where both supports are full; u*, and so v*, is the same either way
    "p_star": {"v_star", "full"}, "v_star": {"v_pair", "rho", "p", "c", "r", "rho_bar"},
    "grad_c": {"grad"}, "v_pair": set(), "normal": {"colour_grad"},
}
_OWN_FOR_PAIR = {"v_pair": {"v"}, "rho_bar": {"rho"}, "v_star": {"v", "rho", "p", "c"}, "full": {"grad_v", "full"},
                 "grad_c": {"correction"}}
_OWN_DEPENDS = {"vol": {"rho", "m"}, "inv_rho": {"rho"}, "normal": {"colour_grad"}}


def _closure(names, depends):
    out, todo = set(), list(names)
    while todo:
        n = todo.pop()
        if n not in out:
            out.add(n)
            todo.extend(depends.get(n, ()))
    return out


def resolve(own, needs):
    """(particle fields, pair fields) to compute for terms that read `own` and `needs`."""
    pair = _closure(needs, _PAIR_DEPENDS)
    unknown = (set(own) - PARTICLE_FIELDS) | (pair - PAIR_FIELDS)
    if unknown:
        raise ValueError(f"unknown quantities {sorted(unknown)}")
    own = set(own)
    for n in pair:
        own |= _OWN_FOR_PAIR.get(n, set())
    return frozenset(_closure(own, _OWN_DEPENDS)), frozenset(pair)


def _compiled(source, name, names):
    """An inlined function from its Python source (the builders below write only the statements
    of the fields they are asked for: less for numba to type and lower than pruned branches)."""
    namespace = dict(names)
    exec(compile(source, f"<sphnb.quantities {name}>", "exec"), namespace)
    return inline(namespace[name])


def particle_builder(dim, own, features, columns, given=None):
    """(i, S, prm) -> Particle with the fields in `own` (the rest zero); with `given`,
    (i, S, prm, known) -> the same with the fields in `given` taken from the Particle `known`.

    The fields are loaded in a fixed order: with fast-math reassociation the order of the loads
    decides how LLVM groups the sums that use them, and so their last bits."""
    with_known = given is not None
    given = frozenset(given or ())
    load_kc = bool(features.kernel_correction)
    reconstruct = features.scheme == Scheme.RIEMANN_RECONSTRUCTED

    def field(name, loaded, zero):
        if name in given:
            return f"known.{name}"
        return loaded if name in own else zero

    statements = [
        ("rho", field("rho", "S.rho[i]", "0.0")),
        # B_i of the kernel correction (from the moments pass), or the identity the pairs ignore
        ("b", field("correction", "load_matrix(S.moments, i, B_COL, DIM)" if load_kc else "identity(DIM)",
                    "identity(DIM)")),
        # grad v_i and whether i's support is full, for the reconstructed solver
        ("grad_v", field("grad_v", "load_matrix(S.moments, i, GV_COL, DIM)" if reconstruct else "zero_matrix(DIM)",
                         "zero_matrix(DIM)")),
        ("full", field("full", "S.moments[i, DIV_R] >= FULL_DIV_R" if reconstruct else "False", "False")),
        ("surface", field("at_surface", "at_free_surface(S.moments[i, DIV_R], DIM)", "False")),
        ("m", field("m", "S.m[i]", "0.0")),
        ("g", field("colour_grad", "load(S.moments, i, DIM)", "zeros(DIM)")),
        ("normal", field("normal", "scale(-1.0 / np.sqrt(norm2(g)), g)", "zeros(DIM)")),
        ("v", field("v", "load(S.v, i, DIM)", "zeros(DIM)")),
        ("inv_rho", field("inv_rho", "1.0 / rho", "0.0")),
        ("p", field("p", "S.p[i]", "0.0")),
        ("c", field("c", "S.c[i]", "0.0")),
        ("vol", field("vol", "m / rho", "0.0")),
        ("div_r", field("div_r", "S.moments[i, DIV_R]", "0.0")),
        ("mat", field("material", "material(prm, S.materials, S.material, i)", "NO_MATERIAL")),
        ("sn", field("surface_normal", "load_at(S.moments, i, SURFACE, DIM)", "zeros(DIM)")),
        ("sw", field("surface_weight", "S.moments[i, SURFACE + DIM]", "0.0")),
        ("sd", field("surface_depth", "S.moments[i, SURFACE + DIM + 1]", "0.0")),
        ("kappa", field("curvature", "S.moments[i, SURFACE + DIM + 2]", "0.0")),
        ("x", field("x", "load(S.x, i, DIM)", "zeros(DIM)")),
    ]
    signature = "i, S, prm, known" if with_known else "i, S, prm"
    variables = dict(zip(Particle._fields, ("i", "v", "rho", "inv_rho", "p", "c", "m", "vol", "b", "grad_v", "full",
                                            "surface", "g", "normal", "div_r", "mat", "sn", "sw", "sd", "kappa", "x")))
    # the record holds just the fields asked for: less for numba and LLVM than zeros in every field
    fields = [f for f in Particle._fields if f == "i" or f in own or f in given]
    record = namedtuple("Particle", fields)
    source = f"def build({signature}):\n" + "".join(f"    {k} = {v}\n" for k, v in statements)
    source += f"    return Record({', '.join(variables[f] for f in fields)})\n"
    names = dict(Record=record, load_matrix=load_matrix, identity=identity, zero_matrix=zero_matrix,
                 at_free_surface=at_free_surface, load=load, zeros=zeros, scale=scale, norm2=norm2, np=np,
                 material=material_lookup(features.materials), NO_MATERIAL=Material(0.0, 0.0, 0.0, 0.0), DIM=dim,
                 B_COL=columns.correction, GV_COL=columns.velocity_gradient, DIV_R=columns.div_r,
                 SURFACE=columns.surface, load_at=load_at,
                 FULL_DIV_R=FULL_SUPPORT_DIV_R_SHARE * dim)  # div r of a full support (physics.correction)
    return _compiled(source, "build", names)


def pair_builder(dim, needs, features, columns, pressure_last=False, accepts=None):
    """(own, j, d, r2, kind, S, prm) -> (taken, Pair) with the fields in `needs` (others zero).

    With `accepts(kind, colour_grad_j, prm)` the neighbour's colour gradient is loaded first and the
    rest only where it is taken (taken is False and the Pair zero elsewhere).

    With fast-math reassociation the order of the loads decides how LLVM groups the sums of a
    pair, and so their last bits: `pressure_last` loads p_j after c_j and m_j (the order the
    each-pair-once form was validated with) instead of after rho_j (the gather form's)."""
    DIM = dim
    SCHEME = features.scheme
    FREE_SLIP = bool(features.free_slip)
    N = {name: name in needs for name in PAIR_FIELDS}
    N_R, N_V, N_VPAIR, N_RHO, N_P, N_C, N_M = (N[k] for k in ("r", "v", "v_pair", "rho", "p", "c", "m"))
    N_FW, N_GRAD, N_W, N_RHOBAR, N_VOL = (N[k] for k in ("fw", "grad", "w", "rho_bar", "vol"))
    N_STATE = N["v_star"]
    N_G, N_NORMAL, N_DIVR = N["colour_grad"], N["normal"], N["div_r"]
    KERNEL_CORRECTION = bool(features.kernel_correction) and N["grad_c"]
    # the reconstructed solver changes p* only (u* is the same), so it runs only where p* is read
    RECONSTRUCT = SCHEME == Scheme.RIEMANN_RECONSTRUCTED and N["full"]
    B_COL, GV_COL, DIV_R = columns.correction, columns.velocity_gradient, columns.div_r
    FULL_DIV_R = FULL_SUPPORT_DIV_R_SHARE * DIM
    P_LAST = pressure_last
    FILTER = accepts is not None

    @inline
    def neighbour_velocity(v_i, j, k_j, S, prm):
        """v_j of fluid j; for a dummy wall particle the mirror image of v_i in the wall (free
        slip), or -v_i (no slip)."""
        if k_j == FLUID:
            return load(S.v, j, DIM)
        if FREE_SLIP:
            n_w = take(wall_side(S.x[j, 0], prm.tank_x), wall_side(S.x[j, 1], prm.tank_y),
                       wall_side(S.x[j, DIM - 1], prm.tank_z), DIM)
            return slip_mirror_velocity(v_i, scale(1.0 / np.sqrt(norm2(n_w)), n_w))
        return mirror_velocity(v_i)

    @inline
    def pair_state(v_i, v_j, rho_i, rho_j, p_i, p_j, c_i, c_j, d, r, reconstruct, g_i, g_j, prm):
        """(p*, v*) of the pair (physics.riemann; docs/method.md, "Pair states"): the scheme's
        solver, the reconstructed one where `reconstruct` (both supports full, grad v_i and
        grad v_j given), the limited one elsewhere. Symmetric: swapping i and j (and d -> -d)
        gives the same p* and v*."""
        if SCHEME == Scheme.CLASSIC:
            return 0.5 * (p_i + p_j), scale(0.5, add(v_i, v_j))
        rho_bar = 0.5 * (rho_i + rho_j)
        e = scale(1.0 / r, d)
        u_l = -dot(v_i, e)
        u_r = -dot(v_j, e)
        dp_h = hydrostatic_half_difference(rho_bar, gravity(prm, DIM), d)
        if SCHEME == Scheme.RIEMANN:
            p_star, u_star = riemann_acoustic(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_i * c_i, rho_j * c_j)
        elif reconstruct:
            du = reconstructed_jump(u_l - u_r, r, e, g_i, g_j)
            p_star, u_star = riemann_reconstructed(u_l, u_r, p_i - dp_h, p_j + dp_h, du, rho_bar,
                                                   0.5 * (c_i + c_j))
        else:  # the limited solver (with reconstruction: at free surfaces and for wall pairs)
            p_star, u_star = riemann_limited(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_bar, 0.5 * (c_i + c_j))
        return p_star, interface_velocity(v_i, v_j, rho_i, rho_j, e, u_star)

    def field(need, value, zero):
        return value if need else zero

    lines = []
    if N_G or FILTER:
        lines.append("g = load(S.moments, j, DIM)")
    else:
        lines.append("g = zeros(DIM)")
    if FILTER:
        lines += ["if not accepts(k_j, g, prm):", "    return False, zero_pair(j, k_j, d, r2)"]
    lines += [
        "normal = " + field(N_NORMAL, "scale(-1.0 / np.sqrt(norm2(g)), g)", "zeros(DIM)"),
        "r = " + field(N_R, "np.sqrt(r2)", "0.0"),
        "v_pair = " + field(N_VPAIR, "neighbour_velocity(own.v, j, k_j, S, prm)", "zeros(DIM)"),
        "rho_j = " + field(N_RHO, "S.rho[j]", "0.0"),
        "p_j = " + field(N_P and not P_LAST, "S.p[j]", "0.0"),
        "c_j = " + field(N_C, "S.c[j]", "0.0"),
        "m_j = " + field(N_M, "S.m[j]", "0.0"),
    ]
    if N_P and P_LAST:
        lines.append("p_j = S.p[j]")
    lines += [
        "fw = " + field(N_FW, "wendland_dw_over_r(r, prm.h, prm.a_d)", "0.0"),
        "grad = " + field(N_GRAD, "scale(fw, d)", "zeros(DIM)"),
        "rho_bar = " + field(N_RHOBAR, "0.5 * (own.rho + rho_j)", "0.0"),
        # both supports full (div r, the moments pass): at a free surface the gradient is
        # blended out and a thin jet is all surface, so the limited solver stays there
        "full = " + field(RECONSTRUCT, "own.full and k_j == FLUID and S.moments[j, DIV_R] >= FULL_DIV_R", "False"),
        "g_j = load_matrix(S.moments, j, GV_COL, DIM) if full else zero_matrix(DIM)",
        "p_star, v_star = 0.0, zeros(DIM)",
    ]
    if N_STATE:
        grad_v_i = "own.grad_v" if RECONSTRUCT else "zero_matrix(DIM)"
        lines.append("p_star, v_star = pair_state(own.v, v_pair, own.rho, rho_j, own.p, p_j, own.c, c_j, d, r, full, "
                     f"{grad_v_i}, g_j, prm)")
    lines += ["vol = " + field(N_VOL, "geometric_volume(m_j, rho_j, k_j, prm.wall_rho0)", "0.0"), "grad_c = grad"]
    if KERNEL_CORRECTION:  # the mean B of a fluid pair, B_i for a wall (physics.correction)
        lines += ["if k_j == FLUID:", "    grad_c = mean_matvec(own.correction, load_matrix(S.moments, j, B_COL, DIM), grad)",
                  "else:", "    grad_c = matvec(own.correction, grad)"]
    # the record holds just the fields asked for: less for numba and LLVM than zeros in every field
    fields = [f for f in Pair._fields if f in ("j", "kind", "d", "r2") or f in needs]
    variables = dict(zip(Pair._fields, ("j", "k_j", "d", "r2", "r", "v", "v_pair", "rho_j", "p_j", "c_j", "m_j", "vol",
                                        "fw", "grad", "w", "rho_bar", "full", "p_star", "v_star", "grad_c", "g",
                                        "normal", "div_r", "sn", "sw", "kappa")))
    lines += [
        "v = " + field(N_V, "load(S.v, j, DIM)", "zeros(DIM)"),
        "w = " + field(N_W, "wendland_w(r, prm.h, prm.a_d)", "0.0"),
        "div_r = " + field(N_DIVR, "S.moments[j, DIV_R]", "0.0"),
        "sn = " + field(N["surface_normal"], "load_at(S.moments, j, SURFACE, DIM)", "zeros(DIM)"),
        "sw = " + field(N["surface_weight"], "S.moments[j, SURFACE + DIM]", "0.0"),
        "kappa = " + field(N["curvature"], "S.moments[j, SURFACE + DIM + 2]", "0.0"),
        f"return True, Record({', '.join(variables[f] for f in fields)})",
    ]
    record = namedtuple("Pair", fields)
    source = "def build(own, j, d, r2, k_j, S, prm):\n" + "".join(f"    {line}\n" for line in lines)
    names = dict(Record=record, load=load, zeros=zeros, scale=scale, norm2=norm2, np=np, accepts=accepts,
                 zero_pair=zero_pair_maker(dim, record), neighbour_velocity=neighbour_velocity, pair_state=pair_state,
                 wendland_dw_over_r=wendland_dw_over_r, wendland_w=wendland_w, load_matrix=load_matrix,
                 zero_matrix=zero_matrix, geometric_volume=geometric_volume, mean_matvec=mean_matvec, matvec=matvec,
                 FLUID=FLUID, DIM=DIM, DIV_R=DIV_R, GV_COL=GV_COL, B_COL=B_COL, FULL_DIV_R=FULL_DIV_R,
                 SURFACE=columns.surface, load_at=load_at)
    return _compiled(source, "build", names)


def zero_pair_maker(dim, record):
    """(j, kind, d, r2) -> a pair record of zeros beyond these."""
    zero = {"full": "False", **{f: "zeros(DIM)" for f in ("v", "v_pair", "grad", "v_star", "grad_c", "colour_grad",
                                                          "normal", "surface_normal")}}
    values = {"j": "j", "kind": "kind", "d": "d", "r2": "r2"}
    source = ("def zero_pair(j, kind, d, r2):\n    return Record(" +
              ", ".join(values.get(f, zero.get(f, "0.0")) for f in record._fields) + ")\n")
    return _compiled(source, "zero_pair", dict(Record=record, zeros=zeros, DIM=dim))
