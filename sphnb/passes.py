"""The physics passes: terms of sphnb.physics composed per particle and pair, wrapped by a loop shell.

`make_passes(features)` compiles the passes a feature set needs. The features are
closure constants, so the branches of terms that are off fold away and leave no code
(no cosine without surface tension, no kernel value without XSPH or shifting, ...).
Every pass is the five (or seven) small functions of the shell interface (sphnb.loops),
a `PassParts`, handed to the CPU shell `gather_pass`; none walks neighbours itself.

    fluid_rates      the fused pair loop: continuity, momentum (pressure, artificial and
                     laminar viscosity, repulsive walls), pairwise surface tension, XSPH and
                     the shifting sums (docs/method.md, "Balance equations")
    momentum_rates   its momentum half (with XSPH and shifting), and
    continuity_rates its continuity half: the two passes of the Verlet integrator
    momentum_once, continuity_once, moments_once
                     the same three with each pair visited once (`OnceParts`, shell
                     sphnb.loops.pair_once_pass); Verlet runs continuity_once, the gather
                     form of the other two (docs/performance.md, "Each pair once")
    wall_state       pressure, density and sound speed of the dummy wall particles
    shepard_density  Shepard-corrected density summation
    volume_moments   colour gradient g_i, position divergence div r_i (CSF normals, the
                     free-surface flag, the CSF surface energy) and the kernel correction B_i;
                     with the reconstructed Riemann solver also grad v_i (`moments_parts`)
    csf_acceleration continuum surface force from the curvature of the normals
    pair_potential   each fluid particle's half of the pairwise surface-tension energy

Pair notation: d = x_ij = x_i - x_j (a minimum image across periodic axes), r = |d|,
e_ij = d / r, grad_i W_ij = F(r) d.
"""
import functools
from typing import NamedTuple

import numba as nb
import numpy as np

from .features import NO_WALL
from .loops import disk_cached, gather_pass, inline_jit, pair_once_pass
from .params import gravity
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL, Scheme, WallModel
from .physics.correction import (
    FULL_SUPPORT_DIV_R_SHARE, correction_matrix, identity, load_matrix, matvec, mean_matvec, outer2_axpy, outer_axpy,
    velocity_gradient, zero_matrix,
)
from .physics.declumping import declumping_velocity, declumping_weight
from .physics.diffusion import density_diffusion_pair, hydrostatic_density_difference
from .physics.eos import tait_density, tait_sound_speed
from .physics.kernel import wendland_dw_over_r, wendland_w
from .physics.riemann import (
    hydrostatic_half_difference, interface_velocity, reconstructed_jump, riemann_acoustic, riemann_limited,
    riemann_reconstructed,
)
from .physics.shepard import shepard_terms
from .physics.shifting import at_free_surface, shifting_pair_weight, shifting_velocity
from .physics.surface_tension import (
    CSF_NORMAL_THRESHOLD, csf_curvature, pair_surface_force, pair_surface_potential,
)
from .physics.viscosity import monaghan_viscosity, morris_viscosity_factor
from .physics.walls import (
    geometric_volume, lennard_jones_wall, mirror_velocity, slip_mirror_velocity, wall_pressure, wall_side,
)
from .physics.xsph import xsph_weight
from .state import grad_v_column
from .vec import add, add_into, axpy, dot, load, norm2, scale, store, sub, take, zeros


class Fields(NamedTuple):
    """The arrays the passes read (rows in cell order)."""

    x: np.ndarray  # (N, dim) positions
    v: np.ndarray  # (N, dim) velocities
    rho: np.ndarray  # densities
    p: np.ndarray  # pressures
    c: np.ndarray  # sound speeds
    m: np.ndarray  # masses
    kind: np.ndarray  # particle kinds (sphnb.options)
    cell: np.ndarray  # cell of each row
    cell_start: np.ndarray  # first row of each cell
    colour: np.ndarray  # (N, >= colour_width): colour gradient g_i, div r_i, correction B_i [, grad v_i]


class OnceParts(NamedTuple):
    """The functions of one each-pair-once pass (sphnb.loops.pair_once_pass)."""

    zero: object
    begin: object
    terms: object
    add: object
    finish: object


class PassParts(NamedTuple):
    """The functions of one pass, as a loop shell takes them (sphnb.loops)."""

    select: object
    skip: object
    begin: object
    pair: object
    end: object
    near: object = None
    near_pair: object = None
    wants: object = None


class Passes:
    """The compiled passes of one feature set (attributes named as in the module docstring);
    `parts[name]` keeps the functions each was made from, for another shell or a test."""

    def __init__(self, features, parts, compiled):
        self.features = features
        self.parts = parts
        for name, run in compiled.items():
            setattr(self, name, run)


