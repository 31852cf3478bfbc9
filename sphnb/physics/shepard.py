"""Shepard-corrected density summation (docs/method.md, "XSPH and Shepard"; the paper's (9), (10)).

rho_i = sum_j m_j W_ij / sum_j V_j W_ij over fluid and dummy-wall particles, i itself
included (Colagrossi & Landrini 2003); applied every few steps it re-initialises the
continuity density."""
from ..jit import inline, term as jit
from ..terms import FLUID_AND_WALLS, Term


@jit
def shepard_terms(m_j, rho_j, w):
    """(m_j W_ij, V_j W_ij): one neighbour's share of the numerator and denominator."""
    return m_j * w, m_j / rho_j * w


def shepard_density_term():
    """The corrected density, from i itself (W(0)) and its neighbours."""

    @inline
    def start(own, prm):
        return shepard_terms(own.m, own.rho, prm.w0)

    @inline
    def pair(q, own, prm, sums):
        num, den = shepard_terms(q.m, q.rho, q.w)
        return sums[0] + num, sums[1] + den

    @inline
    def finish(own, prm, sums):
        return sums[0] / sums[1]

    return Term("Shepard density", FLUID_AND_WALLS, own={"m", "rho"}, needs={"m", "rho", "w"},
                sums=("shepard_mass", "shepard_volume"), start=start, pair=pair,
                reads=("shepard_mass", "shepard_volume"), writes=("rho",), finish=finish)
