"""Declumping: a minimum-distance correction of the positions (docs/method.md, "Declumping").

Under tension, or at zero pressure in spray, nothing in the pair force keeps two particles
apart: the pressure term attracts under tension and every pair force vanishes with the
kernel gradient as r -> 0, so spray particles glue into pairs at a hundredth of a spacing.
Particles closer than 0.75 dx are moved apart with the extra position velocity

    du_i = -A h U sum_{j fluid, r_ij < 0.75 dx} [(W_ij / W(0.75 dx))^4 - 1] V_j grad_i W_ij,

capped at U. It is the anti-pairing part of delta-plus SPH's shifting (Sun et al. 2017)
restricted to pairs below the spacing, where it vanishes continuously: a lattice, a
compressed impact zone (1 % compression is 0.995 dx) and a free surface are left alone,
so, unlike full shifting, it runs at free surfaces too. It moves positions only (like
XSPH): mass and momentum are untouched. Monaghan's artificial stress, which repels only
under tension, was measured and left out: on the splash it took the smallest gap from
0.008 dx only to 0.023 dx, the glued pairs being at p = 0.
"""
from ..jit import inline, term as jit
from ..terms import FLUID_ONLY, Term
from ..vec import add, axpy, capped, scale

#: pairs closer than this share of the lattice spacing are pushed apart
DECLUMP_DISTANCE = 0.75


@jit
def declumping_weight(w, w_near):
    """(W_ij / W(0.75 dx))^4 - 1: zero at 0.75 dx, 2.5 at dx/2 for h = 1.3 dx."""
    q = w / w_near
    q2 = q * q
    return q2 * q2 - 1.0


@jit
def declumping_velocity(weighted_grad, strength, cap):
    """-A h U sum_j [...] V_j grad W (strength = A h U), capped at `cap` = U."""
    return capped(scale(-strength, weighted_grad), cap)


def declumping_term():
    """The weighted kernel-gradient sum over fluid neighbours closer than 0.75 dx, and the
    declumping velocity added to u_i."""

    @inline
    def pair(q, own, prm, s_d):
        if q.r2 < prm.declump_r2:
            return axpy(s_d, q.vol * declumping_weight(q.w, prm.w_declump), q.grad)
        return s_d

    @inline
    def mirror(q, own, prm, s_d):
        if q.r2 < prm.declump_r2:
            return axpy(s_d, -own.vol * declumping_weight(q.w, prm.w_declump), q.grad)
        return s_d

    @inline
    def finish(own, prm, sums):
        u, s_d = sums
        return add(u, declumping_velocity(s_d, prm.declump_strength, prm.shift_cap))

    return Term("declumping", FLUID_ONLY, mirror_own={"vol"}, needs={"vol", "w", "grad"}, sums=("declump_sum",), pair=pair,
                mirror=mirror, reads=("drift", "declump_sum"), writes=("drift",), finish=finish)