def _compile(parts, dim, periodic, tag, cache):
    """Wrap every pass of `parts` in its CPU shell (gather_pass, or pair_once_pass for OnceParts),
    with disk-cache entries under `tag`."""
    compiled = {}
    for name, p in parts.items():
        shell = pair_once_pass if isinstance(p, OnceParts) else gather_pass
        run, block = shell(dim, periodic, *p, cache=cache)
        disk_cached(block, f"passes.{name}.block:{tag}")
        compiled[name] = disk_cached(run, f"passes.{name}:{tag}")
    return compiled


@nb.njit(inline="always", cache=True)
def is_fluid(i, S, prm):
    return S.kind[i] == FLUID


@nb.njit(inline="always", cache=True)
def leave(i, S, prm, out):
    pass


@nb.njit(inline="always", cache=True)
def fluid_neighbour(j, S):
    return S.kind[j] == FLUID


def moments_parts(DIM, jit, GRADIENT):
    """The volume-moments pass: colour gradient g_i, div r_i and the kernel correction B_i, and
    with GRADIENT also the velocity gradient grad v_i (stored after B_i) that the reconstructed
    Riemann solver reads (physics.riemann.reconstructed_jump)."""
    GRAD_V = grad_v_column(DIM)

    @jit
    def zero_moments(i, S, prm, out):
        colour = out[0]
        for k in range(DIM + 1):
            colour[i, k] = 0.0
        b = identity(DIM)
        for k in range(DIM * DIM):
            colour[i, DIM + 1 + k] = b[k]
            if GRADIENT:
                colour[i, GRAD_V + k] = 0.0

    @jit
    def moments_begin(i, S, prm):
        v_i = load(S.v, i, DIM) if GRADIENT else zeros(DIM)
        return v_i, (zeros(DIM), 0.0, zero_matrix(DIM), zero_matrix(DIM))

    @jit
    def moments_pair(i, j, d, r2, S, prm, v_i, acc):
        """g_i += V_j grad_i W_ij; M_i -= V_j x_ij (x) grad_i W_ij, div r_i = trace M_i (over
        fluid and dummy walls); H_i += V_j (v_j - v_i) (x) grad_i W_ij (over fluid)."""
        k_j = S.kind[j]
        if k_j == REPULSIVE_WALL:
            return acc
        f = geometric_volume(S.m[j], S.rho[j], k_j, prm.rho0) * wendland_dw_over_r(np.sqrt(r2), prm.h, prm.a_d)
        h_sum = acc[3]
        if GRADIENT:  # fluid j only, by its weight: a branch around the tuple update ran 4 times slower
            f_v = f if k_j == FLUID else 0.0
            h_sum = outer2_axpy(h_sum, f_v, sub(load(S.v, j, DIM), v_i), d)
        return axpy(acc[0], f, d), acc[1] - f * r2, outer_axpy(acc[2], -f, d), h_sum

    @jit
    def moments_end(i, v_i, acc, S, prm, out):
        """Stores g_i, div r_i, the kernel correction B_i (physics.correction) [and grad v_i]."""
        colour = out[0]
        store(colour, i, acc[0])
        colour[i, DIM] = acc[1]
        b = correction_matrix(acc[2], acc[1], DIM)
        for k in range(DIM * DIM):
            colour[i, DIM + 1 + k] = b[k]
        if GRADIENT:
            g = velocity_gradient(acc[3], b)
            for k in range(DIM * DIM):
                colour[i, GRAD_V + k] = g[k]

    return PassParts(is_fluid, zero_moments, moments_begin, moments_pair, moments_end)


