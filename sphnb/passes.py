"""Physics passes: fused, gather-only neighbour loops compiled per feature set.

`make_passes(features)` compiles the passes a scene needs. The feature flags
are closure constants, so numba folds the branches of disabled terms away and
the compiled loop contains no trace of them (no `cos` without surface tension,
no kernel value without XSPH, ...). Numeric parameters travel in one float
array indexed by the constants below, so one compiled specialisation serves
every case with the same features (and numba's on-disk cache keeps it).

Every `prange` loop writes only to entries of its own particle i: no races,
and the sums are evaluated in a fixed order, so results do not depend on the
thread count.

Pair notation (physics.md): x_ij = x_i - x_j, e_ij = x_ij/r, grad_i W_ij = F(r) x_ij.

Continuum surface force (Features.surface_tension_model = CSF)
--------------------------------------------------------------
The CSF model (Brackbill, Kothe & Zemach 1992, in the SPH form of Morris 2000,
Int. J. Numer. Meth. Fluids 33, and of Adami, Hu & Adams 2010, JCP 229) turns
surface tension into a body force sigma kappa grad(c) on the particles that
see the colour function c jump. For one phase with a free surface:

* `colour_gradient`: g_i = sum_j V_j grad_i W_ij over fluid and dummy-wall j
  (walls count as liquid, so a wet wall is no surface), V_j = m_j/rho_j.
  g_i points into the liquid; the outward unit normal is m_i = -g_i/|g_i|.
  A normal is valid only where |g_i| > CSF_NORMAL_THRESHOLD/h (0.1/h: a flat
  free surface gives about 0.5/h at the outer row, the bulk of a lattice 0),
  which keeps the noisy near-zero gradients of the bulk out of the curvature.
* `csf_acceleration` (after the fused pair loop, adds to acc): the curvature
  is the divergence of the unit normals over fluid j with valid normals,
      kappa_i = (d - 1) sum_j V_j (m_j - m_i).grad_i W_ij / sum_j V_j |grad_i W_ij| |x_ij,t|^2 / r_ij
  with x_ij,t = x_ij - (m_i.x_ij) m_i the part of x_ij along the surface, so a
  circle gives kappa = +1/R (convex positive). This departs from the isotropic
  normalisation of Adami et al. (2010), d sum_j V_j (m_j - m_i).grad_i W_ij /
  sum_j V_j r_ij |grad_i W_ij|, which assumes valid normals all round i: at a
  free surface they exist only in a band of about 1.5 h along the surface, so
  the neighbours lie mostly along it and that form measured kappa R = 1.6 on
  relaxed droplets (h/R = 0.05 to 0.15). The surface-projected denominator
  measured kappa R = 1.06 to 1.25 there, the excess being the O(h/R) larger
  curvature 1/(R - depth) of the inner rows of the band. Where fewer than
  CSF_MIN_TANGENTIAL of the weight lies along the surface (normals only
  along m_i) the isotropic form is used. Then
      a_i += CSF_FREE_SURFACE_FACTOR sigma kappa_i g_i / rho_i.
  Only the liquid side of the colour jump carries particles: across a free
  surface the colour gradient integrates to 0.49 of the jump (measured, sum_i
  V_i g_i . n / perimeter), so the force is about half the two-phase one. The
  factor was set from the static-droplet Laplace test (tests/test_csf.py) run
  with factor 1: dp R / sigma = 0.519 at h/R = 0.1 (sigma 1 and 2 N/m, mu =
  0.2 Pa s), 0.521 at h/R = 0.05 (mu = 0.1), so 1 / 0.52 = 1.92. With it the
  test recovers sigma to +1.5 % (h/R = 0.1), -3 % (h/R = 0.05) and +4 %
  (h/R = 0.15). The ideal factor rises towards 1/0.49 = 2.0 as h/R -> 0
  (factor-1 slope 0.505, 0.500 at h/R = 0.05, 0.0375, mu = 0.2), so fine
  droplets come out a few per cent low. Weakly damped droplets (Laplace number
  sigma rho R / mu^2 above about 2e4) carry stronger spurious currents and
  read up to 20 % high.
The pairwise force (`surface_sums`) is not compiled in this mode.
"""
import hashlib
from pathlib import Path
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.core.caching import FunctionCache, NullCache

