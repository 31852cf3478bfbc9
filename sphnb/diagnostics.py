"""Diagnostics of a state: the energy budget, mass and area, the free-surface flag.

The energy budget (docs/method.md, "Energy budget") counts every energy the discrete
equations exchange without loss:

    kinetic        sum 1/2 m |v|^2
    potential      -sum m x . g                    (zero at the origin)
    elastic        sum m e(rho), e = int p/rho^2 drho from the Tait equation, with the
                   work of the background pressure p_b (V0 - V) per particle
    surface        pairwise: sum over fluid pairs of phi(r_ij), the potential the pair force
                   derives from (its bulk part is large and negative, only changes matter);
                   CSF: f sigma sum_i V_i |g_i|, the colour-function form of sigma times
                   the interface length (the one-sided colour gradient integrates to about
                   1/f of the length)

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
from .passes import Fields
from .state import moment_columns
from .physics.eos import tait_elastic_energy
from .physics.shifting import FREE_SURFACE_DIV_R_SHARE
from .physics.surface_tension import CSF_FREE_SURFACE_FACTOR


def _fields(particles, work):
    p = particles
    return Fields(p.x, p.v, p.rho, work.p, work.c, p.m, p.kind, work.cell, work.cell_start, work.moments)


def volume_moments(particles, work, prm, passes, g):
    """Fill work.moments (passes.volume_moments) for the current state; returns the colour
    gradients g_i (N, dim) and div r_i (N,), views into it."""
    passes.volume_moments(_fields(particles, work), prm, g, (work.moments,), work.nbr)
    dim = particles.x.shape[1]
    col = moment_columns(dim, passes.features.velocity_gradient)
    return work.moments[:, col.gradient:col.gradient + dim], work.moments[:, col.div_r]


def surface_length(particles, work, prm, passes, g):
    """An estimate of the free-surface length: f sum_i V_i |g_i| (f the CSF free-surface factor)."""
    colour_gradient, _ = volume_moments(particles, work, prm, passes, g)
    fluid = particles.kind == FLUID
    vol = particles.m[fluid] / particles.rho[fluid]
    return CSF_FREE_SURFACE_FACTOR * float(np.sum(vol * np.linalg.norm(colour_gradient[fluid], axis=1)))


def surface_energy(particles, work, prm, passes, g):
    """The surface term of the energy budget (module docstring); 0 without surface tension."""
    features = passes.features
    if features.pairwise:
        phi = np.zeros(particles.x.shape[0])
        passes.pair_potential(_fields(particles, work), prm, g, (phi,), work.nbr)
        return float(np.sum(phi))
    if features.csf:
        # csf_sigma already holds the free-surface factor: f sigma sum V |g|
        return prm.csf_sigma / CSF_FREE_SURFACE_FACTOR * surface_length(particles, work, prm, passes, g)
    return 0.0


def energy_budget(particles, work, prm, passes, g):
    """Kinetic, potential, elastic and surface energy and their total (J, or J/m in 2-D)."""
    f = particles.kind == FLUID
    m, v, x, rho = particles.m[f], particles.v[f], particles.x[f], particles.rho[f]
    gravity = np.array([prm.gx, prm.gy, prm.gz][: x.shape[1]])
    kinetic = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
    potential = -float(np.sum(m * (x @ gravity)))
    elastic = float(np.sum(m * tait_elastic_energy(rho, prm.rho0, prm.b, prm.gamma, prm.p_b)))
    surface = surface_energy(particles, work, prm, passes, g)
    return {"kinetic_energy": kinetic, "potential_energy": potential, "elastic_energy": elastic,
            "surface_energy": surface, "total_energy": kinetic + potential + elastic + surface}


def bulk_diagnostics(particles, rho0):
    """Mass, fluid area (volume in 3-D), centroid, density extremes and the largest speed."""
    f = particles.kind == FLUID
    m, v, x, rho = particles.m[f], particles.v[f], particles.x[f], particles.rho[f]
    mass = float(np.sum(m))
    centroid = (m @ x) / mass
    ratio = rho / rho0
    out = {"mass": mass, "fluid_area": float(np.sum(m / rho))}
    for axis, name in enumerate("xyz"[: x.shape[1]]):
        out[f"centroid_{name}"] = float(centroid[axis])
    out.update(max_density_ratio=float(np.max(ratio)), min_density_ratio=float(np.min(ratio)),
               max_speed=float(np.sqrt(np.max(np.einsum("ij,ij->i", v, v)))))
    return out


def free_surface_flag(particles, work, prm, passes, g):
    """int8 flag of the free-surface fluid particles, div r < 0.75 dim, on the
    current (sorted) state. It overwrites the moments buffer with the values the next step
    computes anyway."""
    _, div_r = volume_moments(particles, work, prm, passes, g)
    dim = particles.x.shape[1]
    return ((particles.kind == FLUID) & (div_r < FREE_SURFACE_DIV_R_SHARE * dim)).astype(np.int8)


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
