"""The continuum surface force (Brackbill, Kothe & Zemach 1992) in a form consistent with the
SPH pressure force at a free surface (docs/method.md, "Surface tension").

The pressure force -sum_j V_j (p_i + p_j) grad_i W_ij / rho_i of a body at the uniform
pressure P is -2 P g_i / rho_i, with g_i = sum_j V_j grad_i W_ij the colour gradient over
fluid and dummy walls. The surface force

    a_i += 2 sigma kappa_i g_i / rho_i                                         (CSF)

with the same g_i therefore holds a body at rest at P = sigma kappa, whatever the particle
arrangement (Colagrossi, Antuono & Le Touze 2009: the symmetric form carries p = 0 at a
free surface; the force moves that condition to p = sigma kappa). What is left of the
Laplace error is the curvature's, taken in four passes over the fluid:

    g_i      the moments pass's colour gradient
    s_i    = sum_j V_j W_ij g_j / sum_j V_j W_ij        (fluid j and i itself: normals
                                                       smoothed once before normalising)
    n_i    = -s_i / |s_i|,  w_i = S((|s_i| h - a) / (b - a))
                                                      (S the C2 smoothstep: a smooth
                                                       surface weight, no cut-off)
    c_i    = sum_j V_j W_ij over fluid and walls      -> the depth delta_i below the surface,
                                                       from the colour of a flat half-space
    kappa_i = tr(L_i A_i),  L_i^-1 = -sum_j w_j V_j F_ij x_ij (x) x_ij,
              A_i = sum_j w_j V_j F_ij x_ij (x) (n_j - n_i)
                                                      (the divergence of n over the surface
                                                       neighbours, first-order consistent on
                                                       that one-sided set)
    kappa_s,i = kappa_i / (1 + kappa_i delta_i / (d - 1))
                                                      (carried along the normal to the
                                                       surface: exact on a circle or sphere)
    kappa_bar_i = sum_j w_j V_j W_ij kappa_s,j / sum_j w_j V_j W_ij
                                                      (one curvature per surface location,
                                                       interpolated into the band)

and the force takes kappa_bar_i. The passes are surface_normals, surface_curvature and
surface_force (sphnb.scheme runs them in that order after the momentum pass).

`CSF` is the model object (physics.surface_tension.SurfaceTension).
"""
import math

import numpy as np

from ..jit import inline, term as jit
from ..options import FLUID, SurfaceTensionModel
from ..terms import FLUID_AND_WALLS, FLUID_ONLY, LEAVE, MATRIX, SCALAR, VECTOR, Channel, Output, PassSpec, Term, is_fluid
from ..vec import axpy, dot, norm2, scale, sub, take, zeros
from .correction import determinant, inverse, matmul, outer2_axpy, outer_axpy, trace
from .kernel import wendland_values
from .surface_tension import SurfaceTension

# the surface weight rises from 0 at |s| h = a to 1 at |s| h = b (a flat surface row has 0.45,
# the row below it 0.15 to 0.2, the interior below 0.05, at h = 1.3 to 1.5 dx)
SURFACE_WEIGHT_FROM = 0.05
SURFACE_WEIGHT_TO = 0.3
# the divergence's moment matrix counts as invertible above this share of its isotropic
# determinant (a filament one particle wide has none)
MIN_DETERMINANT_SHARE = 1e-3
# the curvature's transport to the surface is limited where the depth is a large share of
# the radius of curvature
MIN_TRANSPORT = 0.5


def half_space_colour(dim, samples=801):
    """(depth / h, colour) of a flat free surface: the colour c(delta) = integral of W over the
    half-space reaching delta beyond the point (tabulated for depth -2h to 2h)."""
    h = 1.0
    z = np.linspace(-2.0, 2.0, samples)
    rho = np.linspace(0.0, 2.0, 2 * samples)
    dr = rho[1] - rho[0]
    r = np.sqrt(rho[None, :] ** 2 + z[:, None] ** 2)
    w = wendland_values(r, h, dim)
    if dim == 2:  # the line integral over x, both sides
        marginal = 2.0 * np.trapezoid(w, dx=dr, axis=1)
    else:  # the plane integral over rho
        marginal = 2.0 * math.pi * np.trapezoid(w * rho[None, :], dx=dr, axis=1)
    colour = np.concatenate(([0.0], np.cumsum(0.5 * (marginal[1:] + marginal[:-1]) * (z[1] - z[0]))))
    return z, colour / colour[-1]