@functools.lru_cache(maxsize=None)
def geometry_passes(dim, periodic, cache=True):
    """(parts, compiled) of the passes that depend only on the dimension and the periodic axes
    (wall state, Shepard, volume moments, pair potential): one compilation serves every
    feature set of that geometry."""
    DIM = dim
    jit = inline_jit(cache)

    # ---------------------------------------------------------------- dummy walls

    @jit
    def is_dummy_wall(i, S, prm):
        return S.kind[i] == DUMMY_WALL

    @jit
    def wall_begin(i, S, prm):
        return 0.0, (0.0, 0.0, zeros(DIM))

    @jit
    def wall_pair(i, j, d, r2, S, prm, mine, acc):
        """sum_f W_wf, sum_f p_f W_wf and sum_f rho_f (x_w - x_f) W_wf over fluid f (physics.walls)."""
        if S.kind[j] != FLUID:
            return acc
        s_w, s_pw, s_rx = acc
        w = wendland_w(np.sqrt(r2), prm.h, prm.a_d)
        return s_w + w, s_pw + S.p[j] * w, axpy(s_rx, S.rho[j] * w, d)

    @jit
    def wall_end(i, mine, acc, S, prm, out):
        p = out[0]
        rho = out[1]
        c = out[2]
        s_w, s_pw, s_rx = acc
        p_w = wall_pressure(s_w, s_pw, s_rx, gravity(prm, DIM), prm.b)
        rho_w = tait_density(p_w - prm.p_b, prm.rho0, prm.b, prm.gamma)
        p[i] = p_w
        rho[i] = rho_w
        c[i] = tait_sound_speed(rho_w, prm.rho0, prm.c0, prm.gamma)

    wall_state = PassParts(is_dummy_wall, leave, wall_begin, wall_pair, wall_end, wants=fluid_neighbour)

    # ---------------------------------------------------------------- Shepard density

    @jit
    def keep_density(i, S, prm, out):
        out[0][i] = S.rho[i]

    @jit
    def shepard_begin(i, S, prm):
        return 0.0, shepard_terms(S.m[i], S.rho[i], prm.w0)  # i itself

    @jit
    def shepard_pair(i, j, d, r2, S, prm, mine, acc):
        if S.kind[j] == REPULSIVE_WALL:
            return acc
        num, den = shepard_terms(S.m[j], S.rho[j], wendland_w(np.sqrt(r2), prm.h, prm.a_d))
        return acc[0] + num, acc[1] + den

    @jit
    def shepard_end(i, mine, acc, S, prm, out):
        out[0][i] = acc[0] / acc[1]

    shepard_density = PassParts(is_fluid, keep_density, shepard_begin, shepard_pair, shepard_end)

    volume_moments = moments_parts(DIM, jit, False)

    # ---------------------------------------------------------------- pairwise surface energy

    @jit
    def no_energy(i, S, prm, out):
        out[0][i] = 0.0

    @jit
    def potential_begin(i, S, prm):
        return 0.0, 0.0

    @jit
    def potential_pair(i, j, d, r2, S, prm, mine, acc):
        """Half of phi(r_ij) per fluid pair: each pair is visited from both sides."""
        if S.kind[j] != FLUID:
            return acc
        return acc + 0.5 * pair_surface_potential(np.sqrt(r2), prm.pair_range, prm.pair_strength)

    @jit
    def potential_end(i, mine, acc, S, prm, out):
        out[0][i] = acc

    pair_potential = PassParts(is_fluid, no_energy, potential_begin, potential_pair, potential_end)

    parts = dict(wall_state=wall_state, shepard_density=shepard_density, volume_moments=volume_moments,
                 pair_potential=pair_potential)
    return parts, _compile(parts, dim, periodic, f"dim={dim},periodic={periodic}", cache)


