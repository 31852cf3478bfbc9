"""The paper's pairwise surface tension (Tartakovsky & Meakin 2005; docs/method.md, "Surface
tension"), with its calibration.

Each fluid pair closer than the range R exerts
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

`PAIRWISE` is the model object (physics.surface_tension.SurfaceTension): the pair force in
the momentum pass, the pair potential as its surface energy, the cohesion pressure a body at
rest starts with, and the pair-stiffness step limit.
"""
import math

import numpy as np

from ..jit import inline, term as jit
from ..options import Calibration, SurfaceTensionModel
from ..terms import FLUID_ONLY, Term
from ..vec import add, axpy, scale
from .surface_tension import SurfaceTension
from .timestep import pair_stiffness_limit

MEAN_FIELD_2D = 0.04757  # int_0^1 q^2 u(q) dq, u = (2/3pi)(1 + sin(3 pi q/2))
MEAN_FIELD_3D = 0.04236  # (pi/2) int_0^1 q^3 u(q) dq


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
    """|d| per row (np.hypot in 2-D, whose rounding the 2-D lattice sums were calibrated with)."""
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


# ------------------------------------------------------------------ the model


def pair_range(case):
    """The range R of the pair force (m)."""
    return case.physics.surface_tension_range * case.h


# Below this many nearest spacings the pair force's rest distance R/3 (where F changes sign,
# the pair potential's minimum) pulls neighbours together: free droplets (sigma = 1 N/m,
# c0 = 10 m/s, no viscosity, 1 s) with rest distances of 0.43, 0.50 and 0.61 (the paper's
# splash lattice and R = h) clumped (smallest gaps 0.17 to 0.29, kinetic energy 2.7 to 11 times
# sigma times the perimeter); from 0.75 they kept their gaps at 0.61 to 0.86 and their kinetic
# energy below 0.03 times (benchmarks/pairwise_slab.py; docs/validation.md, "Flat slab").
CLUMPING_REST = 0.7


def rest_distance(case):
    """R/3: the pair distance at which F(r) = s cos(3 pi r / (2R)) changes sign (m)."""
    return pair_range(case) / 3.0


class Pairwise(SurfaceTension):
    """The paper's pair force, calibrated to sigma on the case's lattice."""

    choice = SurfaceTensionModel.PAIRWISE

    def strength(self, case):
        ph = case.physics
        return pair_strength(ph.surface_tension, ph.surface_tension_calibration, case.lattice.kind,
                             case.lattice.spacing, case.particle_area, pair_range(case))

    def params(self, case, strength):
        return {"pair_strength": float(strength), "pair_range": float(pair_range(case)), "csf_sigma": 0.0}

    def time_step_limits(self, case, fluid_mass, strength):
        return {**super().time_step_limits(case, fluid_mass, strength),
                "pair stiffness": pair_stiffness_limit(strength, pair_range(case), case.particle_area, fluid_mass,
                                                       case.dimension)}

    def cohesion_pressure(self, case):
        """minus the pairs' share of the bulk pressure (pair_bulk_pressure; docs/method.md,
        "Starting at rest in equilibrium"): started at rho0, a pairwise body has nothing to hold
        its cohesion, contracts and rings."""
        if case.physics.surface_tension <= 0.0:
            return 0.0
        return -pair_bulk_pressure(self.strength(case), case.lattice.kind, case.lattice.spacing, case.particle_area,
                                   pair_range(case))

    def momentum_terms(self, dim):
        return [pairwise_force_term()]

    def surface_energy(self, state, prm, passes, grid):
        """The sum of phi(r_ij) over the fluid pairs (its bulk part is large and negative: only
        its changes matter)."""
        return float(np.sum(passes.per_particle("pair_potential", state, prm, grid)))

    def virial_pressure(self, x, rho, m, core, case, strength):
        """The pair force's share of the mechanical pressure at the particles in `core`:
        P_i = (rho_i / m_i) (1 / 2d) sum_j r_ij F(r_ij)."""
        r_range = pair_range(case)
        out = []
        for i in np.flatnonzero(core):
            r = np.linalg.norm(x - x[i], axis=1)
            near = (r > 0) & (r < r_range)
            virial = np.sum(r[near] * pair_force_values(r[near], r_range, strength))
            out.append(rho[i] / m[i] * virial / (2.0 * case.dimension))
        return np.asarray(out)

    def describe(self, case, strength):
        ph = case.physics
        text = (f"sigma = {ph.surface_tension:g} N/m, pairwise, range {ph.surface_tension_range:g} h "
                f"-> pair strength s = {strength:.6g} ({ph.surface_tension_calibration})")
        rest = rest_distance(case) / case.nearest_spacing
        if rest < CLUMPING_REST:
            text += (f"; pairs rest at R/3 = {rest:.2f} dx, closer than the lattice: a free body clumps "
                     f"(physics.surface_tension_range >= {CLUMPING_REST * 3.0 * case.nearest_spacing / case.h:.2f} "
                     f"keeps it apart)")
        return text


PAIRWISE = Pairwise()
