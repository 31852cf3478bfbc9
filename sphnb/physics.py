"""Point-wise and pair-wise physical terms, one small function each.

Every function here is a formula from ../shared/docs/physics.md (section named
in each docstring), written so that it can be checked line by line. The fused
neighbour loops in `passes.py` call these with `inline="always"`, so naming a
term costs nothing at run time.
"""
import math

import numba as nb
import numpy as np

jit = nb.njit(inline="always", cache=True, error_model="numpy")

# ---------------------------------------------------------------- equation of state


@jit
def tait_pressure(rho, rho0, b, gamma):
    """Tait: p = B((rho/rho0)^gamma - 1), B = rho0 c0^2 / gamma.

    gamma = 7 (water, the default) takes four multiplications instead of a pow
    call, which made the equation-of-state pass several times slower."""
    x = rho / rho0
    if gamma == 7.0:
        x2 = x * x
        return b * (x2 * x2 * x2 * x - 1.0)
    return b * (x ** gamma - 1.0)


@jit
def tait_density(p, rho0, b, gamma):
    """Inverse of the Tait equation: rho = rho0 (1 + p/B)^(1/gamma)."""
    return rho0 * (1.0 + p / b) ** (1.0 / gamma)


@jit
def tait_sound_speed(rho, rho0, c0, gamma):
    """c = c0 (rho/rho0)^((gamma - 1)/2); a cube for gamma = 7."""
    x = rho / rho0
    if gamma == 7.0:
        return c0 * x * x * x
    return c0 * x ** (0.5 * (gamma - 1.0))


@jit
def tait_elastic_energy(rho, rho0, b, gamma):
    """Elastic energy per unit mass, e(rho) = int_rho0^rho p/rho'^2 drho' for the Tait EOS.

    e = B [ (rho^(gamma-1)/rho0^gamma - 1/rho0)/(gamma - 1) + 1/rho - 1/rho0 ],
    zero at rho0 and positive on both sides (it is the EOS's stored work).
    """
    return b * (((rho / rho0) ** (gamma - 1.0) - 1.0) / (rho0 * (gamma - 1.0)) + 1.0 / rho - 1.0 / rho0)


def hydrostatic_density(depth, rho0, b, gamma, g):
    """rho(y) = rho0 (1 + rho0 g (H - y)/B)^(1/gamma) for depth H - y below the free surface."""
    return rho0 * (1.0 + rho0 * g * depth / b) ** (1.0 / gamma)


# ---------------------------------------------------------------- Riemann solvers
# A 1-D problem along n = -e_ij (from i to j): i is the left state, j the right.
# U_L = v_i . n, U_R = v_j . n; U_L - U_R > 0 means the pair is approaching.


@jit
def riemann_acoustic(u_l, u_r, p_l, p_r, z_l, z_r):
    """Plain acoustic (linearised) Riemann solver (Parshikov & Medin 2002).

    u* = (Z_L U_L + Z_R U_R + p_L - p_R) / (Z_L + Z_R)
    p* = (Z_R p_L + Z_L p_R + Z_L Z_R (U_L - U_R)) / (Z_L + Z_R)
    Returns (p*, u*).
    """
    inv = 1.0 / (z_l + z_r)
    u_star = (z_l * u_l + z_r * u_r + p_l - p_r) * inv
    p_star = (z_r * p_l + z_l * p_r + z_l * z_r * (u_l - u_r)) * inv
    return p_star, u_star


@jit
def riemann_limited(u_l, u_r, p_l, p_r, rho_bar, c_bar):
    """Low-dissipation acoustic Riemann solver (Zhang, Hu & Adams 2017).

    p* = (p_L + p_R)/2 + rhobar beta (U_L - U_R)/2,  beta = min(3 max(U_L - U_R, 0), cbar)
    u* = (U_L + U_R)/2 + (p_L - p_R) / (2 rhobar cbar)
    No dissipation under expansion; at most the full acoustic value under compression.
    Returns (p*, u*).
    """
    du = u_l - u_r
    beta = min(3.0 * max(du, 0.0), c_bar)
    p_star = 0.5 * (p_l + p_r) + 0.5 * rho_bar * beta * du
    u_star = 0.5 * (u_l + u_r) + (p_l - p_r) / (2.0 * rho_bar * c_bar)
    return p_star, u_star


# ---------------------------------------------------------------- dissipation