from .grid import REACH, minimum_image, neighbour_span
from .kernels import wendland_dw_over_r, wendland_w
from .physics import (
    lennard_jones_wall,
    monaghan_viscosity,
    morris_viscosity_factor,
    pair_surface_force,
    shifting_pair_weight,
    riemann_acoustic,
    riemann_limited,
    tait_density,
    tait_pressure,
    tait_sound_speed,
)

# fast-math without 'nnan'/'ninf', so NaN checks keep working (performance.md)
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# scheme codes
CLASSIC, RIEMANN, RIEMANN_LIMITED = 0, 1, 2
SCHEMES = {"classic": CLASSIC, "riemann": RIEMANN, "riemann-limited": RIEMANN_LIMITED}
# wall models
NO_WALL, DUMMY, REPULSIVE = 0, 1, 2

# indices into the parameter array
(P_H, P_AD, P_SUPPORT2, P_RHO0, P_B, P_GAMMA, P_C0, P_GX, P_GY, P_ALPHA, P_BETA, P_MU, P_XSPH,
 P_ST_S, P_ST_R, P_LJ_R0, P_LJ_D, P_W0, P_NX, P_NY, P_LX, P_LY, P_SIGMA, P_PB,
 P_SHIFT, P_SHIFT_MAX, P_W_DX) = range(27)
N_PARAMS = 27
# surface-tension models
PAIRWISE, CSF = 0, 1
SURFACE_TENSION_MODELS = {"pairwise": PAIRWISE, "csf": CSF}
# CSF: a normal is valid where |g_i| > CSF_NORMAL_THRESHOLD / h (module docstring)
CSF_NORMAL_THRESHOLD = 0.1
# CSF: compensation of the missing outer half of the colour jump at a free surface,
# measured on the static-droplet Laplace test (module docstring, tests/test_csf.py)
CSF_FREE_SURFACE_FACTOR = 1.92
# CSF: the tangential curvature normalisation needs this share of the isotropic one
CSF_MIN_TANGENTIAL = 0.1
# shifting: below this kernel sum C_i = sum_j V_j W_ij a particle is near a free surface,
# and only the part of its shift along the surface is kept (Sun et al. 2017)
SHIFT_SURFACE_C = 0.9
# free-surface flag: div r below this marks a free-surface particle (2-D; colour_gradient)
FREE_SURFACE_DIV_R = 1.5
# neighbour-list slots per thread in the pair loop (a full list is flushed, so any count works)
LIST_CAPACITY = 256