_DEPTH_2D, _COLOUR_2D = half_space_colour(2)
_DEPTH_3D, _COLOUR_3D = half_space_colour(3)


@jit
def smoothstep(t):
    """0 below 0, 1 above 1, and 6t^5 - 15t^4 + 10t^3 between: C2 at both ends."""
    if t <= 0.0:
        return 0.0
    if t >= 1.0:
        return 1.0
    return t * t * t * (10.0 + t * (6.0 * t - 15.0))


@jit
def surface_weight(s_norm, h):
    """The smooth weight of a particle in the surface, from its smoothed colour gradient's length."""
    return smoothstep((s_norm * h - SURFACE_WEIGHT_FROM) / (SURFACE_WEIGHT_TO - SURFACE_WEIGHT_FROM))


@jit
def depth_below_surface(colour, h, dim):
    """delta_i: the depth at which a flat half-space gives the colour c_i."""
    if dim == 2:
        return h * np.interp(colour, _COLOUR_2D, _DEPTH_2D)
    return h * np.interp(colour, _COLOUR_3D, _DEPTH_3D)


@jit
def curvature_at_surface(kappa, depth, dim):
    """kappa carried a depth delta along the normal: kappa / (1 + kappa delta / (d - 1)), the
    curvature of a circle (sphere) one depth further out."""
    return kappa / max(1.0 + kappa * depth / (dim - 1.0), MIN_TRANSPORT)


@jit
def divergence_of_normals(moment, grad_n, dim):
    """tr(L A) with L = M^-1, or 0 where M is not invertible."""
    det = determinant(moment)
    scale_ = trace(moment) / dim
    if not det > MIN_DETERMINANT_SHARE * scale_ ** dim:
        return 0.0
    return trace(matmul(inverse(moment), grad_n))


# ------------------------------------------------------------------ term records


@jit
def turned_to_wall(normal, n_wall, cos_angle, sin_angle, share):
    """The normal turned towards the contact angle's direction t sin(theta) + n_w cos(theta)
    (t: the normal's part along the wall, unit), by `share` (0: as it is, 1: all the way)."""
    along = axpy(normal, -dot(normal, n_wall), n_wall)
    length = np.sqrt(norm2(along))
    if not length > 0.0:
        return normal
    target = axpy(scale(cos_angle, n_wall), sin_angle / length, along)
    turned = axpy(scale(1.0 - share, normal), share, target)
    return scale(1.0 / np.sqrt(norm2(turned)), turned)


def wall_table(dim, contact_angles):
    """(axis, inward sign, cos theta, sin theta) of every wall with a contact angle, in the order
    of case.Tank.contact_angles: the lower and upper wall of each horizontal axis, the floor."""
    walls = [(a, s) for a in range(dim - 1) for s in (1.0, -1.0)] + [(dim - 1, 1.0)]
    return tuple((a, s, math.cos(math.radians(t)), math.sin(math.radians(t)))
                 for (a, s), t in zip(walls, contact_angles) if t > 0.0)


