"""Walls: dummy particles in layers (Adami, Hu & Adams 2012) and the paper's repulsive
boundary row (docs/method.md, "Walls").

A dummy wall particle w takes its pressure from the fluid f around it,
    p_w = (sum_f p_f W_wf + g . sum_f rho_f (x_w - x_f) W_wf) / sum_f W_wf,
clipped below at -B/2 so the inverse equation of state stays defined, and its density
from the inverse Tait equation. In the pair terms it moves with 2 v_wall - v_i = -v_i
(the tank is at rest), which makes the wall no-slip; with `tank.free_slip` the pair states
(Riemann solver, artificial viscosity) see v_i mirrored in the wall instead, and only the
laminar viscous term keeps -v_i.

A repulsive boundary particle pushes fluid particles closer than r0 away with the
Lennard-Jones-type force per unit mass D ((r0/r)^12 - (r0/r)^4) x_ij / r^2.
"""
from ..jit import inline, term as jit
from ..options import FLUID
from ..terms import FLUID_ONLY, REPULSIVE_ONLY, Term
from ..vec import axpy, dot, scale
from .balance import gravity
from .eos import tait_density, tait_sound_speed

# how far past the wall line a fluid particle may go before the run stops as a leak, in
# units of the dummy-layer spacing: the first dummy layer sits at half a spacing behind
# the wall line, and a fluid particle that reaches it has gone through the wall
DUMMY_PENETRATION = 0.5
# ... for the repulsive row, in units of the nearest-neighbour spacing: the row is the wall
REPULSIVE_PENETRATION = 0.25


@jit
def mirror_velocity(v_i):
    """2 v_wall - v_i with v_wall = 0: the no-slip image, for the laminar viscous term."""
    return scale(-1.0, v_i)


@jit
def wall_side(x_a, length):
    """The inward normal's component along one axis of a wall particle at coordinate x_a of
    a tank [0, length]: +1 below 0, -1 beyond length, 0 in between (not a wall on that axis)."""
    if x_a < 0.0:
        return 1.0
    if x_a > length:
        return -1.0
    return 0.0


@jit
def slip_mirror_velocity(v_i, n_w):
    """v_i - 2 (v_i . n_w) n_w: the image of v_i in a wall of unit normal n_w (free slip).

    The pair states (Riemann solver, artificial viscosity) see this image: only the part of
    v_i normal to the wall is reversed, so a fluid sliding along a wall meets no resistance.
    With the full image -v_i every pair along the wall whose direction has a component along
    the flow looks as if it approached or receded; the limited solver's dissipation acts on
    the approaching ones only, and the wall layer drags (in the dam break the particles next
    to the side wall fell at 0.18 m/s where the column beside them fell at 0.93 m/s)."""
    return axpy(v_i, -2.0 * dot(v_i, n_w), n_w)


@jit
def geometric_volume(m_j, rho_j, k_j, rho0):
    """The space particle j fills, for the sums that measure how full a support is (the colour
    gradient, div r, the moment matrix, the shifting gradient): V_j = m_j / rho_j for fluid, the
    tile area m_w / rho0 for a dummy wall particle. A wall particle takes its density from the
    fluid's pressure; with m_w / rho_w the floor under a still 1 m pool looked 0.5 % emptier than
    the fluid, and shifting drew the bottom row into it at 0.08 m/s."""
    return m_j / rho_j if k_j == FLUID else m_j / rho0


@jit
def wall_pressure(sum_w, sum_pw, sum_rho_x_w, gravity_vector, b):
    """p_w from the sums over the fluid neighbours (0 when there are none), clipped at -B/2."""
    if sum_w <= 0.0:
        return 0.0
    p = (sum_pw + dot(gravity_vector, sum_rho_x_w)) / sum_w
    return max(p, -0.5 * b)


@jit
def lennard_jones_wall(r, r0, strength):
    """The factor of x_ij in D ((r0/r)^12 - (r0/r)^4) x_ij / r^2 for r < r0, else 0."""
    if r >= r0:
        return 0.0
    q = r0 / r
    q2 = q * q
    q4 = q2 * q2
    return strength * (q4 * q4 * q4 - q4) / (r * r)


def dummy_wall_state_term(dim):
    """p_w, rho_w and c_w of a dummy wall particle w from the sums over its fluid neighbours:
    sum_f W_wf, sum_f p_f W_wf and sum_f rho_f (x_w - x_f) W_wf."""
    DIM = dim

    @inline
    def pair(q, own, prm, sums):
        s_w, s_pw, s_rx = sums
        return s_w + q.w, s_pw + q.p * q.w, axpy(s_rx, q.rho * q.w, q.d)

    @inline
    def finish(own, prm, sums):
        s_w, s_pw, s_rx = sums
        mat = own.material  # the wall particle's own (physics.eos: walls take material 0)
        p_w = wall_pressure(s_w, s_pw, s_rx, gravity(prm, DIM), mat.b)
        rho_w = tait_density(p_w - prm.p_b, mat.rho0, mat.b, mat.gamma)
        return p_w, rho_w, tait_sound_speed(rho_w, mat.rho0, mat.c0, mat.gamma)

    return Term("dummy wall state", FLUID_ONLY, needs={"w", "p", "rho"}, finish_own={"material"},
                sums=("wall_w", "wall_pw", "wall_rx"), pair=pair, reads=("wall_w", "wall_pw", "wall_rx"),
                writes=("p", "rho", "c"), finish=finish)


def repulsive_wall_term():
    """D ((r0/r)^12 - (r0/r)^4) x_ij / r^2 from a repulsive boundary particle (walls take no share)."""

    @inline
    def pair(q, own, prm, a):
        return axpy(a, lennard_jones_wall(q.r, prm.lj_r0, prm.lj_d), q.d)

    return Term("repulsive wall", REPULSIVE_ONLY, needs={"r"}, sums=("accel",), pair=pair, acoustic=True)
