"""The continuum surface force (Brackbill, Kothe & Zemach 1992, in the SPH form of Morris 2000
and Adami, Hu & Adams 2010; docs/method.md, "Surface tension"), for one phase with a free
surface:

    g_i = sum_j V_j grad_i W_ij                (colour gradient over fluid and dummy walls)
    m_i = -g_i / |g_i|                          (outward unit normal, valid where |g_i| > 0.1/h)
    kappa_i = (d - 1) sum_j V_j (m_j - m_i).grad_i W_ij / sum_j V_j |grad_i W_ij| |x_ij,t|^2 / r_ij
                                                (over fluid j with valid normals; x_ij,t the part
                                                 of x_ij along the surface, so a circle gives +1/R)
    a_i += f sigma kappa_i g_i / rho_i

Only the liquid side of the colour jump carries particles, so the colour gradient across
a free surface integrates to 0.49 of the jump (measured): the free-surface factor
f = 1.92 restores the full force (docs/method.md gives the measurements behind it).

`CSF` is the model object (physics.surface_tension.SurfaceTension): a pass of its own after
the momentum pass, the colour-function surface energy and the capillary step limit.
"""
import numpy as np

from ..jit import inline, term as jit
from ..options import FLUID, SurfaceTensionModel
from ..terms import FLUID_ONLY, VECTOR, Channel, Output, PassSpec, SCALAR, Term
from ..vec import dot, load, norm2, scale, sub
from .surface_tension import SurfaceTension

# a normal is valid where |g_i| > NORMAL_THRESHOLD / h
CSF_NORMAL_THRESHOLD = 0.1
# compensation of the missing outer half of the colour jump at a free surface
CSF_FREE_SURFACE_FACTOR = 1.92
# the surface-projected curvature normalisation needs this share of the isotropic one
CSF_MIN_TANGENTIAL = 0.1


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


@inline
def has_valid_normal(kind, colour_grad, prm):
    """j is fluid and its colour gradient is long enough for a normal, |g_j| > 0.1 / h: the
    neighbours the curvature sums take."""
    g_min = CSF_NORMAL_THRESHOLD / prm.h
    gj2 = norm2(colour_grad)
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
        return scale(prm.csf_sigma * csf_curvature(num, den, den_t, float(DIM)) / own.rho, own.colour_grad)

    return Term("continuum surface force", FLUID_ONLY, own={"colour_grad", "normal"}, finish_own={"colour_grad", "rho"},
                needs={"normal", "m", "rho", "fw"}, sums=("csf_num", "csf_den", "csf_den_t"), pair=pair,
                reads=("csf_num", "csf_den", "csf_den_t"), writes=("accel",), finish=finish)


def csf_pass(dim, present):
    """The pass that adds the force: over fluid particles with a valid normal, into dv/dt."""
    DIM = dim

    @inline
    def has_normal(i, S, prm):
        g_min = CSF_NORMAL_THRESHOLD / prm.h
        return S.kind[i] == FLUID and norm2(load(S.moments, i, DIM)) > g_min * g_min

    channels = (Channel("csf_num", SCALAR), Channel("csf_den"), Channel("csf_den_t"), Channel("accel", VECTOR))
    return PassSpec("surface_force", has_normal, channels, (Output("accel", 0, add=True),), (csf_term(dim),),
                    present=present, accepts=has_valid_normal)


# ------------------------------------------------------------------ the model


class ContinuumSurfaceForce(SurfaceTension):
    """The force f sigma kappa_i g_i / rho_i from the curvature of the colour gradient's normals."""

    choice = SurfaceTensionModel.CSF
    needs_moments = True

    def applied_sigma(self, sigma):
        return csf_applied_sigma(sigma)

    def params(self, case, strength):
        return {"pair_strength": 0.0, "pair_range": float(case.physics.surface_tension_range * case.h),
                "csf_sigma": float(csf_applied_sigma(case.physics.surface_tension))}

    def force_pass(self, dim, present):
        return csf_pass(dim, present)

    def surface_energy(self, state, prm, passes, grid):
        """sigma sum_i V_i |g_i| (prm.csf_sigma holds f sigma; the one-sided colour gradient
        integrates to about 1/f of the interface length)."""
        return prm.csf_sigma / CSF_FREE_SURFACE_FACTOR * surface_length(state, prm, passes, grid)

    def describe(self, case, strength):
        ph = case.physics
        return (f"sigma = {ph.surface_tension:g} N/m, {ph.surface_tension_model} "
                f"(applies {self.applied_sigma(ph.surface_tension):.6g} N/m with its free-surface factor)")


def surface_length(state, prm, passes, grid):
    """An estimate of the free-surface length (area in 3-D): f sum_i V_i |g_i| over the fluid."""
    g, _ = passes.colour_gradient(state, prm, grid)
    fluid = state.kind == FLUID
    vol = state.m[fluid] / state.rho[fluid]
    return CSF_FREE_SURFACE_FACTOR * float(np.sum(vol * np.linalg.norm(g[fluid], axis=1)))


CSF = ContinuumSurfaceForce()