def make_passes(features, cache=True):
    """Compile (or load from numba's cache) the passes of one feature set.

    `cache=False` skips the disk cache, so that the generated code can be inspected."""
    DIM = features.dim
    PERIODIC = tuple(features.periodic)
    SCHEME = features.scheme
    USE_AV = bool(features.artificial_viscosity)
    USE_VISC = bool(features.laminar_viscosity)
    USE_PAIR_ST = features.pairwise
    USE_XSPH = bool(features.xsph)
    USE_SHIFT = bool(features.shifting)
    USE_DIFFUSION = bool(features.density_diffusion)
    USE_DECLUMP = bool(features.declumping)
    FREE_SLIP = bool(features.free_slip)
    KERNEL_CORRECTION = bool(features.kernel_correction)
    REPULSIVE = features.wall == WallModel.REPULSIVE
    GRAD_V = grad_v_column(DIM)
    FULL_DIV_R = FULL_SUPPORT_DIV_R_SHARE * DIM  # div r of a full support (physics.correction)
    jit = inline_jit(cache)

    # ---------------------------------------------------------------- pair states

    @jit
    def neighbour_velocity(v_i, j, k_j, S, prm):
        """v_j of fluid j; for a dummy wall particle the mirror image of v_i in the wall (free
        slip), or -v_i (no slip)."""
        if k_j == FLUID:
            return load(S.v, j, DIM)
        if FREE_SLIP:
            n_w = take(wall_side(S.x[j, 0], prm.tank_x), wall_side(S.x[j, 1], prm.tank_y),
                       wall_side(S.x[j, DIM - 1], prm.tank_z), DIM)
            return slip_mirror_velocity(v_i, scale(1.0 / np.sqrt(norm2(n_w)), n_w))
        return mirror_velocity(v_i)

    @jit
    def pair_state(v_i, v_j, rho_i, rho_j, p_i, p_j, c_i, c_j, d, r, reconstruct, g_i, g_j, prm):
        """(p*, v*) of the pair (physics.riemann; docs/method.md, "Pair states"): the scheme's
        solver, the reconstructed one where `reconstruct` (both supports full, grad v_i and
        grad v_j given), the limited one elsewhere. Symmetric: swapping i and j (and d -> -d)
        gives the same p* and v*."""
        if SCHEME == Scheme.CLASSIC:
            return 0.5 * (p_i + p_j), scale(0.5, add(v_i, v_j))
        rho_bar = 0.5 * (rho_i + rho_j)
        e = scale(1.0 / r, d)
        u_l = -dot(v_i, e)
        u_r = -dot(v_j, e)
        dp_h = hydrostatic_half_difference(rho_bar, gravity(prm, DIM), d)
        if SCHEME == Scheme.RIEMANN:
            p_star, u_star = riemann_acoustic(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_i * c_i, rho_j * c_j)
        elif reconstruct:
            du = reconstructed_jump(u_l - u_r, r, e, g_i, g_j)
            p_star, u_star = riemann_reconstructed(u_l, u_r, p_i - dp_h, p_j + dp_h, du, rho_bar,
                                                   0.5 * (c_i + c_j))
        else:  # the limited solver (with reconstruction: at free surfaces and for wall pairs)
            p_star, u_star = riemann_limited(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_bar, 0.5 * (c_i + c_j))
        return p_star, interface_velocity(v_i, v_j, rho_i, rho_j, e, u_star)

    # ---------------------------------------------------------------- fluid rates

    def rates_parts(DENSITY, MOMENTUM):
        """The pair loop of the fluid rates: DENSITY (continuity, density diffusion) and
        MOMENTUM (pressure force, viscosities, pair surface tension, XSPH, shifting), both for
        the fused loop of the predictor-corrector integrator, one each for the two passes of
        Verlet. The half that is off is folded away; its arrays are left as they are."""
        # the reconstructed solver changes p* only, so continuity alone keeps the limited one (same u*)
        RECONSTRUCT = SCHEME == Scheme.RIEMANN_RECONSTRUCTED and MOMENTUM

        @jit
        def rates_begin(i, S, prm):
            rho_i = S.rho[i]
            # B_i of the kernel correction (from volume_moments), or a placeholder the pairs ignore
            b_i = load_matrix(S.colour, i, DIM + 1, DIM) if KERNEL_CORRECTION else identity(DIM)
            # grad v_i and whether i's support is full (div r), for the reconstructed solver
            g_i = load_matrix(S.colour, i, GRAD_V, DIM) if RECONSTRUCT else zero_matrix(DIM)
            full_i = S.colour[i, DIM] >= FULL_DIV_R if RECONSTRUCT else False
            own = (load(S.v, i, DIM), rho_i, 1.0 / rho_i, S.p[i], S.c[i], b_i, g_i, full_i)
            z = zeros(DIM)
            # sums: sum V_j (v_i - v*).gradW, a, pair force, XSPH, a fluid neighbour at a free
            # surface (shifting), the shifting gradient, the declumping gradient
            return own, (0.0, z, z, z, False, z, z)

        @jit
        def rates_pair(i, j, d, r2, S, prm, own, sums):
            """One neighbour's share of continuity, momentum, XSPH and the shifting sums
            (docs/method.md, "Balance equations"); dummy walls enter with the mirror velocity."""
            v_i, rho_i, inv_rho_i, p_i, c_i, b_i, g_i, full_i = own
            s_rho, a, f, xs, near, s_t, s_d = sums
            k_j = S.kind[j]
            r = np.sqrt(r2)
            if REPULSIVE and k_j == REPULSIVE_WALL:
                if MOMENTUM:
                    a = axpy(a, lennard_jones_wall(r, prm.lj_r0, prm.lj_d), d)
                return s_rho, a, f, xs, near, s_t, s_d
            v_j = neighbour_velocity(v_i, j, k_j, S, prm)
            rho_j = S.rho[j]
            p_j = S.p[j]
            c_j = S.c[j]
            m_j = S.m[j]
            fw = wendland_dw_over_r(r, prm.h, prm.a_d)
            grad = scale(fw, d)
            rho_bar = 0.5 * (rho_i + rho_j)
            # both supports full (div r, volume_moments): at a free surface the gradient is
            # blended out and a thin jet is all surface, so the limited solver stays there
            full_pair = RECONSTRUCT and full_i and k_j == FLUID and S.colour[j, DIM] >= FULL_DIV_R
            g_j = load_matrix(S.colour, j, GRAD_V, DIM) if full_pair else zero_matrix(DIM)
            p_star, v_star = pair_state(v_i, v_j, rho_i, rho_j, p_i, p_j, c_i, c_j, d, r, full_pair, g_i, g_j,
                                        prm)
            vol_j = geometric_volume(m_j, rho_j, k_j, prm.rho0)  # a wall particle fills its tile
            # the gradient of the pair's pressure and continuity terms: B_ij grad_i W_ij with the
            # kernel correction (physics.correction), the same in both, so that the pressure force's
            # work is still the elastic energy continuity stores
            grad_c = grad
            if KERNEL_CORRECTION:
                if k_j == FLUID:
                    grad_c = mean_matvec(b_i, load_matrix(S.colour, j, DIM + 1, DIM), grad)
                else:
                    grad_c = matvec(b_i, grad)
            if DENSITY:
                s_rho += vol_j * dot(sub(v_i, v_star), grad_c)
                if USE_DIFFUSION and k_j == FLUID:  # delta-SPH, folded into s_rho (drho = 2 rho_i s_rho)
                    rho_h = hydrostatic_density_difference(rho_bar, c_i, c_j, gravity(prm, DIM), d)
                    s_rho += (0.5 * prm.diffusion * inv_rho_i) * density_diffusion_pair(rho_i, rho_j, rho_h, vol_j, fw)
            if not MOMENTUM:
                return s_rho, a, f, xs, near, s_t, s_d
            fp = -2.0 * vol_j * p_star * inv_rho_i
            if KERNEL_CORRECTION:
                a = axpy(a, fp, grad_c)
                fp = 0.0
            if USE_AV:
                fp -= m_j * monaghan_viscosity(dot(sub(v_i, v_j), d), r2, prm.h, 0.5 * (c_i + c_j), rho_bar,
                                               prm.alpha, prm.beta)
            a = axpy(a, fp, grad)
            if USE_VISC:  # no slip: a wall particle moves with -v_i
                v_jv = v_j if (k_j == FLUID or not FREE_SLIP) else mirror_velocity(v_i)
                a = axpy(a, morris_viscosity_factor(m_j, prm.mu, prm.mu, rho_i, rho_j, fw * r2, r2, prm.h),
                         sub(v_i, v_jv))
            if USE_XSPH or USE_SHIFT:
                w = wendland_w(r, prm.h, prm.a_d)
                if USE_XSPH and k_j == FLUID:
                    xs = axpy(xs, xsph_weight(m_j, rho_bar, w), sub(v_j, v_i))
                if USE_SHIFT:  # walls count as volume: nobody is shifted into a wall
                    near = near or (k_j == FLUID and at_free_surface(S.colour[j, DIM], DIM))
                    s_t = axpy(s_t, vol_j * shifting_pair_weight(w, prm.w_dx), grad)
            if USE_DECLUMP and k_j == FLUID and r2 < prm.declump_r2:  # below 0.75 dx (method.md, "Declumping")
                s_d = axpy(s_d, vol_j * declumping_weight(wendland_w(r, prm.h, prm.a_d), prm.w_declump), grad)
            return s_rho, a, f, xs, near, s_t, s_d

        @jit
        def within_pair_range(j, r2, S, prm):
            return (r2 < prm.pair_range * prm.pair_range) & (S.kind[j] == FLUID)

        @jit
        def pair_surface_tension(i, j, d, r2, S, prm, own, sums):
            """sum_j F_ij over the fluid neighbours within the pair range (physics.surface_tension)."""
            s_rho, a, f, xs, near, s_t, s_d = sums
            r = np.sqrt(r2)
            f = axpy(f, pair_surface_force(r, prm.pair_range, prm.pair_strength) / r, d)
            return s_rho, a, f, xs, near, s_t, s_d

        @jit
        def rates_end(i, own, sums, S, prm, out):
            drho = out[0]  # one array per statement (sphnb.loops: unpacked arrays lose their stores)
            accel = out[1]
            xsph = out[2]
            s_rho, a, f, xs, near, s_t, s_d = sums
            if DENSITY:
                drho[i] = 2.0 * own[1] * s_rho
            if MOMENTUM:
                m_i = S.m[i]
                store(accel, i, add(add(a, gravity(prm, DIM)), scale(1.0 / m_i, f)))
                u = scale(prm.xsph, xs)  # position correction velocity: XSPH and the shifting drift
                if USE_SHIFT:
                    surface = at_free_surface(S.colour[i, DIM], DIM)  # colour: from volume_moments
                    u = add(u, shifting_velocity(surface, near, load(S.colour, i, DIM), s_t, prm.shift_strength,
                                                 prm.shift_cap))
                if USE_DECLUMP:
                    u = add(u, declumping_velocity(s_d, prm.declump_strength, prm.shift_cap))
                store(xsph, i, u)

        if USE_PAIR_ST and MOMENTUM:
            return PassParts(is_fluid, leave, rates_begin, rates_pair, rates_end, within_pair_range,
                             pair_surface_tension)
        return PassParts(is_fluid, leave, rates_begin, rates_pair, rates_end)

    fluid_rates = rates_parts(True, True)
    momentum_rates = rates_parts(False, True)
    continuity_rates = rates_parts(True, False)

    # ---------------------------------------------------------------- the same, each pair once

    # columns of the momentum pass's extra sums (state.momentum_sums)
    SHIFT_SUMS = 0  # the shifting gradient ...
    NEAR_SURFACE = DIM  # ... a fluid neighbour at a free surface
    DECLUMP_SUMS = DIM + 1 if USE_SHIFT else 0  # the declumping gradient
    MATRIX = DIM + 1  # first column of M_i, then B_i, in the colour buffer

    @jit
    def clear_row(a, i):
        for k in range(a.shape[1]):
            a[i, k] = 0.0

    def once_parts(DENSITY):
        """Verlet's two passes with each pair visited once (sphnb.loops.pair_once_pass): the pair
        terms of `rates_parts` for fluid a from neighbour b and, with the same p* and v* (both
        symmetric in the pair), b's share from a. DENSITY: the continuity pass (out = (drho,));
        else the momentum pass (out = (drho, accel, xsph, sums), sums: state.momentum_sums). Continuity keeps
        the limited solver, as in rates_parts."""
        RECONSTRUCT = SCHEME == Scheme.RIEMANN_RECONSTRUCTED and not DENSITY

        @jit
        def once_zero(i, S, prm, out):
            if DENSITY:
                out[0][i] = 0.0
            else:
                clear_row(out[1], i)
                clear_row(out[2], i)
                clear_row(out[3], i)

        @jit
        def once_begin(i, S, prm):
            rho_i = S.rho[i]
            b_i = load_matrix(S.colour, i, MATRIX, DIM) if KERNEL_CORRECTION else identity(DIM)
            g_i = load_matrix(S.colour, i, GRAD_V, DIM) if RECONSTRUCT else zero_matrix(DIM)
            full_i = S.colour[i, DIM] >= FULL_DIV_R if RECONSTRUCT else False
            surface_i = at_free_surface(S.colour[i, DIM], DIM) if USE_SHIFT else False
            own = (load(S.v, i, DIM), rho_i, S.p[i], S.c[i], S.m[i], S.m[i] / rho_i, b_i, g_i, full_i, surface_i)
            z = zeros(DIM)
            # sums: the continuity sum, a, the XSPH sum, the shifting gradient, the declumping
            # gradient, a fluid neighbour at a free surface (shifting)
            return own, (0.0, z, z, z, z, 0.0)

        @jit
        def once_terms(a, b, d, r2, S, prm, own, acc):
            """Fluid a's sums with neighbour b added, and b's share (docs/method.md, "Balance
            equations"): the continuity terms swap sign with grad W and take the other volume,
            the forces are equal and opposite up to the masses, XSPH and the shifting and
            declumping gradients mirror."""
            v_a, rho_a, p_a, c_a, m_a, vol_a, b_a, g_a, full_a, surface_a = own
            s_rho, acc_v, xs, s_t, s_d, near = acc
            z = zeros(DIM)
            nothing = (0.0, z, z, z, z, 0.0)
            k_b = S.kind[b]
            r = np.sqrt(r2)
            if k_b == REPULSIVE_WALL:
                if REPULSIVE and not DENSITY:
                    acc_v = axpy(acc_v, lennard_jones_wall(r, prm.lj_r0, prm.lj_d), d)
                return (s_rho, acc_v, xs, s_t, s_d, near), nothing
            both = k_b == FLUID
            v_b = neighbour_velocity(v_a, b, k_b, S, prm)
            rho_b = S.rho[b]
            c_b = S.c[b]
            m_b = S.m[b]
            fw = wendland_dw_over_r(r, prm.h, prm.a_d)
            grad = scale(fw, d)  # grad_a W_ab; grad_b W_ba = -grad
            rho_bar = 0.5 * (rho_a + rho_b)
            full_pair = RECONSTRUCT and full_a and both and S.colour[b, DIM] >= FULL_DIV_R
            g_b = load_matrix(S.colour, b, GRAD_V, DIM) if full_pair else zero_matrix(DIM)
            p_star, v_star = pair_state(v_a, v_b, rho_a, rho_b, p_a, S.p[b], c_a, c_b, d, r, full_pair, g_a, g_b, prm)
            vol_b = geometric_volume(m_b, rho_b, k_b, prm.rho0)  # a wall particle fills its tile
            grad_c = grad
            if KERNEL_CORRECTION:  # the mean B of a fluid pair, B_a for a wall (physics.correction)
                grad_c = mean_matvec(b_a, load_matrix(S.colour, b, MATRIX, DIM), grad) if both else matvec(b_a, grad)
            if DENSITY:
                s_b = -vol_a * dot(sub(v_b, v_star), grad_c)
                s_rho += vol_b * dot(sub(v_a, v_star), grad_c)
                if USE_DIFFUSION and both:  # delta-SPH, folded into the sums (drho = 2 rho s)
                    rho_h = hydrostatic_density_difference(rho_bar, c_a, c_b, gravity(prm, DIM), d)
                    s_rho += (0.5 * prm.diffusion / rho_a) * density_diffusion_pair(rho_a, rho_b, rho_h, vol_b, fw)
                    s_b += (0.5 * prm.diffusion / rho_b) * density_diffusion_pair(rho_b, rho_a, -rho_h, vol_a, fw)
                return (s_rho, acc_v, xs, s_t, s_d, near), (s_b, z, z, z, z, 0.0)
            # the pressure force: -2 V_b p* / rho_a B grad_a W on a, its mirror on b
            fp_a = -2.0 * vol_b * p_star / rho_a
            fp_b = 2.0 * vol_a * p_star / rho_b
            acc_b = z
            if KERNEL_CORRECTION:
                acc_v = axpy(acc_v, fp_a, grad_c)
                acc_b = scale(fp_b, grad_c)
                fp_a = 0.0
                fp_b = 0.0
            if USE_AV:
                pi_ab = monaghan_viscosity(dot(sub(v_a, v_b), d), r2, prm.h, 0.5 * (c_a + c_b), rho_bar,
                                           prm.alpha, prm.beta)
                fp_a -= m_b * pi_ab
                fp_b += m_a * pi_ab
            acc_v = axpy(acc_v, fp_a, grad)
            acc_b = axpy(acc_b, fp_b, grad)
            if USE_VISC:  # no slip: a wall particle moves with -v_a
                v_bv = v_b if (both or not FREE_SLIP) else mirror_velocity(v_a)
                acc_v = axpy(acc_v, morris_viscosity_factor(m_b, prm.mu, prm.mu, rho_a, rho_b, fw * r2, r2, prm.h),
                             sub(v_a, v_bv))
                acc_b = axpy(acc_b, morris_viscosity_factor(m_a, prm.mu, prm.mu, rho_b, rho_a, fw * r2, r2, prm.h),
                             sub(v_b, v_a))
            if USE_PAIR_ST and both and r2 < prm.pair_range * prm.pair_range:  # physics.surface_tension
                f_ab = pair_surface_force(r, prm.pair_range, prm.pair_strength) / r
                acc_v = axpy(acc_v, f_ab / m_a, d)
                acc_b = axpy(acc_b, -f_ab / m_b, d)
            xs_b = z
            st_b = z
            near_b = 0.0
            if USE_XSPH or USE_SHIFT:
                w = wendland_w(r, prm.h, prm.a_d)
                if USE_XSPH and both:
                    xs = axpy(xs, xsph_weight(m_b, rho_bar, w), sub(v_b, v_a))
                    xs_b = scale(xsph_weight(m_a, rho_bar, w), sub(v_a, v_b))
                if USE_SHIFT:  # walls count as volume: nobody is shifted into a wall
                    weight = shifting_pair_weight(w, prm.w_dx)
                    s_t = axpy(s_t, vol_b * weight, grad)
                    st_b = scale(-vol_a * weight, grad)
                    if both and at_free_surface(S.colour[b, DIM], DIM):
                        near = 1.0
                    if surface_a:
                        near_b = 1.0
            sd_b = z
            if USE_DECLUMP and both and r2 < prm.declump_r2:  # below 0.75 dx (method.md, "Declumping")
                wd = declumping_weight(wendland_w(r, prm.h, prm.a_d), prm.w_declump)
                s_d = axpy(s_d, vol_b * wd, grad)
                sd_b = scale(-vol_a * wd, grad)
            return (s_rho, acc_v, xs, s_t, s_d, near), (0.0, acc_b, xs_b, st_b, sd_b, near_b)

        @jit
        def once_add(out, i, sums):
            if DENSITY:
                drho = out[0]
                drho[i] += sums[0]
                return
            add_into(out[1], i, sums[1])
            if USE_XSPH:
                add_into(out[2], i, sums[2])
            extra = out[3]
            if USE_SHIFT:
                for k in range(DIM):
                    extra[i, SHIFT_SUMS + k] += sums[3][k]
                extra[i, NEAR_SURFACE] = max(extra[i, NEAR_SURFACE], sums[5])
            if USE_DECLUMP:
                for k in range(DIM):
                    extra[i, DECLUMP_SUMS + k] += sums[4][k]

        @jit
        def once_finish(i, S, prm, out):
            if S.kind[i] != FLUID:
                return
            if DENSITY:
                drho = out[0]
                drho[i] *= 2.0 * S.rho[i]
                return
            accel = out[1]
            xsph = out[2]
            extra = out[3]
            add_into(accel, i, gravity(prm, DIM))
            u = scale(prm.xsph, load(xsph, i, DIM))  # position correction velocity: XSPH and the shifting drift
            if USE_SHIFT:
                surface = at_free_surface(S.colour[i, DIM], DIM)  # colour: from volume_moments
                s_t = take(extra[i, SHIFT_SUMS], extra[i, SHIFT_SUMS + 1], extra[i, SHIFT_SUMS + DIM - 1], DIM)
                u = add(u, shifting_velocity(surface, extra[i, NEAR_SURFACE] > 0.0, load(S.colour, i, DIM), s_t,
                                             prm.shift_strength, prm.shift_cap))
            if USE_DECLUMP:
                s_d = take(extra[i, DECLUMP_SUMS], extra[i, DECLUMP_SUMS + 1], extra[i, DECLUMP_SUMS + DIM - 1], DIM)
                u = add(u, declumping_velocity(s_d, prm.declump_strength, prm.shift_cap))
            store(xsph, i, u)

        return OnceParts(once_zero, once_begin, once_terms, once_add, once_finish)

    momentum_once = once_parts(False)
    continuity_once = once_parts(True)

    GRADIENT = bool(features.velocity_gradient)

    @jit
    def moments_zero(i, S, prm, out):
        clear_row(out[0], i)

    @jit
    def moments_once_begin(i, S, prm):
        own = (load(S.v, i, DIM), S.m[i] / S.rho[i])
        return own, (zeros(DIM), 0.0, zero_matrix(DIM), zero_matrix(DIM))

    @jit
    def moments_once_terms(a, b, d, r2, S, prm, own, acc):
        """The sums of moments_parts for a, and b's share: g += V grad W, M -= V x (x) grad W
        (div r its trace) over fluid and dummy walls, H += V (v_b - v_a) (x) grad_a W over fluid
        (for b, x_ba and grad_b W both change sign, and so does v_ab)."""
        v_a, vol_a = own
        g, div_r, m_sum, h_sum = acc
        k_b = S.kind[b]
        if k_b == REPULSIVE_WALL:
            return acc, acc
        fw = wendland_dw_over_r(np.sqrt(r2), prm.h, prm.a_d)
        f_a = geometric_volume(S.m[b], S.rho[b], k_b, prm.rho0) * fw
        f_b = vol_a * fw
        h_b = zero_matrix(DIM)
        if GRADIENT:  # fluid b only, by its weight
            v_ba = sub(load(S.v, b, DIM), v_a)
            h_sum = outer2_axpy(h_sum, f_a if k_b == FLUID else 0.0, v_ba, d)
            h_b = outer2_axpy(h_b, f_b, v_ba, d)
        return ((axpy(g, f_a, d), div_r - f_a * r2, outer_axpy(m_sum, -f_a, d), h_sum),
                (scale(-f_b, d), -f_b * r2, outer_axpy(zero_matrix(DIM), -f_b, d), h_b))

    @jit
    def moments_add(out, i, sums):
        colour = out[0]
        add_into(colour, i, sums[0])
        colour[i, DIM] += sums[1]
        for k in range(DIM * DIM):
            colour[i, MATRIX + k] += sums[2][k]
        if GRADIENT:
            for k in range(DIM * DIM):
                colour[i, GRAD_V + k] += sums[3][k]

    @jit
    def moments_finish(i, S, prm, out):
        """B_i from M_i and div r_i (physics.correction), then grad v_i = H_i B_i; I for a wall."""
        colour = out[0]
        if S.kind[i] != FLUID:
            b = identity(DIM)
            for k in range(DIM * DIM):
                colour[i, MATRIX + k] = b[k]
            return
        b = correction_matrix(load_matrix(colour, i, MATRIX, DIM), colour[i, DIM], DIM)
        for k in range(DIM * DIM):
            colour[i, MATRIX + k] = b[k]
        if GRADIENT:
            g = velocity_gradient(load_matrix(colour, i, GRAD_V, DIM), b)
            for k in range(DIM * DIM):
                colour[i, GRAD_V + k] = g[k]

    moments_once = OnceParts(moments_zero, moments_once_begin, moments_once_terms, moments_add, moments_finish)

    # ---------------------------------------------------------------- continuum surface force

    @jit
    def has_normal(i, S, prm):
        g_min = CSF_NORMAL_THRESHOLD / prm.h
        return S.kind[i] == FLUID and norm2(load(S.colour, i, DIM)) > g_min * g_min

    @jit
    def csf_begin(i, S, prm):
        g_i = load(S.colour, i, DIM)
        n_i = scale(-1.0 / np.sqrt(norm2(g_i)), g_i)  # outward unit normal
        return (g_i, n_i), (0.0, 0.0, 0.0)

    @jit
    def csf_pair(i, j, d, r2, S, prm, mine, acc):
        """The curvature sums of physics.surface_tension over fluid j with valid normals."""
        g_i, n_i = mine
        num, den, den_t = acc
        g_min = CSF_NORMAL_THRESHOLD / prm.h
        g_j = load(S.colour, j, DIM)
        gj2 = norm2(g_j)
        if S.kind[j] != FLUID or gj2 <= g_min * g_min:
            return acc
        n_j = scale(-1.0 / np.sqrt(gj2), g_j)
        fw = S.m[j] / S.rho[j] * wendland_dw_over_r(np.sqrt(r2), prm.h, prm.a_d)
        xn = dot(n_i, d)
        num += fw * dot(sub(n_j, n_i), d)
        den -= fw * r2  # V_j r |grad W| (F <= 0)
        den_t -= fw * (r2 - xn * xn)  # the same with x_ij projected on the surface
        return num, den, den_t

    @jit
    def csf_end(i, mine, acc, S, prm, out):
        g_i = mine[0]
        num, den, den_t = acc
        kappa = csf_curvature(num, den, den_t, float(DIM))
        add_into(out[0], i, scale(prm.csf_sigma * kappa / S.rho[i], g_i))

    csf_acceleration = PassParts(has_normal, leave, csf_begin, csf_pair, csf_end)

    parts = dict(fluid_rates=fluid_rates, momentum_rates=momentum_rates, continuity_rates=continuity_rates,
                 csf_acceleration=csf_acceleration, momentum_once=momentum_once, continuity_once=continuity_once,
                 moments_once=moments_once)
    if features.velocity_gradient:  # replaces the shared pass of geometry_passes
        parts["volume_moments"] = moments_parts(DIM, jit, True)
    compiled = _compile(parts, DIM, PERIODIC, features.tag(), cache)
    shared_parts, shared = geometry_passes(DIM, PERIODIC, cache)
    return Passes(features, {**shared_parts, **parts}, {**shared, **compiled})
