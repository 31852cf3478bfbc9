"""The balance equations' own terms: continuity, the pressure force, gravity (docs/method.md,
"Balance equations").

    drho_i/dt = 2 rho_i sum_j V_j (v_i - v*_ij) . grad_i W_ij
    dv_i/dt   = -2 sum_j V_j p*_ij / rho_i  grad_i W_ij  + g  + (the other forces)

over fluid and dummy-wall neighbours j; with the kernel correction both sums take
B_ij grad_i W_ij (`grad_c`). p* and v* are symmetric in the pair and grad_i W_ij is
antisymmetric, which gives each term's mirrored share for j.
"""
from ..jit import inline, term
from ..terms import FLUID_AND_WALLS, Term
from ..vec import add, axpy, dot, sub, take


@term
def gravity(prm, dim):
    """The gravity vector of the run's parameters in `dim` dimensions (a compile-time constant;
    the parameters hold it per axis, sphnb.params)."""
    return take(prm.gx, prm.gy, prm.gz, dim)


def continuity_term():
    """The density rate; the sum s_i = sum_j V_j (v_i - v*) . grad_c becomes 2 rho_i s_i."""

    @inline
    def pair(q, own, prm, s):
        return s + q.vol * dot(sub(own.v, q.v_star), q.grad_c)

    @inline
    def mirror(q, own, prm, s):  # j's sum: V_i (v_j - v*) . grad_j W_ji, grad_j W_ji = -grad_i W_ij
        return s - own.vol * dot(sub(q.v_pair, q.v_star), q.grad_c)

    @inline
    def finish(own, prm, s):
        return 2.0 * own.rho * s

    return Term("continuity", FLUID_AND_WALLS, own={"v"}, mirror_own={"vol"}, finish_own={"rho"}, needs={"vol", "v_star", "grad_c", "v_pair"},
                sums=("drho",), pair=pair, mirror=mirror, reads=("drho",), writes=("drho",), finish=finish)


def pressure_term(kernel_correction):
    """-2 V_j p* / rho_i grad_i W_ij: along the kernel gradient, whose multiply it shares with
    artificial viscosity, or along B_ij grad_i W_ij with the kernel correction."""

    @inline
    def factor(q, own, prm):
        return -2.0 * q.vol * q.p_star * own.inv_rho

    @inline
    def mirror_factor(q, own, prm):  # on j: 2 V_i p* / rho_j along grad_i W_ij
        return 2.0 * own.vol * q.p_star / q.rho

    needs = {"vol", "p_star", "rho"}
    if not kernel_correction:
        return Term("pressure", FLUID_AND_WALLS, own={"inv_rho"}, mirror_own={"vol"}, needs=needs, sums=("accel",),
                    pair=factor, mirror=mirror_factor, along_gradient=True, acoustic=True)

    @inline
    def pair(q, own, prm, a):
        return axpy(a, factor(q, own, prm), q.grad_c)

    @inline
    def mirror(q, own, prm, a):
        return axpy(a, mirror_factor(q, own, prm), q.grad_c)

    return Term("pressure", FLUID_AND_WALLS, own={"inv_rho"}, mirror_own={"vol"}, needs=needs | {"grad_c"},
                sums=("accel",),
                pair=pair, mirror=mirror, acoustic=True)


def gravity_term(dim):
    """The body force g, added to the sums of the pair forces."""
    DIM = dim

    @inline
    def finish(own, prm, a):
        return add(a, gravity(prm, DIM))

    return Term("gravity", reads=("accel",), writes=("accel",), finish=finish)
