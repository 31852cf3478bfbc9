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
from .loops import disk_cached, gather_pass, inline_jit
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
    colour: np.ndarray  # (N, colour_width): colour gradient g_i, div r_i, correction B_i [, grad v_i]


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
    """Wrap every pass of `parts` in the CPU shell, with disk-cache entries under `tag`."""
    compiled = {}
    for name, p in parts.items():
        run, block = gather_pass(dim, periodic, *p, cache=cache)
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
            if k_j == FLUID:
                v_j = load(S.v, j, DIM)
            elif FREE_SLIP:  # a dummy wall particle: v_i mirrored in the wall
                n_w = take(wall_side(S.x[j, 0], prm.tank_x), wall_side(S.x[j, 1], prm.tank_y),
                           wall_side(S.x[j, DIM - 1], prm.tank_z), DIM)
                v_j = slip_mirror_velocity(v_i, scale(1.0 / np.sqrt(norm2(n_w)), n_w))
            else:  # ... or its image -v_i (no slip)
                v_j = mirror_velocity(v_i)
            rho_j = S.rho[j]
            p_j = S.p[j]
            c_j = S.c[j]
            m_j = S.m[j]
            fw = wendland_dw_over_r(r, prm.h, prm.a_d)
            grad = scale(fw, d)
            rho_bar = 0.5 * (rho_i + rho_j)
            if SCHEME == Scheme.CLASSIC:
                p_star = 0.5 * (p_i + p_j)
                v_star = scale(0.5, add(v_i, v_j))
            else:
                e = scale(1.0 / r, d)
                u_l = -dot(v_i, e)
                u_r = -dot(v_j, e)
                dp_h = hydrostatic_half_difference(rho_bar, gravity(prm, DIM), d)
                if SCHEME == Scheme.RIEMANN:
                    p_star, u_star = riemann_acoustic(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_i * c_i, rho_j * c_j)
                elif RECONSTRUCT and full_i and k_j == FLUID and S.colour[j, DIM] >= FULL_DIV_R:
                    # both supports full (div r, volume_moments): at a free surface the gradient is
                    # blended out and a thin jet is all surface, so the limited solver stays there
                    du = reconstructed_jump(u_l - u_r, r, e, g_i, load_matrix(S.colour, j, GRAD_V, DIM))
                    p_star, u_star = riemann_reconstructed(u_l, u_r, p_i - dp_h, p_j + dp_h, du, rho_bar,
                                                           0.5 * (c_i + c_j))
                else:  # the limited solver (with reconstruction: at free surfaces and for wall pairs)
                    p_star, u_star = riemann_limited(u_l, u_r, p_i - dp_h, p_j + dp_h, rho_bar, 0.5 * (c_i + c_j))
                v_star = interface_velocity(v_i, v_j, rho_i, rho_j, e, u_star)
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
                 csf_acceleration=csf_acceleration)
    if features.velocity_gradient:  # replaces the shared pass of geometry_passes
        parts["volume_moments"] = moments_parts(DIM, jit, True)
    compiled = _compile(parts, DIM, PERIODIC, features.tag(), cache)
    shared_parts, shared = geometry_passes(DIM, PERIODIC, cache)
    return Passes(features, {**shared_parts, **parts}, {**shared, **compiled})
