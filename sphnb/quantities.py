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
    normal          the outward unit normal -g_i / |g_i| (CSF: only where g_i is not small)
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
"""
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
from .vec import add, dot, load, norm2, scale, take, zeros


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


def particle_builder(dim, own, features, columns, given=frozenset()):
    """(i, S, prm, known) -> Particle with the fields in `given` taken from the Particle
    `known` and the others in `own` loaded (the rest zero). Pass `zero_particle(dim)` as
    `known` where nothing is given."""
    DIM = dim
    L = {name: name in own and name not in given for name in PARTICLE_FIELDS}
    G = {name: name in given for name in PARTICLE_FIELDS}
    L_V, L_RHO, L_INV, L_P, L_C, L_M, L_VOL = (L[k] for k in ("v", "rho", "inv_rho", "p", "c", "m", "vol"))
    G_V, G_RHO, G_INV, G_P, G_C, G_M, G_VOL = (G[k] for k in ("v", "rho", "inv_rho", "p", "c", "m", "vol"))
    L_B = bool(features.kernel_correction) and L["correction"]
    G_B = G["correction"]
    # grad v_i and whether i's support is full, for the reconstructed solver
    RECONSTRUCT = features.scheme == Scheme.RIEMANN_RECONSTRUCTED
    L_GV, G_GV = L["grad_v"] and RECONSTRUCT, G["grad_v"]
    L_FULL, G_FULL = L["full"] and RECONSTRUCT, G["full"]
    L_SURF, L_G, L_NORMAL, L_DIVR, L_MAT = L["at_surface"], L["colour_grad"], L["normal"], L["div_r"], L["material"]
    G_SURF, G_G, G_NORMAL, G_DIVR, G_MAT = G["at_surface"], G["colour_grad"], G["normal"], G["div_r"], G["material"]
    B_COL, GV_COL, DIV_R = columns.correction, columns.velocity_gradient, columns.div_r
    FULL_DIV_R = FULL_SUPPORT_DIV_R_SHARE * DIM  # div r of a full support (physics.correction)
    material = material_lookup(features.materials)

    @inline
    def build(i, S, prm, known):
        rho = known.rho if G_RHO else S.rho[i] if L_RHO else 0.0
        # B_i of the kernel correction (from the moments pass), or the identity the pairs ignore
        b = known.correction if G_B else load_matrix(S.moments, i, B_COL, DIM) if L_B else identity(DIM)
        grad_v = known.grad_v if G_GV else load_matrix(S.moments, i, GV_COL, DIM) if L_GV else zero_matrix(DIM)
        full = known.full if G_FULL else S.moments[i, DIV_R] >= FULL_DIV_R if L_FULL else False
        surface = known.at_surface if G_SURF else at_free_surface(S.moments[i, DIV_R], DIM) if L_SURF else False
        m = known.m if G_M else S.m[i] if L_M else 0.0
        g = known.colour_grad if G_G else load(S.moments, i, DIM) if L_G else zeros(DIM)
        normal = known.normal if G_NORMAL else scale(-1.0 / np.sqrt(norm2(g)), g) if L_NORMAL else zeros(DIM)
        return Particle(i, known.v if G_V else load(S.v, i, DIM) if L_V else zeros(DIM), rho,
                        known.inv_rho if G_INV else 1.0 / rho if L_INV else 0.0,
                        known.p if G_P else S.p[i] if L_P else 0.0, known.c if G_C else S.c[i] if L_C else 0.0, m,
                        known.vol if G_VOL else m / rho if L_VOL else 0.0, b, grad_v, full, surface, g, normal,
                        known.div_r if G_DIVR else S.moments[i, DIV_R] if L_DIVR else 0.0,
                        known.material if G_MAT else material(prm, S.materials, S.material, i) if L_MAT
                        else Material(0.0, 0.0, 0.0, 0.0))

    return build


def zero_particle_maker(dim):
    """() -> a Particle of zeros (what `particle_builder` is given where nothing is known)."""
    DIM = dim

    @inline
    def zero_particle():
        return Particle(0, zeros(DIM), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, identity(DIM), zero_matrix(DIM), False, False,
                        zeros(DIM), zeros(DIM), 0.0, Material(0.0, 0.0, 0.0, 0.0))

    return zero_particle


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
    if accepts is None:
        @inline
        def accepts(kind, g, prm):
            return True
    zero_pair = zero_pair_maker(dim)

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

    @inline
    def build(own, j, d, r2, k_j, S, prm):
        g = load(S.moments, j, DIM) if N_G or FILTER else zeros(DIM)
        if FILTER and not accepts(k_j, g, prm):
            return False, zero_pair(j, k_j, d, r2)
        normal = scale(-1.0 / np.sqrt(norm2(g)), g) if N_NORMAL else zeros(DIM)
        r = np.sqrt(r2) if N_R else 0.0
        v_pair = neighbour_velocity(own.v, j, k_j, S, prm) if N_VPAIR else zeros(DIM)
        rho_j = S.rho[j] if N_RHO else 0.0
        p_j = S.p[j] if N_P and not P_LAST else 0.0
        c_j = S.c[j] if N_C else 0.0
        m_j = S.m[j] if N_M else 0.0
        if N_P and P_LAST:
            p_j = S.p[j]
        fw = wendland_dw_over_r(r, prm.h, prm.a_d) if N_FW else 0.0
        grad = scale(fw, d) if N_GRAD else zeros(DIM)
        rho_bar = 0.5 * (own.rho + rho_j) if N_RHOBAR else 0.0
        # both supports full (div r, the moments pass): at a free surface the gradient is
        # blended out and a thin jet is all surface, so the limited solver stays there
        full = RECONSTRUCT and own.full and k_j == FLUID and S.moments[j, DIV_R] >= FULL_DIV_R
        g_j = load_matrix(S.moments, j, GV_COL, DIM) if full else zero_matrix(DIM)
        p_star, v_star = 0.0, zeros(DIM)
        if N_STATE:
            p_star, v_star = pair_state(own.v, v_pair, own.rho, rho_j, own.p, p_j, own.c, c_j, d, r, full,
                                        own.grad_v, g_j, prm)
        vol = geometric_volume(m_j, rho_j, k_j, prm.wall_rho0) if N_VOL else 0.0
        grad_c = grad
        if KERNEL_CORRECTION:  # the mean B of a fluid pair, B_i for a wall (physics.correction)
            if k_j == FLUID:
                grad_c = mean_matvec(own.correction, load_matrix(S.moments, j, B_COL, DIM), grad)
            else:
                grad_c = matvec(own.correction, grad)
        return True, Pair(j, k_j, d, r2, r, load(S.v, j, DIM) if N_V else zeros(DIM), v_pair, rho_j, p_j, c_j, m_j,
                          vol, fw, grad, wendland_w(r, prm.h, prm.a_d) if N_W else 0.0, rho_bar, full, p_star, v_star,
                          grad_c, g, normal, S.moments[j, DIV_R] if N_DIVR else 0.0)

    return build


def zero_pair_maker(dim):
    """(j, kind, d, r2) -> a Pair of zeros beyond these."""
    DIM = dim

    @inline
    def zero_pair(j, kind, d, r2):
        return Pair(j, kind, d, r2, 0.0, zeros(DIM), zeros(DIM), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, zeros(DIM), 0.0,
                    0.0, False, 0.0, zeros(DIM), zeros(DIM), zeros(DIM), zeros(DIM), 0.0)

    return zero_pair
