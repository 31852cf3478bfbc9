"""Artificial and laminar viscosity (docs/method.md, "Viscosity")."""
from ..jit import inline, term as jit
from ..options import FLUID
from ..terms import FLUID_AND_WALLS, Term
from ..vec import axpy, dot, sub
from .walls import mirror_velocity


@jit
def monaghan_viscosity(vx_dot_x, r2, h, c_bar, rho_bar, alpha, beta):
    """Artificial viscosity Pi_ij (Monaghan 1992), zero for separating pairs:

    mu = h v_ij.x_ij / (r^2 + 0.01 h^2),  Pi = (-alpha cbar mu + beta mu^2) / rhobar."""
    if vx_dot_x >= 0.0:
        return 0.0
    mu = h * vx_dot_x / (r2 + 0.01 * h * h)
    return (-alpha * c_bar * mu + beta * mu * mu) / rho_bar


@jit
def morris_viscosity_factor(m_j, mu_i, mu_j, rho_i, rho_j, x_dot_gradw, r2, h):
    """Laminar viscosity (Morris, Fox & Zhu 1997): dv_i/dt += factor v_ij with

    factor = m_j (mu_i + mu_j)/(rho_i rho_j) (x_ij . grad_i W_ij)/(r^2 + 0.01 h^2)."""
    return m_j * (mu_i + mu_j) / (rho_i * rho_j) * x_dot_gradw / (r2 + 0.01 * h * h)


def artificial_viscosity_term():
    """-m_j Pi_ij grad_i W_ij, with the pair-state velocity of a wall neighbour; Pi_ij is
    symmetric, so j gets m_i Pi_ij along grad_i W_ij."""

    @inline
    def pi(q, own, prm):
        return monaghan_viscosity(dot(sub(own.v, q.v_pair), q.d), q.r2, prm.h, 0.5 * (own.c + q.c), q.rho_bar,
                                  prm.alpha, prm.beta)

    @inline
    def factor(q, own, prm):
        return -q.m * pi(q, own, prm)

    @inline
    def mirror_factor(q, own, prm):
        return own.m * pi(q, own, prm)

    return Term("artificial viscosity", FLUID_AND_WALLS, own={"v", "c"}, mirror_own={"m"}, needs={"v_pair", "c", "m", "rho_bar"},
                sums=("accel",), pair=factor, mirror=mirror_factor, along_gradient=True, acoustic=True)


def laminar_viscosity_term(free_slip):
    """K_ij v_ij (Morris); a wall neighbour moves with the no-slip image -v_i, also with
    free-slip walls (only the pair states see the slip image)."""
    FREE_SLIP = free_slip

    @inline
    def wall_velocity(q, own):
        return q.v_pair if (q.kind == FLUID or not FREE_SLIP) else mirror_velocity(own.v)

    @inline
    def pair(q, own, prm, a):
        v_j = wall_velocity(q, own)
        return axpy(a, morris_viscosity_factor(q.m, prm.mu, prm.mu, own.rho, q.rho, q.fw * q.r2, q.r2, prm.h),
                    sub(own.v, v_j))

    @inline
    def mirror(q, own, prm, a):
        return axpy(a, morris_viscosity_factor(own.m, prm.mu, prm.mu, q.rho, own.rho, q.fw * q.r2, q.r2, prm.h),
                    sub(wall_velocity(q, own), own.v))

    return Term("laminar viscosity", FLUID_AND_WALLS, own={"v", "rho"}, mirror_own={"m"}, needs={"v_pair", "m", "rho", "fw"},
                sums=("accel",), pair=pair, mirror=mirror)
