"""Time-step limits (docs/method.md, "Time step").

The step is the smallest of
    acoustic        cfl h / (c_max + |v|_max)
    force           0.25 sqrt(h / |a|_max)
    viscous         0.125 h^2 / nu
    capillary       0.25 sqrt(rho0 h^3 / (2 pi sigma))
    pair stiffness  0.25 sqrt(m / (k N_R)),  k = 3 pi s / (2R),  N_R = pi R^2 / particle area
                    (4/3 pi R^3 / particle volume in 3-D)
The first two change every step and are evaluated in compiled code; the others are fixed
for a run. With dual-criteria stepping these bound the acoustic sub-step (acoustic, force) and
the advective step (force and the fixed limits), which is also at most
    advective       cfl_ad h / |v|_max                (Zhang, Rezavand & Hu 2020, who take cfl_ad = 0.25;
                                                       time.advective_cfl, default 0.15)
"""
import math


from ..jit import term as jit


@jit
def acoustic_limit(cfl, h, c_max, v_max):
    return cfl * h / (c_max + v_max)


@jit
def advective_limit(cfl_ad, h, v_max):
    """cfl_ad h / |v|_max; unlimited at rest (the force limit then bounds the step)."""
    if v_max > 0.0:
        return cfl_ad * h / v_max
    return math.inf


@jit
def force_limit(h, a_max):
    """0.25 sqrt(h / |a|_max); unlimited without acceleration."""
    if a_max > 0.0:
        return 0.25 * math.sqrt(h / a_max)
    return math.inf


def viscous_limit(h, nu):
    return 0.125 * h * h / nu if nu > 0.0 else math.inf


def capillary_limit(rho0, h, sigma):
    if not sigma > 0.0:
        return math.inf
    return 0.25 * math.sqrt(rho0 * h * h * h / (2.0 * math.pi * sigma))  # h * h * h: inf, not OverflowError


def pair_stiffness_limit(strength, range_r, particle_area, mass, dim=2):
    """0.25 sqrt(m / (k N_R)): the steepest pair-force slope k = s 3 pi/(2R) over the N_R
    pairs in range (particle_area: the particle's volume in 3-D)."""
    if strength == 0.0:
        return math.inf
    k = strength * 1.5 * math.pi / range_r
    if dim == 3:
        n_pairs = 4.0 / 3.0 * math.pi * range_r * range_r * range_r / particle_area
    else:
        n_pairs = math.pi * range_r * range_r / particle_area
    return 0.25 * math.sqrt(mass / (k * max(n_pairs, 1.0)))
