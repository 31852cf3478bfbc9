"""Surface tension: the pairwise force with its calibration, and the continuum surface force
(docs/method.md, "Surface tension").

Pairwise (Tartakovsky & Meakin 2005). Each fluid pair closer than the range R exerts
    F_ij = s cos(3 pi r / (2R)) e_ij,
repulsive below R/3 and attractive between R/3 and R. It derives from the potential
    phi(r) = -s (2R/(3 pi)) (1 + sin(3 pi r/(2R))),   F = -phi'(r) e_ij.
Cutting a body along a line and pulling the halves apart costs -sum phi over the pairs
across the cut and creates two surfaces, so sigma = -(1/2A) sum_cut phi (A the cut's length
in 2-D, its area in 3-D). Averaged over the cut's position, and over cuts normal to each
lattice axis, on a lattice of number density n in d dimensions,
    sigma = s (n/4) sum_{j != 0} (1/d) sum_a |d_ja| (-phi(r_j)/s)       (lattice sum)
and in the continuum limit (the lattice sum's integral, n^2/2 int -phi(r) max(r_z, 0) dr)
    sigma = 0.04757 s n^2 R^4 in 2-D,  sigma = 0.04236 s n^2 R^5 in 3-D   (mean field).

Continuum surface force (Brackbill, Kothe & Zemach 1992, in the SPH form of Morris 2000
and Adami, Hu & Adams 2010), for one phase with a free surface:
    g_i = sum_j V_j grad_i W_ij                (colour gradient over fluid and dummy walls)
    m_i = -g_i / |g_i|                          (outward unit normal, valid where |g_i| > 0.1/h)
    kappa_i = (d - 1) sum_j V_j (m_j - m_i).grad_i W_ij / sum_j V_j |grad_i W_ij| |x_ij,t|^2 / r_ij
                                                (over fluid j with valid normals; x_ij,t the part
                                                 of x_ij along the surface, so a circle gives +1/R)
    a_i += f sigma kappa_i g_i / rho_i
Only the liquid side of the colour jump carries particles, so the colour gradient across
a free surface integrates to 0.49 of the jump (measured): the free-surface factor
f = 1.92 restores the full force (docs/method.md gives the measurements behind it).
"""
import math

import numpy as np

from ..jit import inline, term as jit
from ..options import FLUID, Calibration
from ..terms import FLUID_ONLY, Term
from ..vec import add, axpy, dot, norm2, scale, sub

MEAN_FIELD_2D = 0.04757  # int_0^1 q^2 u(q) dq, u = (2/3pi)(1 + sin(3 pi q/2))
MEAN_FIELD_3D = 0.04236  # (pi/2) int_0^1 q^3 u(q) dq

# CSF: a normal is valid where |g_i| > NORMAL_THRESHOLD / h
CSF_NORMAL_THRESHOLD = 0.1
# CSF: compensation of the missing outer half of the colour jump at a free surface
CSF_FREE_SURFACE_FACTOR = 1.92
# CSF: the surface-projected curvature normalisation needs this share of the isotropic one
CSF_MIN_TANGENTIAL = 0.1


# ------------------------------------------------------------------ pairwise force


def _cosine_polynomial(degree=18):
    """Coefficients in t = 2q - 1 of cos(1.5 pi q) on 0 <= q <= 1 (Chebyshev interpolation,
    maximum error 3e-15), split into even and odd parts in u = t^2, highest power first.
    A polynomial costs a few fused multiply-adds where a libm cosine cost several times
    more in the pair loop; the split halves the dependent chain."""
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
    """Magnitude of F_ij along e_ij: s cos(3 pi r / (2R)) for r < R, else 0."""
    if r >= range_r:
        return 0.0
    return strength * cos_three_half_pi(r / range_r)


@jit
def pair_surface_potential(r, range_r, strength):
    """phi(r) = -s (2R/(3 pi)) (1 + sin(3 pi r/(2R))) for r < R, else 0 (F = -dphi/dr)."""
    if r >= range_r:
        return 0.0
    return -strength * (2.0 * range_r / (3.0 * math.pi)) * (1.0 + math.sin(1.5 * math.pi * r / range_r))