@jit
def monaghan_viscosity(vx_dot_x, r2, h, c_bar, rho_bar, alpha, beta):
    """Artificial viscosity Pi_ij (Monaghan 1992), zero for separating pairs.

    mu = h v_ij.x_ij / (r^2 + 0.01 h^2); Pi = (-alpha cbar mu + beta mu^2) / rhobar.
    """
    if vx_dot_x >= 0.0:
        return 0.0
    mu = h * vx_dot_x / (r2 + 0.01 * h * h)
    return (-alpha * c_bar * mu + beta * mu * mu) / rho_bar


@jit
def morris_viscosity_factor(m_j, mu_i, mu_j, rho_i, rho_j, x_dot_gradw, r2, h):
    """Laminar viscosity (Morris, Fox & Zhu 1997): dv_i/dt += factor * v_ij with

    factor = m_j (mu_i + mu_j)/(rho_i rho_j) (x_ij . grad_i W_ij)/(r^2 + 0.01 h^2).
    """
    return m_j * (mu_i + mu_j) / (rho_i * rho_j) * x_dot_gradw / (r2 + 0.01 * h * h)


# ---------------------------------------------------------------- surface tension


def _cosine_polynomial(degree=18):
    """Coefficients in t = 2q - 1 of cos(1.5 pi q) on 0 <= q <= 1 (Chebyshev
    interpolation; max error 3e-15), split into even and odd parts in u = t^2,
    highest power first. A polynomial costs a few fused multiply-adds where a
    libm cosine cost several times more in the pair loop (performance.md); the
    even/odd split halves the length of the dependent multiply-add chain."""
    cheb = np.polynomial.chebyshev.chebinterpolate(lambda t: np.cos(0.75 * np.pi * (t + 1.0)), degree)
    mono = np.polynomial.chebyshev.cheb2poly(cheb)
    even = tuple(float(c) for c in mono[0::2][::-1])
    odd = tuple(float(c) for c in mono[1::2][::-1])
    return even, odd


_COS_EVEN, _COS_ODD = _cosine_polynomial()


@jit
def cos_three_half_pi(q):
    """cos(1.5 pi q) for 0 <= q <= 1: E(t^2) + t O(t^2) by Horner's rule, t = 2q - 1."""
    t = 2.0 * q - 1.0
    u = t * t
    e = 0.0
    for c in _COS_EVEN:
        e = e * u + c
    o = 0.0
    for c in _COS_ODD:
        o = o * u + c
    return e + t * o


@jit
def pair_surface_force(r, range_r, strength):
    """Magnitude of the pairwise force along e_ij (Tartakovsky & Meakin 2005).

    F_ij = s cos(3 pi r / (2R)) e_ij for r <= R: repulsive below R/3, attractive
    between R/3 and R (physics.md corrects the paper's printed argument).
    """
    if r >= range_r:
        return 0.0
    return strength * cos_three_half_pi(r / range_r)


def pair_surface_potential(r, range_r, strength):
    """phi(r) = int_r^R F dr' = -s (2R/3pi) (1 + sin(3 pi r/(2R))), so that F = -dphi/dr."""
    if r >= range_r:
        return 0.0
    return -strength * (2.0 * range_r / (3.0 * math.pi)) * (1.0 + math.sin(1.5 * math.pi * r / range_r))


# ---------------------------------------------------------------- particle shifting

# Sun, Colagrossi, Marrone & Zhang (2017), the delta-plus SPH shifting:
#   dr_i = -C Ma (2h)^2 sum_j [1 + R (W_ij / W(dx))^n] grad_i W_ij V_j,   R = 0.2, n = 4,
# with C the Courant number. With dt = C h / c0 and Ma = U / c0 the shift per step
# is dt times the velocity -4 U h sum_j [...] (A = 4 below): it scales with the
# flow's speed everywhere, not with the local |v_i| (Skillen et al. 2013), which
# would leave the stagnation points, where Taylor-Green's lattice tears, unshifted.
SHIFT_PAIRING_R = 0.2
SHIFT_PAIRING_N = 4


@jit
def shifting_pair_weight(w, w_dx):
    """1 + R (W_ij / W(dx))^n: the anti-pairing weight of the shifting gradient."""
    q = w / w_dx
    q2 = q * q
    return 1.0 + SHIFT_PAIRING_R * q2 * q2


# ---------------------------------------------------------------- repulsive boundary particles


@jit
def lennard_jones_wall(r, r0, strength):
    """Monaghan-style repulsive boundary force per unit mass divided by r (Liu & Liu 2003).

    PB_ij = D ((r0/r)^12 - (r0/r)^4) x_ij / r^2 for r < r0, else 0; returns the
    factor multiplying x_ij.
    """
    if r >= r0:
        return 0.0
    q = r0 / r
    q2 = q * q
    q4 = q2 * q2
    return strength * (q4 * q4 * q4 - q4) / (r * r)
