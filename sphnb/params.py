"""The numeric parameters of a run, by name, as compiled code reads them.

`Params` is a flat named tuple of numbers; numba passes it by value and reads a field as
cheaply as a local, and its values never cause a recompilation. (It holds no arrays: one
array field changed how numba passes the whole tuple, and the last bits of the pair sums
with it; the material table travels in the Work buffers, sphnb.state.) Vectors are stored per axis (gx, gy, gz; gz = 0 in 2-D), because
numba's parallel loops cannot take a named tuple that holds tuples;
`physics.balance.gravity(prm, dim)` puts them together again. Each constant is computed
once, by the term that owns it: a material's B by `physics.eos`, a_D by `physics.kernel`,
the surface-tension numbers by the case's model (physics.surface_tension).
"""
from typing import NamedTuple

from .features import case_materials, case_tension
from .physics.declumping import DECLUMP_DISTANCE
from .physics.kernel import SUPPORT, wendland_c2_constant, wendland_w


class Params(NamedTuple):
    h: float  # smoothing length (m)
    a_d: float  # kernel normalisation a_D
    support2: float  # (2h)^2
    w0: float  # W(0) = a_D
    w_dx: float  # W at the lattice's nearest spacing (shifting's anti-pairing weight)
    rho0: float  # material 0 by value (physics.eos.material_lookup): rho0 (kg/m^3), ...
    b: float  # ... its Tait stiffness B (Pa) ...
    gamma: float  # ... gamma ...
    c0: float  # ... and c0 (m/s), as in the table's row 0
    p_b: float  # background pressure (Pa)
    gx: float  # gravity (m/s^2)
    gy: float
    gz: float
    alpha: float  # Monaghan viscosity
    beta: float
    mu: float  # dynamic viscosity (Pa s)
    xsph: float  # XSPH epsilon
    pair_strength: float  # pairwise surface tension s
    pair_range: float  # its range R (m)
    csf_sigma: float  # sigma of the continuum surface force (0 with any other model)
    lj_r0: float  # repulsive boundary: cut-off (m)
    lj_d: float  # ... and strength D (m^2/s^2)
    shift_strength: float  # shifting A h U (m^2/s)
    shift_cap: float  # the reference speed U: the cap of the shifting and declumping velocities (m/s)
    diffusion: float  # delta-SPH delta h c0 (m^2/s)
    declump_strength: float  # declumping A h U (m^2/s)
    declump_r2: float  # declumping acts below this squared distance, (0.75 dx)^2 (m^2)
    w_declump: float  # W at 0.75 dx
    tank_x: float  # the tank's fluid region [0, tank_x] x [0, tank_y] (x [0, tank_z]), per axis, the
    tank_y: float  # vertical one last (y in 2-D, z in 3-D): walls lie outside
    tank_z: float
    wall_rho0: float  # the density a dummy wall particle's tile area is its mass over (material 0's rho0)


def make_params(case, scene, pair_strength):
    ph = case.physics
    h = float(case.h)
    a_d = wendland_c2_constant(h, case.dimension)
    materials = case_materials(case)
    water = materials[0]
    return Params(
        h=h,
        a_d=a_d,
        support2=(SUPPORT * h) ** 2,
        w0=a_d,
        w_dx=float(wendland_w(case.nearest_spacing, h, a_d)),
        rho0=water.rho0,
        b=water.b,
        gamma=water.gamma,
        c0=water.c0,
        p_b=float(ph.background_pressure),
        gx=float(ph.gravity[0]),
        gy=float(ph.gravity[1]),
        gz=float(ph.gravity[2]) if len(ph.gravity) > 2 else 0.0,
        alpha=float(ph.alpha),
        beta=float(ph.beta),
        mu=float(ph.viscosity),
        xsph=float(ph.xsph),
        **case_tension(case).params(case, pair_strength),
        lj_r0=float(scene.repulsive_r0),
        lj_d=float(scene.repulsive_strength),
        shift_strength=float(ph.shifting * h * case.reference_speed),
        shift_cap=float(case.reference_speed),
        diffusion=float(ph.density_diffusion * h * ph.c0),
        declump_strength=float(ph.declumping * h * case.reference_speed),
        declump_r2=float((DECLUMP_DISTANCE * case.nearest_spacing) ** 2),
        w_declump=float(wendland_w(DECLUMP_DISTANCE * case.nearest_spacing, h, a_d)),
        tank_x=float(case.tank.lengths[0]),
        tank_y=float(case.tank.lengths[1]),
        tank_z=float(case.tank.lengths[2]) if case.dimension == 3 else 0.0,
        wall_rho0=water.rho0,
    )