def smoothed_normal_terms(dim, contact_angles=()):
    """s_i over fluid j and i itself (W(0)), and the colour c_i over fluid and walls; the
    finish writes n_i, w_i and delta_i. With contact angles, within 2h of a wall the normal
    turns towards the wall's contact angle (Breinlinger et al. 2013), by a smooth share that is
    1 at the wall and 0 at 2h from it."""
    DIM = dim
    walls = wall_table(dim, contact_angles)
    N_WALLS = len(walls)
    WALL_AXIS = np.array([w[0] for w in walls] or [0], dtype=np.int64)
    WALL_SIGN, WALL_COS, WALL_SIN = (np.array([w[k] for w in walls] or [0.0]) for k in (1, 2, 3))

    @inline
    def wetted(normal, x, prm):
        lengths = (prm.tank_x, prm.tank_y, prm.tank_z)
        for k in range(N_WALLS):
            a, sign = WALL_AXIS[k], WALL_SIGN[k]
            distance = x[a] if sign > 0.0 else lengths[a] - x[a]
            share = smoothstep(1.0 - distance / (2.0 * prm.h))
            if share > 0.0:
                n_wall = take(sign if a == 0 else 0.0, sign if a == 1 else 0.0, sign if a == 2 else 0.0, DIM)
                normal = turned_to_wall(normal, n_wall, WALL_COS[k], WALL_SIN[k], share)
        return normal

    @inline
    def start_s(own, prm):
        w0 = own.vol * prm.w0
        return scale(w0, own.colour_grad), w0

    @inline
    def pair_s(q, own, prm, sums):
        s, den = sums
        w = q.vol * q.w
        return axpy(s, w, q.colour_grad), den + w

    @inline
    def start_c(own, prm):
        return own.vol * prm.w0

    @inline
    def pair_c(q, own, prm, c):
        return c + q.vol * q.w

    @inline
    def finish(own, prm, sums):
        s, den, colour = sums
        s = scale(1.0 / den, s)
        length = np.sqrt(norm2(s))
        weight = surface_weight(length, prm.h)
        normal = scale(-1.0 / length, s) if length > 0.0 else zeros(DIM)
        if N_WALLS > 0 and length > 0.0:
            normal = wetted(normal, own.x, prm)
        return normal, weight, depth_below_surface(colour, prm.h, float(DIM))

    smoothing = Term("smoothed colour gradient", FLUID_ONLY, own={"vol", "colour_grad"}, needs={"vol", "w", "colour_grad"},
                     sums=("smooth_grad", "smooth_den"), start=start_s, pair=pair_s)
    colour = Term("colour", FLUID_AND_WALLS, own={"vol"}, finish_own={"x"} if N_WALLS else set(), needs={"vol", "w"},
                  sums=("colour",), start=start_c,
                  pair=pair_c, reads=("smooth_grad", "smooth_den", "colour"),
                  writes=("surface_normal", "surface_weight", "surface_depth"), finish=finish)
    return smoothing, colour


def curvature_term(dim):
    """The divergence of the normals over surface neighbours, carried to the surface."""
    DIM = dim

    @inline
    def pair(q, own, prm, sums):
        moment, grad_n = sums
        f = q.surface_weight * q.vol * q.fw
        return outer_axpy(moment, -f, q.d), outer2_axpy(grad_n, f, q.d, sub(q.surface_normal, own.surface_normal))

    @inline
    def finish(own, prm, sums):
        moment, grad_n = sums
        kappa = divergence_of_normals(moment, grad_n, float(DIM))
        return curvature_at_surface(kappa, own.surface_depth, float(DIM))

    return Term("surface curvature", FLUID_ONLY, own={"surface_normal"}, finish_own={"surface_depth"},
                needs={"surface_weight", "vol", "fw", "surface_normal"}, sums=("normal_moment", "normal_gradient"),
                pair=pair, reads=("normal_moment", "normal_gradient"), writes=("curvature",), finish=finish)


def surface_force_term():
    """kappa_bar_i from the surface neighbours' curvatures, and the force 2 sigma kappa_bar g_i / rho_i."""

    @inline
    def start(own, prm):
        w = own.surface_weight * own.vol * prm.w0
        return w * own.curvature, w

    @inline
    def pair(q, own, prm, sums):
        num, den = sums
        w = q.surface_weight * q.vol * q.w
        return num + w * q.curvature, den + w

    @inline
    def finish(own, prm, sums):
        num, den = sums
        kappa = num / den if den > 0.0 else 0.0
        return scale(2.0 * prm.csf_sigma * kappa / own.rho, own.colour_grad)

    return Term("continuum surface force", FLUID_ONLY, own={"surface_weight", "vol", "curvature"},
                finish_own={"colour_grad", "rho"}, needs={"surface_weight", "vol", "w", "curvature"},
                sums=("kappa_num", "kappa_den"), start=start, pair=pair, reads=("kappa_num", "kappa_den"),
                writes=("accel",), finish=finish)


