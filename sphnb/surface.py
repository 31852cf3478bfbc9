"""Calibration of the pairwise surface-tension force (physics.md, "Surface tension").

The pair force F = s cos(3 pi r/(2R)) derives from the potential
phi(r) = -s (2R/(3 pi)) (1 + sin(3 pi r/(2R))). Cutting a body along a line
and pulling the halves apart costs -sum phi over the pairs across the cut and
creates two surfaces, so sigma = -(1/2L) sum_cut phi. Averaged over the cut's
position and direction on a lattice of number density n this is

    sigma = s (n/4) sum_{j != 0} (|dx_j| + |dy_j|)/2 (-phi(r_j)/s)     (lattice sum)

and in the continuum limit sigma = 0.04757 s n^2 R^4 (mean field, 2-D).
sphnb takes sigma from the user and inverts one of these for s.
"""
import math

import numpy as np

MEAN_FIELD_2D = 0.04757


def unit_potential(r, range_r):
    """-phi(r)/s >= 0 for r < R."""
    r = np.asarray(r, dtype=float)
    val = (2.0 * range_r / (3.0 * math.pi)) * (1.0 + np.sin(1.5 * math.pi * r / range_r))
    return np.where(r < range_r, val, 0.0)


def lattice_offsets(kind, spacing, reach):
    """Offsets from one particle to all others within `reach` on the lattice."""
    k = int(math.ceil(reach / spacing)) + 1
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    pts = [np.column_stack([i.ravel(), j.ravel()]) * spacing]
    if kind == "staggered":
        pts.append(pts[0] + 0.5 * spacing)
    p = np.concatenate(pts)
    r = np.hypot(p[:, 0], p[:, 1])
    keep = (r > 1e-12 * spacing) & (r < reach)
    return p[keep]


def sigma_per_strength_lattice(kind, spacing, number_density, range_r):
    """sigma/s from the lattice sum across a flat cut."""
    d = lattice_offsets(kind, spacing, range_r)
    r = np.hypot(d[:, 0], d[:, 1])
    lever = 0.5 * (np.abs(d[:, 0]) + np.abs(d[:, 1]))
    return 0.25 * number_density * float(np.sum(lever * unit_potential(r, range_r)))


def sigma_per_strength_mean_field(number_density, range_r):
    """sigma/s = 0.04757 n^2 R^4 (2-D continuum estimate)."""
    return MEAN_FIELD_2D * number_density ** 2 * range_r ** 4


def pair_strength(case):
    """The pair strength s (N in 2-D: force per pair per unit depth) giving the case's sigma."""
    sigma = case.physics.surface_tension
    if sigma == 0.0:
        return 0.0
    n = 1.0 / case.particle_area
    range_r = case.physics.surface_tension_range * case.h
    if case.physics.surface_tension_calibration == "mean-field":
        per_s = sigma_per_strength_mean_field(n, range_r)
    else:
        per_s = sigma_per_strength_lattice(case.lattice.kind, case.lattice.spacing, n, range_r)
    if per_s <= 0.0:
        raise ValueError("the surface-tension range holds no lattice neighbours")
    return sigma / per_s


def pair_stiffness_time_step(case, strength, mass):
    """0.25 sqrt(m / (k N_R)) with k = s 3 pi/(2R) the steepest pair-force slope and
    N_R = n pi R^2 the pairs in range (physics.md, "Time step")."""
    if strength == 0.0:
        return math.inf
    range_r = case.physics.surface_tension_range * case.h
    k = strength * 1.5 * math.pi / range_r
    n_pairs = math.pi * range_r ** 2 / case.particle_area
    return 0.25 * math.sqrt(mass / (k * max(n_pairs, 1.0)))
