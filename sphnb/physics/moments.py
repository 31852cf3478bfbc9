"""The volume moments: the colour gradient, div r, the kernel's moment matrix and the velocity
gradient, one sum each over fluid and dummy-wall neighbours (docs/method.md, "Kernel
correction", "Free-surface flag", "Pair states"):

    g_i     = sum_j V_j grad_i W_ij                     (the colour gradient: CSF normals, shifting)
    div r_i = -sum_j V_j x_ij . grad_i W_ij              (the free-surface test; d in a full support)
    M_i     = -sum_j V_j x_ij (x) grad_i W_ij            -> B_i (physics.correction)
    H_i     = sum_j V_j (v_j - v_i) (x) grad_i W_ij       -> grad v_i = H_i B_i (fluid j only)

with V_j the geometric volume (a wall particle fills its tile). Seen from j each pair gives
the same products with x_ji = -x_ij and grad_j W_ji = -grad_i W_ij.
"""
from ..jit import inline
from ..options import FLUID
from ..terms import FLUID_AND_WALLS, Term
from ..vec import axpy, sub
from .correction import correction_matrix, outer2_axpy, outer_axpy, velocity_gradient


def colour_gradient_term():
    @inline
    def pair(q, own, prm, g):
        return axpy(g, q.vol * q.fw, q.d)

    @inline
    def mirror(q, own, prm, g):
        return axpy(g, -(own.vol * q.fw), q.d)

    return Term("colour gradient", FLUID_AND_WALLS, mirror_own={"vol"}, needs={"vol", "fw"}, sums=("colour_grad",), pair=pair,
                mirror=mirror)


def position_divergence_term():
    @inline
    def pair(q, own, prm, div_r):
        return div_r - q.vol * q.fw * q.r2

    @inline
    def mirror(q, own, prm, div_r):
        return div_r - own.vol * q.fw * q.r2

    return Term("div r", FLUID_AND_WALLS, mirror_own={"vol"}, needs={"vol", "fw"}, sums=("div_r",), pair=pair,
                mirror=mirror)


def kernel_correction_term(dim):
    """M_i, turned into B_i where the sums are complete (with div r_i, which the same pass sums)."""
    DIM = dim

    @inline
    def pair(q, own, prm, m):
        return outer_axpy(m, -(q.vol * q.fw), q.d)

    @inline
    def mirror(q, own, prm, m):
        return outer_axpy(m, -(own.vol * q.fw), q.d)

    @inline
    def finish(own, prm, sums):
        m, div_r = sums
        return correction_matrix(m, div_r, DIM)

    return Term("kernel correction", FLUID_AND_WALLS, mirror_own={"vol"}, needs={"vol", "fw"}, sums=("correction",),
                pair=pair, mirror=mirror, reads=("correction", "div_r"), writes=("correction",), finish=finish)


def velocity_gradient_term(dim):
    """H_i over fluid j (a wall neighbour by weight 0: a branch around the tuple update ran 4
    times slower), turned into grad v_i = H_i B_i with B_i from the same pass's sums. Listed
    before the other moments, so its finish reads M_i before the correction's finish turns it
    into B_i."""
    DIM = dim

    @inline
    def pair(q, own, prm, h):
        return outer2_axpy(h, q.vol * q.fw if q.kind == FLUID else 0.0, sub(q.v, own.v), q.d)

    @inline
    def mirror(q, own, prm, h):
        return outer2_axpy(h, own.vol * q.fw, sub(q.v, own.v), q.d)

    @inline
    def finish(own, prm, sums):
        h, m, div_r = sums
        return velocity_gradient(h, correction_matrix(m, div_r, DIM))

    return Term("velocity gradient", FLUID_AND_WALLS, own={"v"}, mirror_own={"vol"}, needs={"vol", "fw", "v"},
                sums=("grad_v",), pair=pair, mirror=mirror, reads=("grad_v", "correction", "div_r"),
                writes=("grad_v",), finish=finish)
