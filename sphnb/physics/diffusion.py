"""Density diffusion, delta-SPH (docs/method.md, "Density diffusion").

The continuity equation gains (Molteni & Colagrossi 2009; Antuono et al. 2010)

    D_i = delta h c0 sum_j V_j psi_ij . grad_i W_ij,
    psi_ij = 2 (rho_ji - rho^H_ji) x_ji / |x_ji|^2,   rho_ji = rho_j - rho_i, x_ji = x_j - x_i,

a Laplacian of the density that damps the high-frequency pressure noise of weakly
compressible SPH. rho^H_ji is the hydrostatic part of the density difference (Fourtakas
et al. 2019): without it the term drives a fluid at rest towards uniform density, which
at a free surface or a wall (where the sum is one-sided) slowly decompresses it.
The hydrostatic pressure difference is rho g . x_ji, and dp/drho = c^2 along the
equation of state, so rho^H_ji = rhobar g . x_ji / (c_i c_j), with the pair's mean density
and the geometric mean of its sound speeds (second-order accurate at the pair's midpoint;
with c0 in place of the local sound speed the error reaches 5 % of the difference in a
tank 0.4 m deep at c0 = 20 m/s, and a one-sided sum beside a wall does not cancel it). The sum is over fluid neighbours only: wall densities
are extrapolated from the fluid (physics.walls) and carry no information of their own.
"""
from ..jit import inline, term as jit
from ..terms import FLUID_ONLY, Term
from ..vec import dot
from .balance import gravity


@jit
def hydrostatic_density_difference(rho_bar, c_i, c_j, gravity_vector, x_ij):
    """rho^H_j - rho^H_i = rhobar g . x_ji / (c_i c_j) = -rhobar g . x_ij / (c_i c_j)
    (Fourtakas et al. 2019, linearised about the pair's own state)."""
    return -rho_bar * dot(gravity_vector, x_ij) / (c_i * c_j)


@jit
def density_diffusion_pair(rho_i, rho_j, rho_h_ji, vol_j, f_ij):
    """V_j psi_ij . grad_i W_ij without the factor delta h c0, with grad_i W_ij = F(r) x_ij:
    psi_ij . grad_i W_ij = 2 (rho_ji - rho^H_ji) (x_ji . x_ij) F / r^2 = -2 (rho_ji - rho^H_ji) F.
    Since F <= 0, a denser neighbour (rho_j > rho_i) raises rho_i."""
    return -2.0 * vol_j * f_ij * (rho_j - rho_i - rho_h_ji)


def density_diffusion_term(dim):
    """delta h c0 sum_j V_j psi_ij . grad_i W_ij over fluid neighbours, folded into the
    continuity sum s_i (the density rate is 2 rho_i s_i)."""
    DIM = dim

    @inline
    def hydrostatic(q, own, prm):
        return hydrostatic_density_difference(q.rho_bar, own.c, q.c, gravity(prm, DIM), q.d)

    @inline
    def pair(q, own, prm, s):
        rho_h = hydrostatic(q, own, prm)
        return s + (0.5 * prm.diffusion * own.inv_rho) * density_diffusion_pair(own.rho, q.rho, rho_h, q.vol, q.fw)

    @inline
    def mirror(q, own, prm, s):
        rho_h = hydrostatic(q, own, prm)
        return s + (0.5 * prm.diffusion / q.rho) * density_diffusion_pair(q.rho, own.rho, -rho_h, own.vol, q.fw)

    return Term("density diffusion", FLUID_ONLY, own={"c", "rho", "inv_rho"}, mirror_own={"vol"},
                needs={"rho_bar", "c", "rho", "vol", "fw"}, sums=("drho",), pair=pair, mirror=mirror)
