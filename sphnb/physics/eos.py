"""Tait equation of state (docs/method.md, "Equation of state").

    p = B ((rho/rho0)^gamma - 1) + p_b,   B = rho0 c0^2 / gamma,   c = c0 (rho/rho0)^((gamma-1)/2)

p_b is the constant background pressure of closed flows (0 with a free surface).
`tait_stiffness` is the only place where B is computed.

A material is one Tait fluid (`Material`: rho0, c0, gamma and its B). The run holds its
materials as a table (`material_table`, one row each, columns RHO0, C0, GAMMA, B) that
compiled code indexes by a particle's material id (`material_lookup`); dummy wall particles
take material 0.
"""
from typing import NamedTuple

import numpy as np

from ..jit import inline, term as jit

# sane density bounds, as ratios to rho0: a weakly compressible fluid beyond them has left the
# range the equation of state was chosen for (the run's health checks stop it, and a start that
# needs such a density is refused)
RHO_LOW, RHO_HIGH = 0.7, 1.5


def tait_stiffness(rho0, c0, gamma):
    """B = rho0 c0^2 / gamma."""
    return rho0 * c0 * c0 / gamma


class Material(NamedTuple):
    """A Tait fluid: reference density (kg/m^3), reference sound speed (m/s), exponent, and the
    stiffness B (Pa) they give."""

    rho0: float
    c0: float
    gamma: float
    b: float


# the columns of a material table
RHO0, C0, GAMMA, B = range(4)


def tait_material(rho0, c0, gamma):
    """The Material of a Tait fluid (B computed here, by tait_stiffness)."""
    return Material(float(rho0), float(c0), float(gamma), float(tait_stiffness(rho0, c0, gamma)))


def material_table(materials):
    """The (n, 4) table of a sequence of Materials, rows in order of their ids."""
    return np.array([[m.rho0, m.c0, m.gamma, m.b] for m in materials], dtype=np.float64).reshape(-1, 4)


@jit
def material_of(table, k):
    """Material k of a material table."""
    return Material(table[k, RHO0], table[k, C0], table[k, GAMMA], table[k, B])


def material_lookup(count):
    """(prm, table, ids, i) -> the Material of particle i, for a run of `count` materials (a
    compile-time constant): row ids[i] of the material table. A run of one material reads
    material 0 from the numbers prm carries by value (rho0, c0, gamma, b: the table's row 0),
    which the compiler holds as constants of the loop, not as loads from the table."""
    if count == 1:
        @inline
        def only(prm, table, ids, i):
            return Material(prm.rho0, prm.c0, prm.gamma, prm.b)
        return only

    @inline
    def by_id(prm, table, ids, i):
        return material_of(table, ids[i])
    return by_id


def each_material(table, material):
    """(Material, mask of its particles) for every material of the table (NumPy side)."""
    for k in range(table.shape[0]):
        yield Material(*(float(c) for c in table[k])), material == k


def tait_pressure_of(rho, material, table, p_b):
    """p of every particle in its own material (NumPy side), the background pressure included."""
    p = np.empty_like(rho)
    for mat, mine in each_material(table, material):
        p[mine] = tait_pressure(rho[mine], mat.rho0, mat.b, mat.gamma) + p_b
    return p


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
