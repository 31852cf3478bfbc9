"""Speed of light for sphnb's default time step: its three pair passes against the fastest kernels
we could write for the same physics on this machine.

    python benchmarks/roofline.py [--case configs/splash.toml] [--threads 1,2] [--warm 0.45]
                                  [--repeat 20] [--json benchmarks/results/roofline.json]
                                  [--steps 5] [--sums64]

The default step (Verlet, riemann-reconstructed, kernel correction, artificial viscosity, XSPH,
pairwise surface tension, declumping, free-slip dummy walls) runs three pair passes: the first two
as gather passes (every particle sums its neighbours, sphnb.loops.gather_pass), the third visiting
every pair once over sphnb's colour-blocked cells (sphnb.loops.pair_once_pass):

  1 moments     g_i, M_i (div r_i its trace) -> B_i; H_i -> grad v_i = H_i B_i
  2 momentum    reconstructed (both supports full) or limited acoustic Riemann p*, kernel-corrected
                pressure force, Monaghan AV, pairwise surface tension within R, XSPH, declumping
  3 continuity  drho with the limited solver's v*, kernel-corrected gradient

The speed-of-light (SoL) kernels compute the same quantities by the same formulas (the same
free-slip mirror velocity for a wall particle, the same switch to the reconstructed solver on
div r, geometric wall volumes), written flat and tuned:

  * structure of arrays: x, y, vx, vy, rho, p, c, m, B (3 numbers, symmetric), grad v, ... one
    row each of one buffer with rows of a compile-time length, indexed unsigned, so that the
    compiler sees fixed distances between the arrays and no negative-index wraparound;
  * each pair once, over the same half stencil of the same cell grid: a particle's forward
    neighbours are 1 + REACH runs of consecutive rows (its own x-row, the rows above), and each run
    is one SIMD loop (256-bit, as LLVM picks for this CPU) over all its candidates, without a
    neighbour list: a candidate outside the support gets kernel weight 0 (masks, no branches;
    about 2.1 candidates per pair); a fluid particle keeps its sums
    in registers and adds each neighbour's share to the neighbour's row; a wall particle hands its
    fluid neighbours their terms with it (fluid-wall pairs one-sided), skipping runs without fluid;
  * one square root and one division per pair: 1/r, 1/(rho_a + rho_b) and the AV's
    1/(r^2 + 0.01 h^2) come out of one division, and v_a - v* in the continuity pass is rewritten
    so that its 1/r, 1/rho_sum and 1/c_sum do too; 1/rho, 1/m, V and the wall normals are
    computed per particle in each pass's O(N) prologue (timed), the cosine of the surface tension
    is a Chebyshev polynomial;
  * no reference counting inside the kernels (numba's _nrt=False);
  * each pass parallel with numba.prange over the colour classes of sphnb's cell blocks
    (sphnb.grid.block_schedule; a colour's blocks shared out by particle count), so no two
    threads write one particle.

Two precisions: float64, and float32 (inputs, terms and sums; --sums64 keeps float64 sums: the
vector width then halves). For float32 the positions are relative to the particle's cell (the
column difference times the cell side is added per candidate, the row offset per run), so that
separations keep float32's relative precision. Inputs are laid out before timing, as a code that
kept its state so would have them.

"Speed of light" here: these kernels' time per pass on the running splash. The SoL step is the
three SoL passes + sphnb's measured non-pair phases (sphnb's whole step minus its three passes:
sort, kicks, EOS, wall state, checks); "whole step vs speed of light" is sphnb's whole step / SoL
step. Also timed: the memory floor (the float64 momentum pass's prologue, reads and writes over
the same runs, without its arithmetic) and building an explicit each-pair-once CSR list (count +
fill: what a pass over a neighbour list would pay at every rebuild).
Before timing, both precisions are checked against sphnb's own passes on one state; float64 must
agree to 1e-9 of each field's scale. Timings are minima over --repeat interleaved rounds (the
machine is shared). Prints Markdown tables and writes JSON.
"""
import argparse
import json
import sys
import tempfile
import time
from collections import namedtuple
from pathlib import Path
from types import SimpleNamespace

import numba as nb
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphnb.case import load_case  # noqa: E402
from sphnb.grid import REACH  # noqa: E402
from sphnb.jit import FASTMATH  # noqa: E402
from sphnb.options import DUMMY_WALL, FLUID, Scheme, SurfaceTensionModel, WallModel  # noqa: E402
from sphnb.physics.correction import FULL_SUPPORT_DIV_R_SHARE  # noqa: E402
from sphnb.physics.shifting import FREE_SURFACE_DIV_R_SHARE  # noqa: E402
from sphnb.solver import Simulation  # noqa: E402
from sphnb.state import moment_columns  # noqa: E402

DIM = 2
U1 = np.uint64(1)
# the cosine of the surface-tension force: Chebyshev fits below each precision's rounding
COS_DEGREE = {np.float64: 18, np.float32: 12}

# The rows of the input buffer (dtype F, ncap entries each): x and y relative to the particle's
# cell for float32 (cx: the cell's column, as a number), absolute for float64 (cx unused); wx, wy
# absolute, for the wall normals; then what the prologues and the moments pass derive. And the rows
# of the sums buffer (dtype A).
IN_ROWS = ("x", "cx", "y", "wx", "wy", "vx", "vy", "rho", "p", "c", "m", "fl", "vol", "inv_rho", "inv_m", "nx", "ny",
           "bxx", "bxy", "byy", "gxx", "gxy", "gyx", "gyy", "gs", "div_r", "full")
SUM_ROWS = ("gx", "gy", "mxx", "mxy", "myy", "hxx", "hxy", "hyx", "hyy",  # moments: g, M, H
            "ax", "ay", "ux", "uy", "sdx", "sdy",  # momentum: a, the XSPH sum (then u), the declumping sum
            "s")  # continuity: drho / (2 rho), then drho


Knobs = namedtuple("Knobs", "inv_h h c_fw a_d s2 rho0 eta2 alpha beta gx gy st_s st_r2 inv_st_r xsph rd2 inv_wdc "
                             "dc_strength dc_cap tank_x tank_y div_lo div_hi sx sy")