def unit_potential(r, range_r):
    """-phi(r)/s >= 0 for r < R (NumPy)."""
    r = np.asarray(r, dtype=float)
    val = (2.0 * range_r / (3.0 * math.pi)) * (1.0 + np.sin(1.5 * math.pi * r / range_r))
    return np.where(r < range_r, val, 0.0)


def _norms(d):
    """|d| per row (np.hypot in 2-D, as before 3-D existed, so 2-D sums keep their last bit)."""
    return np.hypot(d[:, 0], d[:, 1]) if d.shape[1] == 2 else np.linalg.norm(d, axis=1)


def lattice_offsets(kind, spacing, reach):
    """Offsets from one particle to all others within `reach` on the lattice (2-D or 3-D, from
    the lattice kind)."""
    dim = kind.dimension
    k = int(math.ceil(reach / spacing)) + 1
    grids = np.meshgrid(*[np.arange(-k, k + 1)] * dim, indexing="ij")
    pts = [np.column_stack([g.ravel() for g in grids]) * spacing]
    if kind.centred:
        pts.append(pts[0] + 0.5 * spacing)
    p = np.concatenate(pts)
    r = _norms(p)
    keep = (r > 1e-12 * spacing) & (r < reach)
    return p[keep]


def sigma_per_strength_lattice(kind, spacing, number_density, range_r):
    """sigma/s from the lattice sum across a flat cut."""
    d = lattice_offsets(kind, spacing, range_r)
    r = _norms(d)
    lever = np.mean(np.abs(d), axis=1)
    return 0.25 * number_density * float(np.sum(lever * unit_potential(r, range_r)))


def sigma_per_strength_mean_field(number_density, range_r, dim=2):
    """sigma/s = 0.04757 n^2 R^4 (2-D) or 0.04236 n^2 R^5 (3-D), the continuum estimate."""
    nr2 = number_density * range_r * range_r  # products overflow to inf, powers raise
    if dim == 3:
        return MEAN_FIELD_3D * nr2 * nr2 * range_r
    return MEAN_FIELD_2D * nr2 * nr2


def pair_force_values(r, range_r, strength):
    """F(r) = s cos(3 pi r / (2R)) for r < R, else 0, along e_ij, F > 0 repulsive (NumPy)."""
    r = np.asarray(r, dtype=float)
    return np.where(r < range_r, strength * np.cos(1.5 * math.pi * r / range_r), 0.0)


def pair_bulk_pressure(strength, lattice_kind, spacing, particle_area, range_r):
    """The pair force's share of the mechanical pressure inside a body on the lattice:
    P = (n / 2d) sum_j r_j F(r_j), n = 1 / particle area (volume in 3-D) (the virial;
    docs/method.md, "Starting at rest in equilibrium"). Negative: the pairs pull the bulk
    together, and a droplet at rest needs an equation-of-state pressure of sigma (d - 1) / R - P.
    On the 2-D square lattice at h = 1.5 dx, P = -12.1 sigma / R_range at R_range = h and
    -6.3 sigma / R_range at 2h."""
    d = lattice_offsets(lattice_kind, spacing, range_r)
    r = _norms(d)
    dim = lattice_kind.dimension
    return float(np.sum(r * pair_force_values(r, range_r, strength))) / (2.0 * dim * particle_area)


def pair_strength(sigma, calibration, lattice_kind, spacing, particle_area, range_r):
    """The pair strength s (force per pair; per unit depth in 2-D) that gives sigma."""
    if sigma == 0.0:
        return 0.0
    n = 1.0 / particle_area
    if calibration == Calibration.MEAN_FIELD:
        per_s = sigma_per_strength_mean_field(n, range_r, lattice_kind.dimension)
    else:
        per_s = sigma_per_strength_lattice(lattice_kind, spacing, n, range_r)
    if not per_s > 0.0:
        raise ValueError("the surface-tension range holds no lattice neighbours: raise "
                         "physics.surface_tension_range")
    return sigma / per_s


