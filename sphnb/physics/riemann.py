"""Pair interface states: acoustic Riemann solvers and classic averages (docs/method.md, "Pair states").

Each pair poses a 1-D problem along n = -e_ij (from i to j): i is the left state, j the
right one; U_L = v_i . n, U_R = v_j . n, and U_L - U_R > 0 means the pair approaches.
The solvers return the interface pressure p* and normal velocity u*; the interface
velocity is the density-weighted pair average with its normal part replaced by u*.
"""

from ..vec import axpy, dot, scale, add
from .correction import matvec

from ..jit import term as jit


@jit
def riemann_acoustic(u_l, u_r, p_l, p_r, z_l, z_r):
    """Plain acoustic (linearised) Riemann solver (Parshikov & Medin 2002), Z = rho c:

    u* = (Z_L U_L + Z_R U_R + p_L - p_R) / (Z_L + Z_R)
    p* = (Z_R p_L + Z_L p_R + Z_L Z_R (U_L - U_R)) / (Z_L + Z_R).   Returns (p*, u*)."""
    inv = 1.0 / (z_l + z_r)
    u_star = (z_l * u_l + z_r * u_r + p_l - p_r) * inv
    p_star = (z_r * p_l + z_l * p_r + z_l * z_r * (u_l - u_r)) * inv
    return p_star, u_star


@jit
def mean_interface_speed(u_l, u_r, p_l, p_r, rho_bar, c_bar):
    """u* = (U_L + U_R)/2 + (p_L - p_R) / (2 rhobar cbar): the plain solver's u* with the two
    impedances replaced by their mean (riemann-limited and riemann-reconstructed)."""
    return 0.5 * (u_l + u_r) + (p_l - p_r) / (2.0 * rho_bar * c_bar)


@jit
def riemann_limited(u_l, u_r, p_l, p_r, rho_bar, c_bar):
    """Low-dissipation acoustic Riemann solver (Zhang, Hu & Adams 2017):

    p* = (p_L + p_R)/2 + rhobar beta (U_L - U_R)/2,  beta = min(3 max(U_L - U_R, 0), cbar)
    u* = (U_L + U_R)/2 + (p_L - p_R) / (2 rhobar cbar)
    No dissipation under expansion, at most the acoustic value under compression.
    Returns (p*, u*)."""
    du = u_l - u_r
    beta = min(3.0 * max(du, 0.0), c_bar)
    p_star = 0.5 * (p_l + p_r) + 0.5 * rho_bar * beta * du
    return p_star, mean_interface_speed(u_l, u_r, p_l, p_r, rho_bar, c_bar)


@jit
def reconstructed_jump(du, r, e, grad_v_i, grad_v_j):
    """U_L - U_R with both states reconstructed linearly to the pair's midpoint, limited.

    With the velocity gradients G (physics.correction.velocity_gradient) and x_mid - x_i =
    -(r/2) e_ij: U_L = -v_i.e + (r/2) e.G_i e, U_R = -v_j.e - (r/2) e.G_j e, so
        du_rec = du + (r/2) e.(G_i + G_j) e,        du = U_L - U_R of the raw states,
    which is zero for any linear velocity field. Limited like minmod: 0 where du_rec and du
    disagree in sign, else the smaller of the two in magnitude (it never exceeds du)."""
    du_rec = du + 0.5 * r * dot(e, add(matvec(grad_v_i, e), matvec(grad_v_j, e)))
    if du_rec * du <= 0.0:
        return 0.0
    if abs(du_rec) < abs(du):
        return du_rec
    return du


@jit
def riemann_reconstructed(u_l, u_r, p_l, p_r, du_lim, rho_bar, c_bar):
    """Acoustic Riemann solver on reconstructed states (MUSCL-type, van Leer 1979; in SPH Vila 1999):

    p* = (p_L + p_R)/2 + rhobar cbar du_lim / 2,   u* = (U_L + U_R)/2 + (p_L - p_R) / (2 rhobar cbar)
    du_lim from `reconstructed_jump`: the plain solver's dissipation (both signs, the full
    acoustic impedance) on the part of the velocity jump a linear field does not explain;
    smooth flow sees almost none, particle-scale noise all of it. The passes use it where both
    particles have a full support, and the limited solver elsewhere. Returns (p*, u*)."""
    p_star = 0.5 * (p_l + p_r) + 0.5 * rho_bar * c_bar * du_lim
    return p_star, mean_interface_speed(u_l, u_r, p_l, p_r, rho_bar, c_bar)


@jit
def hydrostatic_half_difference(rho_bar, gravity_vector, x_ij):
    """(1/2) rhobar g . x_ij: half the hydrostatic part of p_i - p_j.

    The u* of both solvers carries (p_L - p_R)/(2 rhobar cbar), a density diffusion; on
    the hydrostatic part it slowly decompresses a fluid at rest (a pool's surface rose
    1.5 cm/s). Passing p_i - this and p_j + this leaves (p_L + p_R)/2 unchanged and
    removes it (the hydrostatic correction of delta-SPH, Antuono et al. 2012)."""
    return 0.5 * rho_bar * dot(gravity_vector, x_ij)


@jit
def interface_velocity(v_i, v_j, rho_i, rho_j, e_ij, u_star):
    """v*_ij = vbar + (u* - vbar . n) n with n = -e_ij and vbar = (rho_i v_i + rho_j v_j)/(rho_i + rho_j)."""
    w_i = rho_i / (rho_i + rho_j)
    v_bar = add(scale(w_i, v_i), scale(1.0 - w_i, v_j))
    return axpy(v_bar, -(u_star + dot(v_bar, e_ij)), e_ij)