def knobs(prm, gp, F):
    """The numbers the kernels read, in dtype F: F(r) = W'/r = c_fw (1 - q/2)^3, s2 = (2h)^2, eta2 =
    0.01 h^2; surface tension strength, range^2, 1/range; declumping below rd2, 1/W there, strength
    and cap; B blends from I at div r = div_lo to M^-1 at div_hi (the reconstruction needs div_hi);
    the cell sides sx, sy."""
    return Knobs(*[F(v) for v in (
        1.0 / prm.h, prm.h, -5.0 * prm.a_d / prm.h ** 2, prm.a_d, prm.support2, prm.wall_rho0, 0.01 * prm.h ** 2, prm.alpha,
        prm.beta, prm.gx, prm.gy, prm.pair_strength, prm.pair_range ** 2, 1.0 / prm.pair_range, prm.xsph,
        prm.declump_r2, 1.0 / prm.w_declump, prm.declump_strength, prm.shift_cap, prm.tank_x, prm.tank_y,
        FREE_SURFACE_DIV_R_SHARE * DIM, FULL_SUPPORT_DIV_R_SHARE * DIM, 1.0 / gp.ix, 1.0 / gp.iy)])


def cosine_polynomial(degree):
    """cos(1.5 pi q) on [0, 1] as even and odd polynomials in t = 2q - 1 (Chebyshev interpolation),
    highest power first, and the fit's largest error."""
    cheb = np.polynomial.chebyshev.Chebyshev.interpolate(lambda t: np.cos(0.75 * np.pi * (t + 1.0)), degree)
    mono = cheb.convert(kind=np.polynomial.Polynomial).coef
    t = np.linspace(-1.0, 1.0, 20001)
    err = float(np.abs(np.polynomial.polynomial.polyval(t, mono) - np.cos(0.75 * np.pi * (t + 1.0))).max())
    return tuple(mono[0::2][::-1]), tuple(mono[1::2][::-1]), err


# ------------------------------------------------------------------ the speed-of-light kernels