def _compiled_sources_digest():
    """SHA-256 of the package sources that compiled code is built from."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in ("grid.py", "integrate.py", "kernels.py", "passes.py", "physics.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


SOURCES_DIGEST = _compiled_sources_digest()


class FeatureKeyedCache(FunctionCache):
    """numba's on-disk cache for factory-made functions, keyed on the feature set.

    numba keys a closure's cache entry on its pickled closure variables. Our
    closures call other jitted closures, and a pickled dispatcher carries a
    per-process random UUID, so the default key changed in every process and the
    passes were recompiled on every run (about 8 s). The key here is the feature
    tag plus a digest of every source file the compiled code comes from, so a
    change to any of them still invalidates the entry.
    """

    def __init__(self, py_func, tag):
        super().__init__(py_func)
        self._feature_tag = f"{tag}:{SOURCES_DIGEST}"

    def _index_key(self, sig, codegen):
        return sig, codegen.magic_tuple(), (self._feature_tag,)


def disk_cached(dispatcher, tag):
    """Attach a FeatureKeyedCache to a dispatcher made with cache=True."""
    if getattr(dispatcher, "_cache", None) is not None and not isinstance(dispatcher._cache, NullCache):
        dispatcher._cache = FeatureKeyedCache(dispatcher.py_func, tag)
    return dispatcher


class Features(NamedTuple):
    """What a scene needs compiled in; every field is a small int (a closure constant)."""

    scheme: int = RIEMANN_LIMITED
    artificial_viscosity: int = 1
    laminar_viscosity: int = 0
    surface_tension: int = 0
    xsph: int = 0
    wall: int = DUMMY
    shepard: int = 1
    periodic: int = 0  # bit 0: periodic in x, bit 1: periodic in y
    surface_tension_model: int = PAIRWISE  # with surface_tension on: PAIRWISE or CSF
    shifting: int = 0


def make_passes(features: Features, cache=True):
    """Compile the passes for one feature set; returns a namespace of jitted functions.

    `cache=False` skips numba's on-disk cache (needed to inspect the generated code)."""
    SCHEME = features.scheme
    USE_AV = bool(features.artificial_viscosity)
    USE_VISC = bool(features.laminar_viscosity)
    USE_ST = bool(features.surface_tension) and features.surface_tension_model == PAIRWISE  # pair force
    USE_XSPH = bool(features.xsph)
    USE_SHIFT = bool(features.shifting)
    WALL = features.wall
    PX = bool(features.periodic & 1)
    PY = bool(features.periodic & 2)
    N_SEGMENTS = 2 if PX else 1  # a periodic row can wrap into a second range

    jit_par = nb.njit(parallel=True, cache=cache, fastmath=FASTMATH, error_model="numpy")

    @jit_par
    def equation_of_state(rho, kind, prm, p, c):
        """Tait pressure and sound speed of every fluid particle."""
        rho0, b, gamma, c0 = prm[P_RHO0], prm[P_B], prm[P_GAMMA], prm[P_C0]
        pb = prm[P_PB]  # background pressure (0 with a free surface)
        for i in nb.prange(rho.shape[0]):
            if kind[i] == 0:
                p[i] = tait_pressure(rho[i], rho0, b, gamma) + pb
                c[i] = tait_sound_speed(rho[i], rho0, c0, gamma)

    @jit_par
    def dummy_wall_state(x, rho, p, c, kind, cell, cell_start, prm):
        """Wall pressure extrapolated from the fluid (Adami, Hu & Adams 2012):

        p_w = (sum_f p_f W_wf + g . sum_f rho_f (x_w - x_f) W_wf) / sum_f W_wf
        and the wall density from the inverse Tait equation, its sound speed from
        that density. A wall particle with no fluid in reach gets p = 0, rho = rho0.
        """
        h, a_d, s2 = prm[P_H], prm[P_AD], prm[P_SUPPORT2]
        gx, gy = prm[P_GX], prm[P_GY]
        rho0, b, gamma = prm[P_RHO0], prm[P_B], prm[P_GAMMA]
        nx = np.int64(prm[P_NX])
        ny = np.int64(prm[P_NY])
        lx, ly = prm[P_LX], prm[P_LY]
        for ii in nb.prange(x.shape[0]):
            i = np.int64(ii)  # prange indices are unsigned: keep integer arithmetic signed
            if kind[i] != 1:
                continue
            xi = x[i, 0]
            yi = x[i, 1]
            sw = 0.0
            spw = 0.0
            shx = 0.0
            shy = 0.0
            ci = cell[i]
            for row in range(-REACH, REACH + 1):
                for seg in range(N_SEGMENTS):
                    first, end = neighbour_span(ci, row, seg, nx, ny, PX, PY)
                    for j in range(cell_start[first], cell_start[end]):
                        if kind[j] != 0:
                            continue
                        dx = minimum_image(xi - x[j, 0], lx, PX)
                        dy = minimum_image(yi - x[j, 1], ly, PY)
                        r2 = dx * dx + dy * dy
                        if r2 >= s2:
                            continue
                        w = wendland_w(np.sqrt(r2), h, a_d)
                        sw += w
                        spw += p[j] * w
                        shx += rho[j] * dx * w
                        shy += rho[j] * dy * w
            if sw > 0.0:
                pw = (spw + gx * shx + gy * shy) / sw
                pw = max(pw, -0.5 * b)  # keep the inverse EOS defined
            else:
                pw = 0.0
            p[i] = pw
            rho[i] = tait_density(pw - prm[P_PB], rho0, b, gamma)
            c[i] = tait_sound_speed(rho[i], rho0, prm[P_C0], gamma)

    jit_inline = nb.njit(inline="always", cache=cache, fastmath=FASTMATH, error_model="numpy")

    @jit_inline
    def pair_sums(i, nbr, count, x, v, rho, p, c, m, kind, prm, sums):
        """Add the pair terms of fluid particle i over its listed neighbours to `sums`.

        sums = (sum V_j (v_i - v*).gradW, a_x, a_y, F_x, F_y, xsph_x, xsph_y,
        shifting: sum V_j W_ij, sum V_j gradW, sum V_j [1 + R (W/W(dx))^n] gradW), with
        (p*, v*) from the pair Riemann problem along n = -e_ij, or pair averages
        for the classic scheme (physics.md, "Discrete balance equations").
        Dummy wall neighbours enter with the mirror velocity -v_i. The loop
        stores nothing to memory, which lets LLVM vectorise it; the surface
        tension pairs are handled by `surface_sums` over their own list.
        """
        h, a_d = prm[P_H], prm[P_AD]
        alpha, beta, mu = prm[P_ALPHA], prm[P_BETA], prm[P_MU]
        lj_r0, lj_d = prm[P_LJ_R0], prm[P_LJ_D]
        lx, ly = prm[P_LX], prm[P_LY]
        gx, gy = prm[P_GX], prm[P_GY]
        w_dx = prm[P_W_DX]
        s_rho, s_ax, s_ay, s_fx, s_fy, s_xx, s_xy, s_c, s_gx, s_gy, s_tx, s_ty = sums
        xi = x[i, 0]
        yi = x[i, 1]
        vix = v[i, 0]
        viy = v[i, 1]
        rhoi = rho[i]
        inv_rhoi = 1.0 / rhoi
        pi_ = p[i]
        ci_ = c[i]
        for k in range(count):
            j = nbr[k]
            dx = minimum_image(xi - x[j, 0], lx, PX)
            dy = minimum_image(yi - x[j, 1], ly, PY)
            r2 = dx * dx + dy * dy
            kj = kind[j]
            r = np.sqrt(r2)
            if WALL == 2 and kj == 2:
                f = lennard_jones_wall(r, lj_r0, lj_d)
                s_ax += f * dx
                s_ay += f * dy
                continue
            inv_r = 1.0 / r
            ex = dx * inv_r
            ey = dy * inv_r
            if kj == 0:
                vjx = v[j, 0]
                vjy = v[j, 1]
            else:  # dummy wall: mirror velocity 2 v_wall - v_i with v_wall = 0
                vjx = -vix
                vjy = -viy
            rhoj = rho[j]
            pj = p[j]
            cj = c[j]
            mj = m[j]
            fw = wendland_dw_over_r(r, h, a_d)
            gradx = fw * dx
            grady = fw * dy
            rho_bar = 0.5 * (rhoi + rhoj)
            if SCHEME == 0:
                p_star = 0.5 * (pi_ + pj)
                vsx = 0.5 * (vix + vjx)
                vsy = 0.5 * (viy + vjy)
            else:
                u_l = -(vix * ex + viy * ey)
                u_r = -(vjx * ex + vjy * ey)
                # the Riemann u* carries a pressure-difference term, a density diffusion;
                # it must not act on the hydrostatic part p_i - p_j = rhobar g . x_ij, or it
                # slowly decompresses a fluid at rest (the pool's surface rose 1.5 cm/s).
                # Shifting both states by half of it leaves (p_L + p_R)/2 as it was. (The
                # same correction as delta-SPH's, Antuono et al. 2012; docs/stability.md.)
                dp_h = 0.5 * rho_bar * (gx * dx + gy * dy)
                if SCHEME == 1:
                    p_star, u_star = riemann_acoustic(u_l, u_r, pi_ - dp_h, pj + dp_h, rhoi * ci_, rhoj * cj)
                else:
                    p_star, u_star = riemann_limited(u_l, u_r, pi_ - dp_h, pj + dp_h, rho_bar, 0.5 * (ci_ + cj))
                # density-weighted pair average, corrected along n = -e_ij
                wi = rhoi / (rhoi + rhoj)
                vbx = wi * vix + (1.0 - wi) * vjx
                vby = wi * viy + (1.0 - wi) * vjy
                dn = u_star + (vbx * ex + vby * ey)  # u* - vbar . n
                vsx = vbx - dn * ex
                vsy = vby - dn * ey
            vol_j = mj / rhoj
            s_rho += vol_j * ((vix - vsx) * gradx + (viy - vsy) * grady)
            fp = -2.0 * vol_j * p_star * inv_rhoi
            if USE_AV:
                vxx = (vix - vjx) * dx + (viy - vjy) * dy
                fp -= mj * monaghan_viscosity(vxx, r2, h, 0.5 * (ci_ + cj), rho_bar, alpha, beta)
            s_ax += fp * gradx
            s_ay += fp * grady
            if USE_VISC:
                fv = morris_viscosity_factor(mj, mu, mu, rhoi, rhoj, fw * r2, r2, h)
                s_ax += fv * (vix - vjx)
                s_ay += fv * (viy - vjy)
            if USE_XSPH or USE_SHIFT:
                w = wendland_w(r, h, a_d)
            if USE_XSPH and kj == 0:
                wx = mj / rho_bar * w
                s_xx += wx * (vjx - vix)
                s_xy += wx * (vjy - viy)
            if USE_SHIFT:  # walls count as volume: nobody is shifted into a wall
                s_c += vol_j * w
                s_gx += vol_j * gradx
                s_gy += vol_j * grady
                ws = vol_j * shifting_pair_weight(w, w_dx)
                s_tx += ws * gradx
                s_ty += ws * grady
        return s_rho, s_ax, s_ay, s_fx, s_fy, s_xx, s_xy, s_c, s_gx, s_gy, s_tx, s_ty

    @jit_inline
    def surface_sums(i, nbr, count, st_nbr, x, kind, prm, fx, fy):
        """Pairwise surface-tension force on fluid particle i, sum_j F_ij (physics.md,
        "Surface tension"), over the fluid neighbours within the range R: these are
        first copied to `st_nbr` so the force loop runs only where the force acts."""
        st_s, st_r = prm[P_ST_S], prm[P_ST_R]
        st_r2 = st_r * st_r
        lx, ly = prm[P_LX], prm[P_LY]
        xi = x[i, 0]
        yi = x[i, 1]
        n_st = 0
        for k in range(count):
            j = nbr[k]
            dx = minimum_image(xi - x[j, 0], lx, PX)
            dy = minimum_image(yi - x[j, 1], ly, PY)
            st_nbr[n_st] = j
            n_st += np.int64((dx * dx + dy * dy < st_r2) & (kind[j] == 0))
        for k in range(n_st):
            j = st_nbr[k]
            dx = minimum_image(xi - x[j, 0], lx, PX)
            dy = minimum_image(yi - x[j, 1], ly, PY)
            r = np.sqrt(dx * dx + dy * dy)
            f = pair_surface_force(r, st_r, st_s) / r
            fx += f * dx
            fy += f * dy
        return fx, fy

    @jit_inline
    def neighbour_chunk(i, nbr, count, st_nbr, x, v, rho, p, c, m, kind, prm, sums):
        """All pair terms of particle i over one chunk of its neighbour list."""
        sums = pair_sums(i, nbr, count, x, v, rho, p, c, m, kind, prm, sums)
        if USE_ST:
            s_rho, s_ax, s_ay, s_fx, s_fy, s_xx, s_xy, s_c, s_gx, s_gy, s_tx, s_ty = sums
            s_fx, s_fy = surface_sums(i, nbr, count, st_nbr, x, kind, prm, s_fx, s_fy)
            sums = (s_rho, s_ax, s_ay, s_fx, s_fy, s_xx, s_xy, s_c, s_gx, s_gy, s_tx, s_ty)
        return sums

    @jit_inline
    def shifting_velocity(ci, gx, gy, tx, ty, prm):
        """The shifting drift -A h U [sum_j V_j (1 + R (W/W(dx))^n) gradW] of one particle
        (physics.shifting_pair_weight), capped at U. Near a free surface (kernel sum
        C_i below SHIFT_SURFACE_C) its component along the surface normal -gradC is
        removed, so the surface neither swells nor shrinks."""
        k = prm[P_SHIFT]
        ux = -k * tx
        uy = -k * ty
        if ci < SHIFT_SURFACE_C:
            g2 = gx * gx + gy * gy
            if g2 > 0.0:
                un = (ux * gx + uy * gy) / g2
                ux -= un * gx
                uy -= un * gy
        cap = prm[P_SHIFT_MAX]
        u2 = ux * ux + uy * uy
        if u2 > cap * cap:
            scale = cap / np.sqrt(u2)
            ux *= scale
            uy *= scale
        return ux, uy

    @jit_par
    def fluid_rates(x, v, rho, p, c, m, kind, cell, cell_start, prm, acc, drho, xsph, nbr):
        """The fused pair loop: continuity, momentum, viscosity, surface tension, XSPH.

        Continuity: drho_i/dt = 2 rho_i sum_j V_j (v_i - v*_ij) . grad_i W_ij
        Momentum:   dv_i/dt = -2 sum_j m_j p*_ij/(rho_i rho_j) grad_i W_ij
                              - sum_j m_j Pi_ij grad_i W_ij + g + sum_j F_ij/m_i
        Each thread first lists the candidates inside the support without a
        branch (about half of the 5 x 5 block's candidates), in its own row of `nbr`,
        then runs the pair terms over that list: the unpredictable distance
        test no longer guards the expensive part. A full list is flushed early.
        """
        s2 = prm[P_SUPPORT2]
        gx, gy = prm[P_GX], prm[P_GY]
        eps = prm[P_XSPH]
        nx = np.int64(prm[P_NX])
        ny = np.int64(prm[P_NY])
        lx, ly = prm[P_LX], prm[P_LY]
        cap = nbr.shape[2]
        for ii in nb.prange(x.shape[0]):
            i = np.int64(ii)
            if kind[i] != 0:
                continue
            tid = nb.get_thread_id()
            lst = nbr[tid, 0]
            st_lst = nbr[tid, 1]
            xi = x[i, 0]
            yi = x[i, 1]
            sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            count = 0
            ci = cell[i]
            for row in range(-REACH, REACH + 1):
                for seg in range(N_SEGMENTS):
                    first, end = neighbour_span(ci, row, seg, nx, ny, PX, PY)
                    for j in range(cell_start[first], cell_start[end]):
                        dx = minimum_image(xi - x[j, 0], lx, PX)
                        dy = minimum_image(yi - x[j, 1], ly, PY)
                        r2 = dx * dx + dy * dy
                        lst[count] = j
                        count += np.int64((r2 < s2) & (r2 > 0.0))  # r2 = 0 only for i itself
                        if count == cap:
                            sums = neighbour_chunk(i, lst, count, st_lst, x, v, rho, p, c, m, kind, prm, sums)
                            count = 0
            (s_rho, s_ax, s_ay, s_fx, s_fy, s_xx, s_xy, s_c, s_gx, s_gy, s_tx, s_ty) = neighbour_chunk(
                i, lst, count, st_lst, x, v, rho, p, c, m, kind, prm, sums)
            mi = m[i]
            drho[i] = 2.0 * rho[i] * s_rho
            acc[i, 0] = s_ax + gx + s_fx / mi
            acc[i, 1] = s_ay + gy + s_fy / mi
            # position correction velocity: XSPH and the shifting drift
            xsph[i, 0] = eps * s_xx
            xsph[i, 1] = eps * s_xy
            if USE_SHIFT:
                c_i = s_c + mi / rho[i] * prm[P_W0]
                ux, uy = shifting_velocity(c_i, s_gx, s_gy, s_tx, s_ty, prm)
                xsph[i, 0] += ux
                xsph[i, 1] += uy

    @jit_par
    def shepard_density(x, rho, m, kind, cell, cell_start, prm, out):
        """rho_i = sum_j m_j W_ij / sum_j V_j W_ij over fluid and dummy walls, self included
        (physics.md, "Shepard correction"); results go to `out` so every particle
        sees the old densities."""
        h, a_d, s2, w0 = prm[P_H], prm[P_AD], prm[P_SUPPORT2], prm[P_W0]
        nx = np.int64(prm[P_NX])
        ny = np.int64(prm[P_NY])
        lx, ly = prm[P_LX], prm[P_LY]
        for ii in nb.prange(x.shape[0]):
            i = np.int64(ii)
            if kind[i] != 0:
                out[i] = rho[i]
                continue
            xi = x[i, 0]
            yi = x[i, 1]
            num = m[i] * w0
            den = m[i] / rho[i] * w0
            ci = cell[i]
            for row in range(-REACH, REACH + 1):
                for seg in range(N_SEGMENTS):
                    first, end = neighbour_span(ci, row, seg, nx, ny, PX, PY)
                    for j in range(cell_start[first], cell_start[end]):
                        if j == i or kind[j] == 2:
                            continue
                        dx = minimum_image(xi - x[j, 0], lx, PX)
                        dy = minimum_image(yi - x[j, 1], ly, PY)
                        r2 = dx * dx + dy * dy
                        if r2 >= s2:
                            continue
                        w = wendland_w(np.sqrt(r2), h, a_d)
                        num += m[j] * w
                        den += m[j] / rho[j] * w
            out[i] = num / den

    @jit_par
    def colour_gradient(x, rho, m, kind, cell, cell_start, prm, colour):
        """Volume moments of each fluid particle over fluid and dummy-wall neighbours j
        (repulsive boundary particles carry no volume), into the (N, 3) buffer `colour`:

        colour[i, :2] = g_i = sum_j V_j grad_i W_ij, the CSF colour gradient (module
                        docstring; Morris 2000, Adami, Hu & Adams 2010);
        colour[i, 2]  = div r_i = -sum_j V_j x_ij . grad_i W_ij, about the dimension (2)
                        inside the fluid and smaller where a free surface cuts the
                        support: below FREE_SURFACE_DIV_R the particle is on the free
                        surface (Lee et al. 2008, J. Comput. Phys. 227).
        Zero for non-fluid rows."""
        h, a_d, s2 = prm[P_H], prm[P_AD], prm[P_SUPPORT2]
        nx = np.int64(prm[P_NX])
        ny = np.int64(prm[P_NY])
        lx, ly = prm[P_LX], prm[P_LY]
        for ii in nb.prange(x.shape[0]):
            i = np.int64(ii)
            gx = 0.0
            gy = 0.0
            div = 0.0
            if kind[i] == 0:
                xi = x[i, 0]
                yi = x[i, 1]
                ci = cell[i]
                for row in range(-REACH, REACH + 1):
                    for seg in range(N_SEGMENTS):
                        first, end = neighbour_span(ci, row, seg, nx, ny, PX, PY)
                        for j in range(cell_start[first], cell_start[end]):
                            if kind[j] == 2:
                                continue
                            dx = minimum_image(xi - x[j, 0], lx, PX)
                            dy = minimum_image(yi - x[j, 1], ly, PY)
                            r2 = dx * dx + dy * dy
                            if r2 >= s2 or r2 == 0.0:
                                continue
                            f = m[j] / rho[j] * wendland_dw_over_r(np.sqrt(r2), h, a_d)
                            gx += f * dx
                            gy += f * dy
                            div -= f * r2
            colour[i, 0] = gx
            colour[i, 1] = gy
            colour[i, 2] = div

    @jit_par
    def csf_acceleration(x, rho, m, kind, cell, cell_start, prm, colour, acc):
        """Add the CSF acceleration sigma kappa_i g_i / rho_i (times the free-surface
        factor) to acc of every fluid particle with a valid normal; kappa_i from the
        normalised divergence of the unit normals (module docstring)."""
        h, a_d, s2 = prm[P_H], prm[P_AD], prm[P_SUPPORT2]
        sigma = prm[P_SIGMA] * CSF_FREE_SURFACE_FACTOR
        g_min2 = (CSF_NORMAL_THRESHOLD / h) ** 2
        dim = np.float64(x.shape[1])
        nx = np.int64(prm[P_NX])
        ny = np.int64(prm[P_NY])
        lx, ly = prm[P_LX], prm[P_LY]
        for ii in nb.prange(x.shape[0]):
            i = np.int64(ii)
            if kind[i] != 0:
                continue
            gix = colour[i, 0]
            giy = colour[i, 1]
            gi2 = gix * gix + giy * giy
            if gi2 <= g_min2:
                continue
            inv_gi = 1.0 / np.sqrt(gi2)
            mix = -gix * inv_gi
            miy = -giy * inv_gi
            xi = x[i, 0]
            yi = x[i, 1]
            num = 0.0
            den = 0.0
            den_t = 0.0
            ci = cell[i]
            for row in range(-REACH, REACH + 1):
                for seg in range(N_SEGMENTS):
                    first, end = neighbour_span(ci, row, seg, nx, ny, PX, PY)
                    for j in range(cell_start[first], cell_start[end]):
                        if kind[j] != 0:
                            continue
                        dx = minimum_image(xi - x[j, 0], lx, PX)
                        dy = minimum_image(yi - x[j, 1], ly, PY)
                        r2 = dx * dx + dy * dy
                        if r2 >= s2 or r2 == 0.0:
                            continue
                        gjx = colour[j, 0]
                        gjy = colour[j, 1]
                        gj2 = gjx * gjx + gjy * gjy
                        if gj2 <= g_min2:
                            continue
                        inv_gj = 1.0 / np.sqrt(gj2)
                        fw = m[j] / rho[j] * wendland_dw_over_r(np.sqrt(r2), h, a_d)
                        num += fw * ((-gjx * inv_gj - mix) * dx + (-gjy * inv_gj - miy) * dy)
                        xn = mix * dx + miy * dy
                        den -= fw * r2  # V_j r |grad W| (F <= 0)
                        den_t -= fw * (r2 - xn * xn)  # the same with x_ij projected on the surface
            if den_t > CSF_MIN_TANGENTIAL * den:
                s = sigma * (dim - 1.0) * num / (den_t * rho[i])
            elif den > 0.0:  # neighbours only along the normal: isotropic normalisation
                s = sigma * dim * num / (den * rho[i])
            else:
                s = 0.0
            acc[i, 0] += s * gix
            acc[i, 1] += s * giy

    class Passes:
        pass

    ns = Passes()
    ns.features = features
    for name, fn in [("equation_of_state", equation_of_state), ("dummy_wall_state", dummy_wall_state),
                     ("fluid_rates", fluid_rates),
                     ("shepard_density", shepard_density), ("pair_sums", pair_sums),
                     ("surface_sums", surface_sums), ("neighbour_chunk", neighbour_chunk),
                     ("shifting_velocity", shifting_velocity),
                     ("colour_gradient", colour_gradient), ("csf_acceleration", csf_acceleration)]:
        setattr(ns, name, disk_cached(fn, f"passes.{name}:{tuple(features)}"))
    return ns