# ------------------------------------------------------------------ continuum surface force


def csf_applied_sigma(sigma):
    """The surface tension the CSF force actually applies at a free surface: f sigma."""
    return CSF_FREE_SURFACE_FACTOR * sigma


@jit
def csf_curvature(num, den, den_tangential, dim):
    """kappa_i from the sums of the module docstring: the surface-projected normalisation
    where enough weight lies along the surface, the isotropic one d sum / sum V r |grad W|
    (Adami, Hu & Adams 2010) where the neighbours lie along the normal only."""
    if den_tangential > CSF_MIN_TANGENTIAL * den:
        return (dim - 1.0) * num / den_tangential
    if den > 0.0:
        return dim * num / den
    return 0.0


# ------------------------------------------------------------------ term records


def pairwise_force_term():
    """sum_j F_ij over fluid j within the range R, a force per unit depth in 2-D; it enters
    dv_i/dt as 1/m_i of the sum, after gravity."""

    @inline
    def within(r2, prm):
        return r2 < prm.pair_range * prm.pair_range

    @inline
    def pair(q, own, prm, f):
        return axpy(f, pair_surface_force(q.r, prm.pair_range, prm.pair_strength) / q.r, q.d)

    @inline
    def mirror(q, own, prm, f):
        return axpy(f, -pair_surface_force(q.r, prm.pair_range, prm.pair_strength) / q.r, q.d)

    @inline
    def finish(own, prm, sums):
        a, f = sums
        return add(a, scale(1.0 / own.m, f))

    return Term("pairwise surface tension", FLUID_ONLY, finish_own={"m"}, needs={"r"}, sums=("pair_force",), pair=pair,
                mirror=mirror, reads=("accel", "pair_force"), writes=("accel",), finish=finish, within=within)


def pair_potential_term():
    """Half of phi(r_ij) per fluid pair (each pair is visited from both sides): a particle's
    share of the pairwise surface energy."""

    @inline
    def pair(q, own, prm, e):
        return e + 0.5 * pair_surface_potential(q.r, prm.pair_range, prm.pair_strength)

    return Term("pairwise surface energy", FLUID_ONLY, needs={"r"}, sums=("energy",), pair=pair)


@inline
def has_valid_normal(kind, g, prm):
    """j is fluid and its colour gradient is long enough for a normal, |g_j| > 0.1 / h: the
    neighbours the curvature sums take."""
    g_min = CSF_NORMAL_THRESHOLD / prm.h
    gj2 = norm2(g)
    return kind == FLUID and gj2 > g_min * g_min


def csf_term(dim):
    """The curvature sums over fluid neighbours with valid normals (the pass takes no others:
    `has_valid_normal`), and the continuum surface force csf_sigma kappa_i g_i / rho_i
    added to the acceleration."""
    DIM = dim

    @inline
    def pair(q, own, prm, sums):
        num, den, den_t = sums
        fw = q.m / q.rho * q.fw  # V_j of fluid j
        xn = dot(own.normal, q.d)
        num += fw * dot(sub(q.normal, own.normal), q.d)
        den -= fw * q.r2  # V_j r |grad W| (F <= 0)
        den_t -= fw * (q.r2 - xn * xn)  # the same with x_ij projected on the surface
        return num, den, den_t

    @inline
    def finish(own, prm, sums):
        num, den, den_t = sums
        return scale(prm.csf_sigma * csf_curvature(num, den, den_t, float(DIM)) / own.rho, own.g)

    return Term("continuum surface force", FLUID_ONLY, own={"g", "normal"}, finish_own={"g", "rho"},
                needs={"normal", "m", "rho", "fw"}, sums=("csf_num", "csf_den", "csf_den_t"), pair=pair,
                reads=("csf_num", "csf_den", "csf_den_t"), writes=("accel",), finish=finish)