def csf_passes(features, present, columns):
    """The surface-geometry passes and the force pass, in the order they run: normals (into the
    moments buffer's surface columns), curvature (there too, for particles in the surface) and
    the force (added to dv/dt)."""
    dim = features.dim
    SURFACE, DIM = columns.surface, dim

    @inline
    def in_surface(i, S, prm):
        return S.kind[i] == FLUID and S.moments[i, SURFACE + DIM] > 0.0

    @inline
    def no_curvature(i, S, prm, out):
        out[0][i, SURFACE + DIM + 2] = 0.0

    normals = PassSpec(
        "surface_normals", is_fluid,
        (Channel("smooth_grad", VECTOR), Channel("smooth_den"), Channel("colour"), Channel("surface_normal", VECTOR),
         Channel("surface_weight"), Channel("surface_depth")),
        (Output("surface_normal", 0, SURFACE), Output("surface_weight", 0, SURFACE + dim),
         Output("surface_depth", 0, SURFACE + dim + 1)),
        smoothed_normal_terms(dim, features.contact_angles), present=present, runtime=True)  # np.interp
    curvature = PassSpec(
        "surface_curvature", in_surface,
        (Channel("normal_moment", MATRIX), Channel("normal_gradient", MATRIX), Channel("curvature", SCALAR)),
        (Output("curvature", 0, SURFACE + dim + 2),), (curvature_term(dim),), present=present, rest=no_curvature)
    force = PassSpec(
        "surface_force", is_fluid, (Channel("kappa_num"), Channel("kappa_den"), Channel("accel", VECTOR)),
        (Output("accel", 0, add=True),), (surface_force_term(),), present=present, rest=LEAVE)
    return normals, curvature, force


# ------------------------------------------------------------------ the model


class ContinuumSurfaceForce(SurfaceTension):
    """The force 2 sigma kappa_bar_i g_i / rho_i, consistent with the pressure force."""

    choice = SurfaceTensionModel.CSF
    needs_moments = True
    surface_geometry = True

    def params(self, case, strength):
        return {"pair_strength": 0.0, "pair_range": float(case.physics.surface_tension_range * case.h),
                "csf_sigma": float(case.physics.surface_tension)}

    def force_passes(self, features, present, columns):
        return csf_passes(features, present, columns)

    def surface_energy(self, state, prm, passes, grid):
        """sigma times the free-surface length (area in 3-D), `surface_length`, and for each wall
        with a contact angle theta its wetted length times sigma_sl - sigma_sv = -sigma cos(theta)
        (Young's law), `wetted_length`."""
        energy = prm.csf_sigma * surface_length(state, prm, passes, grid)
        for axis, sign, cos_angle, _ in wall_table(state.dim, passes.features.contact_angles):
            energy -= prm.csf_sigma * cos_angle * wetted_length(state, prm, axis, sign)
        return energy

    def describe(self, case, strength):
        ph = case.physics
        return f"sigma = {ph.surface_tension:g} N/m, {ph.surface_tension_model} (consistent with the pressure force)"


def surface_length(state, prm, passes, grid):
    """The free-surface length (area in 3-D): 2 sum_i V_i |g_i| over the fluid. The colour
    gradient of the liquid side alone integrates across a free surface to half the jump."""
    g, _ = passes.colour_gradient(state, prm, grid)
    fluid = state.kind == FLUID
    vol = state.m[fluid] / state.rho[fluid]
    return 2.0 * float(np.sum(vol * np.linalg.norm(g[fluid], axis=1)))


def wetted_length(state, prm, axis, sign):
    """The length (area in 3-D) of a wall the liquid wets: the fluid particles of the row next to
    it (within one particle size V^(1/d) of its plane), each covering V^((d-1)/d)."""
    fluid = state.kind == FLUID
    x = state.x[fluid][:, axis]
    length = (prm.tank_x, prm.tank_y, prm.tank_z)[axis]
    distance = x if sign > 0.0 else length - x
    size = (state.m[fluid] / state.rho[fluid]) ** (1.0 / state.dim)
    return float(np.sum(np.where(distance < size, size ** (state.dim - 1), 0.0)))


CSF = ContinuumSurfaceForce()