def make_sol(F, A, ncap):
    """The three passes with pair arithmetic in dtype F and sums in dtype A, for buffers of rows of
    ncap particles (a compile-time constant, so that the compiler sees fixed distances between the
    rows and vectorises the loops over a run of neighbours)."""
    RELATIVE = F == np.float32
    Z, ONE, HALF, QUARTER, TWO, THREE = (F(v) for v in (0.0, 1.0, 0.5, 0.25, 2.0, 3.0))
    AZ, AONE = A(0.0), A(1.0)
    even, odd, _ = cosine_polynomial(COS_DEGREE[F])
    EVEN, ODD = tuple(F(c) for c in even), tuple(F(c) for c in odd)
    (X, CX, Y, WX, WY, VX, VY, RHO, P, C, M, FL, VOL, INV_RHO, INV_M, NX, NY, BXX, BXY, BYY, GXX, GXY, GYX, GYY, GS,
     DIV_R, FULL) = (np.uint64(k * ncap) for k in range(len(IN_ROWS)))
    SUMS = tuple(np.uint64(k * ncap) for k in range(len(SUM_ROWS)))
    OGX, OGY, OMXX, OMXY, OMYY, OHXX, OHXY, OHYX, OHYY, OAX, OAY, OUX, OUY, OSDX, OSDY, OS = SUMS
    MOMENTS, MOMENTUM, CONTINUITY = SUMS[:9], SUMS[9:15], SUMS[15:]
    # no reference counting in the kernels (every array comes from outside): numba's increfs and
    # decrefs of the arrays handed to inlined helpers were not all pruned, 27 per pair
    jit = nb.njit(fastmath=FASTMATH, error_model="numpy", _nrt=False)
    inline = nb.njit(inline="always", fastmath=FASTMATH, error_model="numpy", _nrt=False)
    par = nb.njit(parallel=True, fastmath=FASTMATH, error_model="numpy")

    @inline
    def cos_three_half_pi(q):
        t = TWO * q - ONE
        u = t * t
        e = Z
        for c in EVEN:
            e = e * u + c
        o = Z
        for c in ODD:
            o = o * u + c
        return e + t * o

    @inline
    def separation(buf, j, xi, cxi, yo, K):
        """d = x_i - x_j; cell-relative: (x_i - x_j) + (column_i - column_j) side, y_i - y_j."""
        if RELATIVE:
            return (xi - buf[X + j]) + K.sx * (cxi - buf[CX + j]), yo - buf[Y + j]
        return xi - buf[X + j], yo - buf[Y + j]

    @inline
    def kernel(r2, K):
        """(r, F = W'/r, W, r^2); a candidate at r^2 = 0 or outside the support gets F = W = 0."""
        r2 = r2 if r2 > Z else K.s2
        r = np.sqrt(r2)
        q = r * K.inv_h
        t = max(ONE - HALF * q, Z)
        t2 = t * t
        return r, K.c_fw * t2 * t, K.a_d * t2 * t2 * (TWO * q + ONE), r2

    @inline
    def particle(buf, j):
        """What the terms read of particle j (0-8: v, rho, p, c, m, 1/rho, 1/m, V; 9-11: B;
        12-15: e.G e's grad v, full support; 16-18: fluid, wall normal)."""
        return (buf[VX + j], buf[VY + j], buf[RHO + j], buf[P + j], buf[C + j], buf[M + j], buf[INV_RHO + j],
                buf[INV_M + j], buf[VOL + j], buf[BXX + j], buf[BXY + j], buf[BYY + j], buf[GXX + j], buf[GS + j],
                buf[GYY + j], buf[FULL + j], buf[FL + j], buf[NX + j], buf[NY + j])

    @inline
    def neighbour_state(pa, pb):
        """v_b, or for a wall particle v_a mirrored in the wall (free slip); B_b, or B_a for a wall."""
        fluid_b = pb[16] > Z
        vn = TWO * (pa[0] * pb[17] + pa[1] * pb[18])
        vbx = pb[0] if fluid_b else pa[0] - vn * pb[17]
        vby = pb[1] if fluid_b else pa[1] - vn * pb[18]
        return (fluid_b, vbx, vby, pb[9] if fluid_b else pa[9], pb[10] if fluid_b else pa[10],
                pb[11] if fluid_b else pa[11])

    # ---------------------------------------------------------------- 1 volume moments

    @inline
    def moments_run(buf, out, j0, j1, xi, cxi, yo, pa, acc, K):
        """Fluid a over rows j0..j1-1, and each neighbour's share: g += V F d, M -= V F d (x) d (fluid
        and walls), H += V F (v_b - v_a) (x) d (fluid pairs)."""
        gx, gy, mxx, mxy, myy, hxx, hxy, hyx, hyy = acc
        vax, vay, vola = pa[0], pa[1], pa[8]
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            r, fw, w, r2 = kernel(dx * dx + dy * dy, K)
            flj = buf[FL + j]
            fa = fw * buf[VOL + j]  # a's weight V_b F
            fb = fw * vola * flj  # b's, V_a F (none for a wall)
            ha = fa * flj
            uvx = buf[VX + j] - vax
            uvy = buf[VY + j] - vay
            xx, xy, yy = dx * dx, dx * dy, dy * dy
            gx += A(fa * dx)
            gy += A(fa * dy)
            mxx -= A(fa * xx)
            mxy -= A(fa * xy)
            myy -= A(fa * yy)
            hxx += A(ha * uvx * dx)
            hxy += A(ha * uvx * dy)
            hyx += A(ha * uvy * dx)
            hyy += A(ha * uvy * dy)
            out[OGX + j] -= A(fb * dx)
            out[OGY + j] -= A(fb * dy)
            out[OMXX + j] -= A(fb * xx)
            out[OMXY + j] -= A(fb * xy)
            out[OMYY + j] -= A(fb * yy)
            out[OHXX + j] += A(fb * uvx * dx)
            out[OHXY + j] += A(fb * uvx * dy)
            out[OHYX + j] += A(fb * uvy * dx)
            out[OHYY + j] += A(fb * uvy * dy)
        return gx, gy, mxx, mxy, myy, hxx, hxy, hyx, hyy

    @inline
    def moments_wall_run(buf, out, j0, j1, xi, cxi, yo, pw, K):
        """A wall particle's share to its fluid neighbours j (x_j - x_i = -d)."""
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            r, fw, w, r2 = kernel(dx * dx + dy * dy, K)
            fa = fw * pw[8] * buf[FL + j]
            out[OGX + j] -= A(fa * dx)
            out[OGY + j] -= A(fa * dy)
            out[OMXX + j] -= A(fa * dx * dx)
            out[OMXY + j] -= A(fa * dx * dy)
            out[OMYY + j] -= A(fa * dy * dy)

    @par
    def moments_finish(kind, buf, out, K):
        """B = w M^-1 + (1 - w) I, w from div r = trace M; grad v = H B; for a wall B = I, the rest 0."""
        for i in nb.prange(kind.shape[0]):
            u = np.uint64(i)
            mxx, mxy, myy = out[OMXX + u], out[OMXY + u], out[OMYY + u]
            div_r = mxx + myy if kind[i] == FLUID else AZ
            w = min(max((div_r - K.div_lo) / (K.div_hi - K.div_lo), AZ), AONE)
            b0, b1, b2 = AONE, AZ, AONE
            if w > AZ:
                s = w / (mxx * myy - mxy * mxy)
                b0, b1, b2 = s * myy + (AONE - w), -s * mxy, s * mxx + (AONE - w)
            hxx, hxy, hyx, hyy = out[OHXX + u], out[OHXY + u], out[OHYX + u], out[OHYY + u]
            if kind[i] != FLUID:
                hxx = hxy = hyx = hyy = AZ
            buf[DIV_R + u] = div_r
            buf[BXX + u] = b0
            buf[BXY + u] = b1
            buf[BYY + u] = b2
            buf[GXX + u] = hxx * b0 + hxy * b1
            buf[GXY + u] = hxx * b1 + hxy * b2
            buf[GYX + u] = hyx * b0 + hyy * b1
            buf[GYY + u] = hyx * b1 + hyy * b2

    # ---------------------------------------------------------------- 2 momentum

    @inline
    def momentum_terms(dx, dy, r2, pa, pb, K):
        """Fluid a, neighbour b, d = x_a - x_b: the force per unit mass on a and on b, the XSPH sums of
        a and b, the declumping sums of a and b (12 numbers, 0 outside the support)."""
        (vax, vay, rho_a, p_a, c_a, m_a, inv_rho_a, inv_m_a, vol_a, bxx_a, bxy_a, byy_a, gxx_a, gs_a, gyy_a,
         full_a, _, _, _) = pa
        (_, _, rho_b, p_b, c_b, m_b, inv_rho_b, inv_m_b, vol_b, _, _, _, gxx_b, gs_b, gyy_b, full_b, _, _, _) = pb
        fluid_b, vbx, vby, bxx_b, bxy_b, byy_b = neighbour_state(pa, pb)
        r, fw, w, r2 = kernel(r2, K)
        vabx, vaby = vax - vbx, vay - vby
        vd = vabx * dx + vaby * dy
        rho_sum, c_sum = rho_a + rho_b, c_a + c_b
        e = r2 + K.eta2
        inv = ONE / (r * rho_sum * e)  # the one division: 1/r, 1/rho_sum and 1/(r^2 + 0.01 h^2)
        inv_r, inv_rs, inv_e = rho_sum * e * inv, r * e * inv, r * rho_sum * inv
        # p*: the reconstructed solver where both supports are full (the states reconstructed to the
        # midpoint with grad v, the jump limited), the limited one elsewhere; (U_L - U_R) r = -v_ab.d
        nd = -vd
        nrec = nd + HALF * ((gxx_a + gxx_b) * dx * dx + (gs_a + gs_b) * dx * dy + (gyy_a + gyy_b) * dy * dy)
        nlim = Z if nrec * nd <= Z else (nrec if abs(nrec) < abs(nd) else nd)
        du = nd * inv_r
        diss = HALF * c_sum * nlim * inv_r if full_a * full_b > Z else min(THREE * max(du, Z), HALF * c_sum) * du
        p_star = HALF * (p_a + p_b) + QUARTER * rho_sum * diss
        # pressure along B_ab grad W (the mean B of a fluid pair, B_a for a wall); AV on approach
        gcx = HALF * fw * ((bxx_a + bxx_b) * dx + (bxy_a + bxy_b) * dy)
        gcy = HALF * fw * ((bxy_a + bxy_b) * dx + (byy_a + byy_b) * dy)
        fpa = -TWO * vol_b * p_star * inv_rho_a
        fpb = TWO * vol_a * p_star * inv_rho_b
        mu = K.h * min(vd, Z) * inv_e
        pi_fw = mu * (K.beta * mu - K.alpha * HALF * c_sum) * TWO * inv_rs * fw
        # pairwise surface tension s cos(3 pi r / 2R) e within R, fluid pairs
        f_st = K.st_s * cos_three_half_pi(r * K.inv_st_r) * inv_r if fluid_b and r2 < K.st_r2 else Z
        fa = -m_b * pi_fw + f_st * inv_m_a
        fb = m_a * pi_fw - f_st * inv_m_b
        # XSPH m_b / rhobar W (v_b - v_a) and declumping V_b ((W / W_dc)^4 - 1) F d, fluid pairs
        xw = TWO * w * inv_rs if fluid_b else Z
        qd = w * K.inv_wdc
        wd = (qd * qd * qd * qd - ONE) * fw if fluid_b and r2 < K.rd2 else Z
        return (fpa * gcx + fa * dx, fpa * gcy + fa * dy, fpb * gcx + fb * dx, fpb * gcy + fb * dy,
                -m_b * xw * vabx, -m_b * xw * vaby, m_a * xw * vabx, m_a * xw * vaby,
                vol_b * wd * dx, vol_b * wd * dy, -vol_a * wd * dx, -vol_a * wd * dy)

    @inline
    def momentum_run(buf, out, j0, j1, xi, cxi, yo, pa, acc, K):
        ax, ay, ux, uy, sx, sy = acc
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            t = momentum_terms(dx, dy, dx * dx + dy * dy, pa, particle(buf, j), K)
            ax += A(t[0])
            ay += A(t[1])
            ux += A(t[4])
            uy += A(t[5])
            sx += A(t[8])
            sy += A(t[9])
            out[OAX + j] += A(t[2])  # a wall's rows too: the finish clears them
            out[OAY + j] += A(t[3])
            out[OUX + j] += A(t[6])
            out[OUY + j] += A(t[7])
            out[OSDX + j] += A(t[10])
            out[OSDY + j] += A(t[11])
        return ax, ay, ux, uy, sx, sy

    @inline
    def momentum_wall_run(buf, out, j0, j1, xi, cxi, yo, pw, K):
        """A wall particle: each fluid neighbour j's terms with it (x_j - x_i = -d)."""
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            t = momentum_terms(-dx, -dy, dx * dx + dy * dy, particle(buf, j), pw, K)
            fluid_j = buf[FL + j] > Z
            out[OAX + j] += A(t[0]) if fluid_j else AZ
            out[OAY + j] += A(t[1]) if fluid_j else AZ

    @par
    def momentum_finish(kind, buf, out, K):
        """a += g; u = eps XSPH sum + the capped declumping velocity; 0 for a wall."""
        for i in nb.prange(kind.shape[0]):
            u = np.uint64(i)
            f = kind[i] == FLUID
            dx = -K.dc_strength * out[OSDX + u]
            dy = -K.dc_strength * out[OSDY + u]
            d = np.sqrt(dx * dx + dy * dy)
            if d > K.dc_cap:
                dx, dy = dx * (K.dc_cap / d), dy * (K.dc_cap / d)
            out[OAX + u] = out[OAX + u] + K.gx if f else AZ
            out[OAY + u] = out[OAY + u] + K.gy if f else AZ
            out[OUX + u] = K.xsph * out[OUX + u] + dx if f else AZ
            out[OUY + u] = K.xsph * out[OUY + u] + dy if f else AZ

    # ---------------------------------------------------------------- 3 continuity

    @inline
    def continuity_terms(dx, dy, r2, pa, pb, K):
        """(a's share, b's share) of the continuity sum with the limited solver's v*:
        V_b (v_a - v*).B_ab grad W and -V_a (v_b - v*).B_ab grad W, where
        v_a - v* = (1 - w_a) v_ab + k e and v_b - v* = -w_a v_ab + k e, w_a = rho_a / rho_sum,
        k = u* + vbar.e = (w_a - 1/2) v_ab.e + 2 (p_a - p_b - rhobar g.d) / (rho_sum c_sum)."""
        fluid_b, vbx, vby, bxx_b, bxy_b, byy_b = neighbour_state(pa, pb)
        r, fw, w, r2 = kernel(r2, K)
        vabx, vaby = pa[0] - vbx, pa[1] - vby
        rho_sum, c_sum = pa[2] + pb[2], pa[4] + pb[4]
        inv = ONE / (r * rho_sum * c_sum)  # the one division
        inv_r = rho_sum * c_sum * inv
        w_a = pa[2] * r * c_sum * inv
        gcx = HALF * ((pa[9] + bxx_b) * dx + (pa[10] + bxy_b) * dy)
        gcy = HALF * ((pa[10] + bxy_b) * dx + (pa[11] + byy_b) * dy)
        dp = pa[3] - pb[3] - HALF * rho_sum * (K.gx * dx + K.gy * dy)
        va_gc = vabx * gcx + vaby * gcy
        d_gc = dx * gcx + dy * gcy
        ke = (w_a - HALF) * (vabx * dx + vaby * dy) * d_gc * inv_r * inv_r + TWO * dp * d_gc * inv
        return pb[8] * fw * ((ONE - w_a) * va_gc + ke), pa[8] * fw * (w_a * va_gc - ke)

    @inline
    def continuity_run(buf, out, j0, j1, xi, cxi, yo, pa, acc, K):
        s = acc[0]
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            sa, sb = continuity_terms(dx, dy, dx * dx + dy * dy, pa, particle(buf, j), K)
            s += A(sa)
            out[OS + j] += A(sb)  # a wall's rows too: the finish clears them
        return (s,)

    @inline
    def continuity_wall_run(buf, out, j0, j1, xi, cxi, yo, pw, K):
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            sa, sb = continuity_terms(-dx, -dy, dx * dx + dy * dy, particle(buf, j), pw, K)
            out[OS + j] += A(sa) if buf[FL + j] > Z else AZ

    @par
    def continuity_finish(kind, buf, out, K):
        for i in nb.prange(kind.shape[0]):
            u = np.uint64(i)
            out[OS + u] = A(2.0) * buf[RHO + u] * out[OS + u] if kind[i] == FLUID else AZ

    # ---------------------------------------------------------------- the memory floor

    @inline
    def floor_run(buf, out, j0, j1, xi, cxi, yo, pa, acc, K):
        """The momentum pass's reads and writes over the same runs, without its arithmetic."""
        ax, ay, ux, uy, sx, sy = acc
        for j in range(j0, j1):
            dx, dy = separation(buf, j, xi, cxi, yo, K)
            q = particle(buf, j)
            s = A(dx + dy + q[0] + q[1] + q[2] + q[3] + q[4] + q[5] + q[6] + q[7] + q[8] + q[9] + q[10] + q[11]
                  + q[12] + q[13] + q[14] + q[15] + q[16] + q[17] + q[18])
            ax += s
            ay += s
            ux += s
            uy += s
            sx += s
            sy += s
            out[OAX + j] += s
            out[OAY + j] += s
            out[OUX + j] += s
            out[OUY + j] += s
            out[OSDX + j] += s
            out[OSDY + j] += s
        return ax, ay, ux, uy, sx, sy

    @inline
    def no_wall_run(buf, out, j0, j1, xi, cxi, yo, pw, K):
        pass

    @jit
    def no_finish(kind, buf, out, K):
        pass

    # ---------------------------------------------------------------- the shell of a pass

    @inline
    def wall_normal(x, y, K):
        """The inward unit normal of a wall particle at (x, y) beside the tank [0, X] x [0, Y]."""
        nx = ONE if x < Z else (-ONE if x > K.tank_x else Z)
        ny = ONE if y < Z else (-ONE if y > K.tank_y else Z)
        s = ONE / np.sqrt(nx * nx + ny * ny)
        return nx * s, ny * s

    @par
    def prologue(kind, buf, out, K, rows):
        """1/rho, 1/m, V (m/rho fluid, m/rho0 wall), the fluid flag, the wall normal, e.G e's grad v,
        the full-support flag; the pass's sums cleared."""
        for i in nb.prange(kind.shape[0]):
            u = np.uint64(i)
            f = kind[i] == FLUID
            buf[FL + u] = ONE if f else Z
            buf[INV_RHO + u] = ONE / buf[RHO + u]
            buf[INV_M + u] = ONE / buf[M + u]
            buf[VOL + u] = buf[M + u] / (buf[RHO + u] if f else K.rho0)
            nx = ny = Z
            if kind[i] == DUMMY_WALL:
                nx, ny = wall_normal(buf[WX + u], buf[WY + u], K)
            buf[NX + u] = nx
            buf[NY + u] = ny
            buf[GS + u] = buf[GXY + u] + buf[GYX + u]
            buf[FULL + u] = ONE if f and buf[DIV_R + u] >= K.div_hi else Z
            for o in rows:
                out[o + u] = AZ

    @inline
    def run_of(dyc, u, ci, cs, nx, buf, K):
        """Rows j0..j1-1 of the dyc-th run of particle u's forward half stencil in cell ci (the later
        rows of its cell and the next REACH cells of its x-row, then the 2 REACH + 1 cells of row dyc
        above), and x_u, its cell column and y_u in that row's frame."""
        if dyc == 0:
            j0, j1 = u + U1, np.uint64(cs[ci + REACH + 1])
        else:
            c0 = ci + dyc * nx
            j0, j1 = np.uint64(cs[c0 - REACH]), np.uint64(cs[c0 + REACH + 1])
        if RELATIVE:
            return j0, j1, buf[X + u], buf[CX + u], buf[Y + u] - F(dyc) * K.sy
        return j0, j1, buf[X + u], Z, buf[Y + u]

    @par
    def wet_runs(cs, kind, nx, wet):
        """wet[c]: the run of cells that starts REACH cells before cell c holds fluid (the runs of a
        wall particle in c: wet[c] for its own row, wet[c + dyc nx] above)."""
        n = wet.shape[0]
        for c in nb.prange(REACH, n - REACH):
            w = False
            for j in range(cs[c - REACH], cs[c + REACH + 1]):
                w = w | (kind[j] == FLUID)
            wet[c] = w

    def make_pass(fluid_run, wall_run, rows, finish):
        """The pass: prologue, the pairs colour by colour, finish. A fluid particle carries its sums
        over its runs; a wall particle hands its fluid neighbours their terms with it."""
        start = tuple(AZ for _ in rows)

        @jit
        def block(b, blocks, cs, cell, kind, nx, buf, out, K, wet):
            for cy in range(blocks[b, 2], blocks[b, 3]):
                for i in range(cs[cy * nx + blocks[b, 0]], cs[cy * nx + blocks[b, 1]]):
                    u = np.uint64(i)
                    pa = particle(buf, u)
                    acc = start
                    for dyc in range(REACH + 1):
                        j0, j1, xi, cxi, yo = run_of(dyc, u, cell[i], cs, nx, buf, K)
                        if kind[i] == FLUID:
                            acc = fluid_run(buf, out, j0, j1, xi, cxi, yo, pa, acc, K)
                        elif wet[cell[i] + dyc * nx]:  # a wall particle's run with fluid in it
                            wall_run(buf, out, j0, j1, xi, cxi, yo, pa, K)
                    if kind[i] == FLUID:
                        for k in range(len(rows)):
                            out[rows[k] + u] += acc[k]

        @par
        def pairs(cs, cell, kind, nx, buf, out, K, plan, blocks, wet):
            """Colour by colour, each worker its run of blocks (plan[c, t] to plan[c, t + 1])."""
            for c in range(plan.shape[0]):
                for t in nb.prange(plan.shape[1] - 1):
                    for b in range(plan[c, t], plan[c, t + 1]):
                        block(b, blocks, cs, cell, kind, nx, buf, out, K, wet)

        def run(g, buf, out, K, plan, blocks, wet):
            prologue(g.kind, buf, out, K, rows)
            wet_runs(g.cell_start, g.kind, g.nx, wet)
            pairs(g.cell_start, g.cell, g.kind, g.nx, buf, out, K, plan, blocks, wet)
            finish(g.kind, buf, out, K)
        return run

    return SimpleNamespace(dtype=F, sums=A, ncap=ncap,
                           moments=make_pass(moments_run, moments_wall_run, MOMENTS, moments_finish),
                           momentum=make_pass(momentum_run, momentum_wall_run, MOMENTUM, momentum_finish),
                           continuity=make_pass(continuity_run, continuity_wall_run, CONTINUITY, continuity_finish),
                           floor=make_pass(floor_run, no_wall_run, MOMENTUM, no_finish))


