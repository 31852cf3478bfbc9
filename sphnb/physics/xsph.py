"""XSPH velocity smoothing (Monaghan 1989; docs/method.md, "XSPH and Shepard").

dx_i/dt = v_i + eps sum_j (m_j / rhobar_ij) (v_j - v_i) W_ij over fluid neighbours j."""
from ..jit import inline, term as jit
from ..terms import FLUID_ONLY, Term
from ..vec import axpy, scale, sub


@jit
def xsph_weight(m_j, rho_bar, w):
    """m_j / rhobar_ij W_ij: the weight of v_j - v_i in the XSPH sum."""
    return m_j / rho_bar * w


def xsph_term():
    """The XSPH sum over fluid neighbours (v_pair is v_j for fluid j), and eps times it as the
    start of the particle's
    position-correction velocity u_i (which shifting and declumping add to)."""

    @inline
    def pair(q, own, prm, xs):
        return axpy(xs, xsph_weight(q.m, q.rho_bar, q.w), sub(q.v_pair, own.v))

    @inline
    def mirror(q, own, prm, xs):
        return axpy(xs, xsph_weight(own.m, q.rho_bar, q.w), sub(own.v, q.v_pair))

    @inline
    def finish(own, prm, xs):
        return scale(prm.xsph, xs)

    return Term("XSPH", FLUID_ONLY, own={"v"}, mirror_own={"m"}, needs={"m", "rho_bar", "w", "v_pair"}, sums=("xsph_sum",),
                pair=pair, mirror=mirror, reads=("xsph_sum",), writes=("drift",), finish=finish)
