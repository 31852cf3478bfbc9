"""Diagnostics of a state: the energy budget, mass and area, the free-surface flag.

The energy budget (docs/method.md, "Energy budget") counts every energy the discrete
equations exchange without loss:

    kinetic        sum 1/2 m |v|^2
    potential      -sum m x . g                    (zero at the origin)
    elastic        sum m e(rho), e = int p/rho^2 drho from the Tait equation, with the
                   work of the background pressure p_b (V0 - V) per particle
    surface        the surface-tension model's (physics.surface_tension): for the pairwise
                   model the sum over fluid pairs of phi(r_ij), the potential the pair force
                   derives from (its bulk part is large and negative, only changes matter);
                   for CSF 2 sigma sum_i V_i |g_i|, the colour-function form of sigma times
                   the interface length (the one-sided colour gradient integrates to half
                   the jump)

With the classic scheme and no artificial viscosity, XSPH, shifting or Shepard steps
their sum is conserved up to the time-integration error. The Riemann solvers and both
viscosities only dissipate it. XSPH and shifting move particles with a velocity other
than v, and Shepard steps replace densities: these break the budget either way, by
amounts that stay small against its terms in the cases shipped with sphnb.
All energies are per metre of depth in 2-D.
"""
import math

import numpy as np

from .options import FLUID
from .physics.eos import RHO0, each_material, tait_elastic_energy
from .physics.shifting import FREE_SURFACE_DIV_R_SHARE


def energy_budget(state, prm, passes, grid):
    """Kinetic, potential, elastic and surface energy and their total (J, or J/m in 2-D)."""
    particles = state.particles
    f = particles.kind == FLUID
    m, v, x, rho = particles.m[f], particles.v[f], particles.x[f], particles.rho[f]
    gravity = np.array([prm.gx, prm.gy, prm.gz][: x.shape[1]])
    kinetic = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
    potential = -float(np.sum(m * (x @ gravity)))
    elastic = 0.0
    for mat, mine in each_material(state.work.materials, particles.material[f]):
        elastic += float(np.sum(m[mine] * tait_elastic_energy(rho[mine], mat.rho0, mat.b, mat.gamma, prm.p_b)))
    surface = passes.features.tension.surface_energy(state, prm, passes, grid)
    return {"kinetic_energy": kinetic, "potential_energy": potential, "elastic_energy": elastic,
            "surface_energy": surface, "total_energy": kinetic + potential + elastic + surface}


def bulk_diagnostics(particles, materials):
    """Mass, fluid area (volume in 3-D), centroid, density extremes (as ratios to each particle's
    rho0) and the largest speed."""
    f = particles.kind == FLUID
    m, v, x, rho = particles.m[f], particles.v[f], particles.x[f], particles.rho[f]
    mass = float(np.sum(m))
    centroid = (m @ x) / mass
    ratio = rho / materials[particles.material[f], RHO0]
    out = {"mass": mass, "fluid_area": float(np.sum(m / rho))}
    for axis, name in enumerate("xyz"[: x.shape[1]]):
        out[f"centroid_{name}"] = float(centroid[axis])
    out.update(max_density_ratio=float(np.max(ratio)), min_density_ratio=float(np.min(ratio)),
               max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->i", v, v)))))
    return out


def free_surface_flag(state, prm, passes, grid):
    """int8 flag of the free-surface fluid particles, div r < 0.75 dim, on the current (sorted)
    State. It overwrites the moments buffer with the values the next step computes anyway."""
    _, div_r = passes.colour_gradient(state, prm, grid)
    return ((state.kind == FLUID) & (div_r < FREE_SURFACE_DIV_R_SHARE * state.dim)).astype(np.int8)


def nearest_distance(x):
    """The smallest distance between two of the points x (N, dim), exactly: a sweep along the
    first axis that compares each point with its k-th successor for k = 1, 2, ... until even
    the closest pair at lag k is farther apart along that axis than the best distance found."""
    if len(x) < 2:
        return math.inf
    xs = x[np.argsort(x[:, 0], kind="stable")]
    best = math.inf
    for k in range(1, len(xs)):
        gap = xs[k:] - xs[:-k]
        if float(gap[:, 0].min()) >= best:
            break
        best = min(best, float(np.sqrt(np.einsum("ij,ij->i", gap, gap).min())))
    return best