# ------------------------------------------------------------------ inputs, schedule, CSR list


def lay_out(sim, F, ncap):
    """The input rows of sphnb's current state in dtype F (positions relative to the cell for
    float32). Not timed: a code built on this layout would keep its state so."""
    s, W, gp = sim.state, sim.state.work, sim.grid_params
    buf = np.zeros(len(IN_ROWS) * ncap, F)
    x, y, cx = s.x[:, 0], s.x[:, 1], W.cell % gp.nx
    if F == np.float32:
        x, y = x - (gp.ox + (cx - REACH) / gp.ix), y - (gp.oy + (W.cell // gp.nx - REACH) / gp.iy)
    for name, v in (("x", x), ("cx", cx), ("y", y), ("wx", s.x[:, 0]), ("wy", s.x[:, 1]), ("vx", s.v[:, 0]),
                    ("vy", s.v[:, 1]), ("rho", s.rho), ("p", W.p), ("c", W.c), ("m", s.m)):
        k = IN_ROWS.index(name) * ncap
        buf[k:k + s.n] = v
    return buf


@nb.njit
def share_blocks(blocks, colour_start, cs, nx, plan):
    """plan[c, t] to plan[c, t + 1]: the run of blocks of colour c that worker t takes, about equal
    in particles (as sphnb.loops.pair_once_pass shares them out)."""
    workers = plan.shape[1] - 1
    count = np.zeros(blocks.shape[0], np.int64)
    for b in range(blocks.shape[0]):
        for cy in range(blocks[b, 2], blocks[b, 3]):
            count[b] += cs[cy * nx + blocks[b, 1]] - cs[cy * nx + blocks[b, 0]]
    for c in range(colour_start.shape[0] - 1):
        b0, b1 = colour_start[c], colour_start[c + 1]
        total = count[b0:b1].sum()
        plan[c, 0] = b0
        t = 1
        before = 0
        for b in range(b0, b1):
            while t < workers and before * workers >= t * total:
                plan[c, t] = b
                t += 1
            before += count[b]
        plan[c, t:] = b1


class Sol:
    """One precision's kernels with their buffers on sphnb's current state."""

    def __init__(self, kernels, sim, workers):
        self.k, self.sim, self.workers = kernels, sim, workers
        self.refresh()

    def refresh(self):
        k, s, W = self.k, self.sim.state, self.sim.state.work
        self.buf = lay_out(self.sim, k.dtype, k.ncap)
        self.out = np.zeros(len(SUM_ROWS) * k.ncap, k.sums)
        self.K = knobs(self.sim.prm, self.sim.grid_params, k.dtype)
        self.g = SimpleNamespace(cell_start=W.cell_start, cell=W.cell, kind=s.kind, nx=self.sim.grid_params.nx)
        self.plan = np.zeros((W.colour_start.shape[0] - 1, self.workers + 1), np.int64)
        self.wet = np.zeros(W.cell_start.shape[0] - 2, np.bool_)

    def run(self, name):
        W = self.sim.state.work  # the blocks are shared out at every call, as in sphnb (timed)
        share_blocks(W.blocks, W.colour_start, W.cell_start, self.g.nx, self.plan)
        getattr(self.k, name)(self.g, self.buf, self.out, self.K, self.plan, W.blocks, self.wet)

    def fields(self):
        """The passes' results, named as in sphnb_fields."""
        n, c = self.sim.state.n, self.k.ncap
        r = lambda name: self.buf[IN_ROWS.index(name) * c:][:n]  # noqa: E731
        o = lambda name: self.out[SUM_ROWS.index(name) * c:][:n]  # noqa: E731
        return {"g_x": o("gx"), "g_y": o("gy"), "div_r": r("div_r"), "B_xx": r("bxx"), "B_xy": r("bxy"),
                "B_yy": r("byy"), "gradv_xx": r("gxx"), "gradv_xy": r("gxy"), "gradv_yx": r("gyx"),
                "gradv_yy": r("gyy"), "acc_x": o("ax"), "acc_y": o("ay"), "u_x": o("ux"), "u_y": o("uy"),
                "drho": o("s")}


@nb.njit(parallel=True)
def csr_pass(x, kind, cell, cs, nx, s2, scratch, counts, offsets, nbrs, fill):
    """Count (fill=False) or fill the each-pair-once CSR list: sphnb's forward walk from every row,
    kept within the support, wall-wall pairs dropped."""
    n, workers = x.shape[0], scratch.shape[0]
    for t in nb.prange(workers):
        lst = scratch[t]
        for i in range(t * n // workers, (t + 1) * n // workers):
            k, ci = 0, cell[i]
            for dyc in range(REACH + 1):
                c0 = ci + dyc * nx
                for j in range(i + 1 if dyc == 0 else cs[c0 - REACH], cs[c0 + REACH + 1]):
                    r2 = (x[i, 0] - x[j, 0]) ** 2 + (x[i, 1] - x[j, 1]) ** 2
                    lst[k] = j
                    k += np.int64((r2 < s2) & (r2 > 0.0) & ((kind[i] == FLUID) | (kind[j] == FLUID)))
            counts[i] = k
            if fill:
                nbrs[offsets[i]:offsets[i] + k] = lst[:k]


class Csr:
    """An explicit each-pair-once neighbour list of sphnb's current state (offsets, nbrs)."""

    def __init__(self, sim, workers):
        s, W = sim.state, sim.state.work
        self.args = (s.x, s.kind, W.cell, W.cell_start, sim.grid_params.nx, sim.prm.support2,
                     np.zeros((workers, W.nbr.shape[2]), np.int64), np.zeros(s.n, np.int64))
        self.offsets = np.zeros(s.n + 1, np.int64)
        csr_pass(*self.args, self.offsets, self.offsets, False)
        self.nbrs = np.zeros(int(self.args[-1].sum()) + 1, np.int64)
        self.build()
        self.pairs = int(self.offsets[-1])

    def build(self):
        csr_pass(*self.args, self.offsets, self.nbrs, False)
        self.offsets[1:] = np.cumsum(self.args[-1])
        csr_pass(*self.args, self.offsets, self.nbrs, True)


# ------------------------------------------------------------------ sphnb's side, checks, timing

PASSES = ("moments", "momentum", "continuity")
LABELS = {"memory floor": "memory floor (momentum's reads and writes, no arithmetic)",
          "CSR build": "each-pair-once CSR list build (count + fill)"}
CHECK_TOLERANCE = 1e-9


def sphnb_fields(sim):
    """sphnb's pass results on its state (rows in cell order)."""
    s, col = sim.state, sim.state.work.moments  # g_i, div r_i, B_i (row by row), grad v_i
    columns = moment_columns(DIM, True)
    b, gv = columns.correction, columns.velocity_gradient
    return {"g_x": col[:, 0], "g_y": col[:, 1], "div_r": col[:, DIM], "B_xx": col[:, b], "B_xy": col[:, b + 1],
            "B_yy": col[:, b + 3], "gradv_xx": col[:, gv], "gradv_xy": col[:, gv + 1], "gradv_yx": col[:, gv + 2],
            "gradv_yy": col[:, gv + 3], "acc_x": s.acc[:, 0], "acc_y": s.acc[:, 1], "u_x": s.drift[:, 0],
            "u_y": s.drift[:, 1], "drho": s.drho}


def sphnb_pass(sim, name):
    """One of the three pair passes of sphnb's step on its current state, called as the integrator calls it."""
    it, P, W = sim.integrator, sim.state.particles, sim.state.work
    S, args = it.fields(P, W), (sim.prm, sim.grid_params)
    sched = W.schedule
    if name == "moments":  # the passes the time loop runs (integrate.make_integrator)
        it.passes.volume_moments(S, *args, (W.moments,), W.nbr)
    elif name == "momentum":
        it.passes.momentum_rates(S, *args, (P.acc, P.drift), W.nbr)
    else:
        it.passes.continuity_once(S, *args, (P.drho,), W.nbr, sched)


def check_features(f):
    if (any(f.periodic) or f.dim != 2 or not f.verlet or f.wall != WallModel.DUMMY or not f.free_slip
            or f.scheme != Scheme.RIEMANN_RECONSTRUCTED or not f.kernel_correction or not f.artificial_viscosity
            or f.laminar_viscosity or f.surface_tension != SurfaceTensionModel.PAIRWISE or not f.xsph
            or not f.declumping or f.shifting or f.density_diffusion):
        raise SystemExit(f"the speed-of-light kernels implement the splash's features only, not {f}")


def check(sim, sols):
    """Both precisions against sphnb on one sorted state (sim.initialise evaluates sphnb's three
    passes there): max |SoL - sphnb| / max |sphnb| over fluid rows, per field."""
    sim.initialise()
    ref = {k: np.array(v) for k, v in sphnb_fields(sim).items()}
    fluid = sim.state.kind == FLUID
    errors = {}
    for name, sol in sols.items():
        sol.refresh()
        for p in PASSES:
            sol.run(p)
        got = sol.fields()
        errors[name] = {k: float(np.abs(np.asarray(got[k], np.float64)[fluid] - ref[k][fluid]).max()
                                 / max(float(np.abs(ref[k][fluid]).max()), 1e-300)) for k in ref}
    bad = {k: v for k, v in errors["f64"].items() if not v <= CHECK_TOLERANCE}
    if bad:
        raise SystemExit(f"the float64 speed-of-light kernels disagree with sphnb: {bad}")
    return errors


def best_ms(fn, inner=2):
    times = []
    for _ in range(inner):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * min(times)


def measure(sim, sols, threads, repeat, steps):
    """Minimum ms over `repeat` interleaved rounds at `threads` threads; each round advances sphnb
    by `steps` whole steps (timed), lays out the SoL inputs of that state, then times every pass."""
    nb.set_num_threads(threads)
    best = {}

    def keep(key, ms):
        best[key] = min(best.get(key, np.inf), ms)

    for _ in range(repeat):
        step0, t = sim.state.step, time.perf_counter()
        if sim.advance(1e9, steps) >= 10:
            raise SystemExit("sphnb's run failed during the timing")
        keep("sphnb step", 1e3 * (time.perf_counter() - t) / (sim.state.step - step0))
        for sol in sols.values():
            sol.workers = threads
            sol.refresh()
        for p in PASSES:
            keep(("sphnb", p), best_ms(lambda: sphnb_pass(sim, p)))
            for name, sol in sols.items():
                keep((name, p), best_ms(lambda: sol.run(p)))
        keep("memory floor", best_ms(lambda: sols["f64"].run("floor")))
        csr = Csr(sim, threads)
        keep("CSR build", best_ms(csr.build))
        best["pairs"] = csr.pairs
    return best


def summarise(best, variants):
    """Per pass and in total: ms, sphnb / SoL, M pair evaluations per s; SoL step = SoL passes +
    sphnb's non-pair phases (its whole step minus its three passes)."""
    cols = ["sphnb", *variants]
    ms = {p: {c: best[(c, p)] for c in cols} for p in PASSES}
    ms["three passes"] = {c: sum(ms[p][c] for p in PASSES) for c in cols}
    non_pair = best["sphnb step"] - ms["three passes"]["sphnb"]
    ms["non-pair phases (sphnb)"] = {c: non_pair for c in cols}
    ms["whole step"] = {c: ms["three passes"][c] + non_pair for c in cols}
    rows = {k: {"ms": v, "sphnb_over": {c: v["sphnb"] / v[c] for c in variants}} for k, v in ms.items()}
    for k in (*PASSES, "three passes"):  # each pass evaluates every pair once
        rows[k]["M_pairs_per_s"] = {c: best["pairs"] * (3 if k == "three passes" else 1) / ms[k][c] * 1e-3
                                    for c in cols}
    for k in ("memory floor", "CSR build"):
        rows[k] = {"ms": best[k], "M_pairs_per_s": best["pairs"] / best[k] * 1e-3}
    return rows


def print_table(results, names):
    v = list(names)
    print("| threads | phase | sphnb ms | " + " | ".join(f"SoL {names[c]} ms" for c in v) + " | "
          + " | ".join(f"sphnb / SoL {names[c]}" for c in v) + " | M pair evaluations/s (sphnb, "
          + ", ".join(names[c] for c in v) + ") |")
    print("|---|---|---|" + "---|" * (2 * len(v) + 1))
    for th, rows in results.items():
        for k, r in rows.items():
            if "sphnb_over" not in r:  # the float64 memory floor and the CSR list
                print(f"| {th} | {LABELS[k]} | | {r['ms']:.3f} |" + " |" * (2 * len(v) - 1)
                      + f" {r['M_pairs_per_s']:.0f} |")
                continue
            bold = "**" if k in ("three passes", "whole step") else ""
            rate = ", ".join(f"{x:.0f}" for x in r["M_pairs_per_s"].values()) if "M_pairs_per_s" in r else ""
            print(f"| {th} | {bold}{k}{bold} | {r['ms']['sphnb']:.3f} | " + " | ".join(f"{r['ms'][c]:.3f}" for c in v)
                  + " | " + " | ".join("" if k.startswith("non-pair") else f"{bold}{r['sphnb_over'][c]:.2f}{bold}"
                                       for c in v) + f" | {rate} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "configs/splash.toml"))
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--warm", type=float, default=0.45, help="simulated time advanced before timing (s)")
    ap.add_argument("--repeat", type=int, default=20, help="interleaved timing rounds")
    ap.add_argument("--steps", type=int, default=5, help="whole steps timed per round")
    ap.add_argument("--sums64", action="store_true", help="float64 sums for the float32 variant")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/roofline.json"))
    a = ap.parse_args()
    threads = [int(t) for t in a.threads.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_case(load_case(a.case), out_dir=Path(tmp) / "run")
        check_features(sim.features)
        sim.initialise()
        nb.set_num_threads(max(threads))
        while sim.state.t < a.warm - 1e-12:
            if sim.advance(a.warm, 100000) >= 10:
                raise SystemExit("the warm-up run failed")
        n, ncap = sim.state.n, -(-sim.state.n // 64) * 64
        f32_sums = np.float64 if a.sums64 else np.float32
        names = {"f64": "float64", "f32": f"float32 ({np.dtype(f32_sums).name} sums)"}
        kernels = {"f64": make_sol(np.float64, np.float64, ncap), "f32": make_sol(np.float32, f32_sums, ncap)}
        sols = {k: Sol(v, sim, max(threads)) for k, v in kernels.items()}
        errors = check(sim, sols)
        fluid = int(np.count_nonzero(sim.state.kind == FLUID))
        results = {th: summarise(measure(sim, sols, th, a.repeat, a.steps), list(sols)) for th in threads}
        pairs = Csr(sim, 1).pairs
    print(f"{a.case}, t = {a.warm} s: {n} particles ({fluid} fluid), {pairs} pairs within 2h counted once "
          f"(fluid-fluid, fluid-wall); numba {nb.__version__}, threading layer {nb.threading_layer()}\n")
    print(f"Check on one state: max |SoL - sphnb| / max |sphnb| over fluid rows (float64 must be "
          f"<= {CHECK_TOLERANCE:g}):\n")
    print("| field | " + " | ".join(names[k] for k in errors) + " |\n|---|" + "---|" * len(errors))
    for f in errors["f64"]:
        print(f"| {f} | " + " | ".join(f"{errors[k][f]:.1e}" for k in errors) + " |")
    print(f"\nMinimum of {a.repeat} interleaved rounds. Whole step: sphnb's measured step; the SoL step is the "
          "three SoL passes + sphnb's non-pair phases (sphnb's step minus its three passes).\n")
    print_table(results, names)
    for th, rows in results.items():
        print(f"\n{th} thread(s), whole step vs speed of light: " + ", ".join(
            f"{rows['whole step']['sphnb_over'][c]:.2f} ({names[c]})" for c in sols))
    out = {"case": a.case, "warm": a.warm, "particles": n, "fluid": fluid, "pairs": pairs, "repeat": a.repeat,
           "steps_per_round": a.steps, "variants": names, "check_tolerance": CHECK_TOLERANCE,
           "relative_errors": errors, "threads": {str(th): r for th, r in results.items()},
           "cos_fit_error": {names[k]: cosine_polynomial(COS_DEGREE[v.dtype])[2] for k, v in kernels.items()}}
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2))
    print(f"\nJSON: {a.json}")


if __name__ == "__main__":
    main()
