"""Particle shifting, delta-plus SPH (Sun, Colagrossi, Marrone & Zhang 2017; docs/method.md, "Shifting").

The particles move with the extra velocity

    du_i = -A h U sum_j [1 + R (W_ij / W(dx))^n] V_j grad_i W_ij,   R = 0.2, n = 4,

capped at U, the flow's reference speed. (Sun et al. write dr_i = -C Ma (2h)^2 sum_j [...]
per step with C the Courant number; with dt = C h/c0 and Ma = U/c0 that is dt times the
velocity above with A = 4.) It scales with U everywhere, not with the local speed, so
stagnation points are shifted too. Near a free surface (the particle or a fluid neighbour
flagged by `at_free_surface`) only the part along the surface is kept: the surface neither
swells nor shrinks."""

from ..jit import inline, term as jit
from ..options import FLUID
from ..terms import FLUID_AND_WALLS, Term
from ..vec import add, axpy, capped, dot, norm2, scale

# the anti-pairing weight 1 + R (W_ij / W(dx))^n, with n = 4 (written out as q2 * q2)
PAIRING_R = 0.2
# a fluid particle is at a free surface where div r_i = -sum_j V_j x_ij . grad_i W_ij (over
# fluid and walls, which count as volume) is below this share of the dimension (Lo & Shao 2002;
# Marrone et al. 2010 use the eigenvalue of the renormalisation matrix to the same end)
FREE_SURFACE_DIV_R_SHARE = 0.75


@jit
def at_free_surface(div_r, dim):
    """div r_i below 0.75 dim: particle i has a free surface within its kernel support."""
    return div_r < FREE_SURFACE_DIV_R_SHARE * dim


@jit
def shifting_pair_weight(w, w_dx):
    """1 + R (W_ij / W(dx))^n: the anti-pairing weight of the shifting gradient (n = 4)."""
    q = w / w_dx
    q2 = q * q
    return 1.0 + PAIRING_R * q2 * q2


@jit
def shifting_velocity(at_surface, near_surface, grad_c, weighted_grad, strength, cap):
    """-A h U sum_j [...] V_j grad W (strength = A h U), capped at `cap` = U. Near a free
    surface (a fluid neighbour at the surface) its component along the surface normal, the
    colour gradient grad C_i = sum_j V_j grad_i W_ij, is removed (Lind et al. 2012; Sun et
    al. 2017): the surface neither swells nor shrinks, and nobody is shifted out through it
    (unprojected, the rows under a still surface are lifted at the cap). A particle at the
    surface itself is not shifted: where the surface meets a wall its colour gradient also
    sees the wall, and its tangent would point into the wall or up along it."""
    if at_surface:
        return scale(0.0, weighted_grad)
    u = scale(-strength, weighted_grad)
    if near_surface:
        g2 = norm2(grad_c)
        if g2 > 0.0:
            u = axpy(u, -dot(u, grad_c) / g2, grad_c)
    return capped(u, cap)


def shifting_term(dim):
    """The weighted kernel-gradient sum over fluid and walls (walls count as volume: nobody is
    shifted into a wall), whether a fluid neighbour is at a free surface, and the shifting
    velocity added to u_i."""
    DIM = dim

    @inline
    def pair(q, own, prm, sums):
        s_t, near = sums
        if q.kind == FLUID and at_free_surface(q.div_r, DIM):
            near = 1.0
        return axpy(s_t, q.vol * shifting_pair_weight(q.w, prm.w_dx), q.grad), near

    @inline
    def mirror(q, own, prm, sums):
        s_t, near = sums
        if own.at_surface:
            near = 1.0
        return axpy(s_t, -own.vol * shifting_pair_weight(q.w, prm.w_dx), q.grad), near

    @inline
    def finish(own, prm, sums):
        u, s_t, near = sums
        return add(u, shifting_velocity(own.at_surface, near > 0.0, own.colour_grad, s_t, prm.shift_strength, prm.shift_cap))

    return Term("shifting", FLUID_AND_WALLS, mirror_own={"vol", "at_surface"}, finish_own={"at_surface", "colour_grad"},
                needs={"div_r", "vol", "w", "grad"},
                sums=("shift_sum", "near_surface"), pair=pair, mirror=mirror,
                reads=("drift", "shift_sum", "near_surface"), writes=("drift",), finish=finish)
