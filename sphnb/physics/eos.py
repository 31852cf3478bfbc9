"""Tait equation of state (docs/method.md, "Equation of state").

    p = B ((rho/rho0)^gamma - 1) + p_b,   B = rho0 c0^2 / gamma,   c = c0 (rho/rho0)^((gamma-1)/2)

p_b is the constant background pressure of closed flows (0 with a free surface).
`tait_stiffness` is the only place where B is computed.
"""
import numpy as np

from ..jit import term as jit

# sane density bounds, as ratios to rho0: a weakly compressible fluid beyond them has left the
# range the equation of state was chosen for (the run's health checks stop it, and a start that
# needs such a density is refused)
RHO_LOW, RHO_HIGH = 0.7, 1.5


def tait_stiffness(rho0, c0, gamma):
    """B = rho0 c0^2 / gamma."""
    return rho0 * c0 * c0 / gamma


@jit
def tait_pressure(rho, rho0, b, gamma):
    """p = B((rho/rho0)^gamma - 1) (without the background pressure).

    gamma = 7 (water, the default) takes four multiplications instead of a pow call,
    which made the equation of state several times slower."""
    x = rho / rho0
    if gamma == 7.0:
        x2 = x * x
        return b * (x2 * x2 * x2 * x - 1.0)
    return b * (x ** gamma - 1.0)


@jit
def tait_density(p, rho0, b, gamma):
    """Inverse of the Tait equation: rho = rho0 (1 + p/B)^(1/gamma)."""
    return rho0 * (1.0 + p / b) ** (1.0 / gamma)


@jit
def tait_sound_speed(rho, rho0, c0, gamma):
    """c = c0 (rho/rho0)^((gamma - 1)/2); a cube for gamma = 7."""
    x = rho / rho0
    if gamma == 7.0:
        return c0 * x * x * x
    return c0 * x ** (0.5 * (gamma - 1.0))


@jit
def tait_elastic_energy(rho, rho0, b, gamma, p_b):
    """Energy per unit mass stored by the equation of state, e(rho) = int_rho0^rho p/rho'^2 drho':

    e = B [ ((rho/rho0)^(gamma-1) - 1)/(rho0 (gamma - 1)) + 1/rho - 1/rho0 ] + p_b (1/rho0 - 1/rho).

    The first part is zero at rho0 and positive on both sides; the second is the work of
    the background pressure, -p_b times the change of volume per unit mass."""
    tait = b * (((rho / rho0) ** (gamma - 1.0) - 1.0) / (rho0 * (gamma - 1.0)) + 1.0 / rho - 1.0 / rho0)
    return tait + p_b * (1.0 / rho0 - 1.0 / rho)


def hydrostatic_density(depth, rho0, b, gamma, g):
    """The density at `depth` below a free surface of a Tait fluid in equilibrium, dp/dy = -rho g:

    rho = rho0 (1 + (gamma - 1)/gamma rho0 g depth / B)^(1/(gamma - 1))   (rho0 exp(rho0 g depth/B) for gamma = 1).

    (The simpler rho0 (1 + rho0 g depth / B)^(1/gamma) makes p linear in depth, which balances
    rho0 g rather than rho g: g H / (2 c0^2) of rho0 g H too little pressure at the bottom, 0.5 %
    in the 1 m hydrostatic tank at c0 = 31 m/s, enough to start it settling.)"""
    if gamma == 1.0:
        return rho0 * np.exp(rho0 * g * depth / b)
    return rho0 * (1.0 + (gamma - 1.0) / gamma * rho0 * g * depth / b) ** (1.0 / (gamma - 1.0))
