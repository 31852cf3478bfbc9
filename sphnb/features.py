"""What a case needs compiled in: the feature set, one specialisation of the passes per set.

Every field is a small integer, a boolean or a tuple of booleans; the passes read them
as closure constants, so the branches of terms that are off are folded away and the
compiled loop holds no trace of them. Numeric parameters (sphnb.params) travel at run
time, so one specialisation serves every case with the same features, and numba's disk
cache keeps it between processes.
"""
from typing import NamedTuple

from .options import Integrator, Scheme, Stepping, WallModel
from .physics.csf import CSF
from .physics.eos import tait_material
from .physics.pairwise import PAIRWISE
from .physics.surface_tension import NONE

NO_WALL = 0  # every axis periodic: no tank walls at all
NO_SURFACE_TENSION = 0
#: the surface-tension model objects, by the value of their options.SurfaceTensionModel member
TENSION_MODELS = {int(model.choice): model for model in (PAIRWISE, CSF)}


def tension_model(choice):
    """The model object of a surface-tension choice (a SurfaceTensionModel member or its value;
    NO_SURFACE_TENSION gives the model of no surface tension)."""
    return TENSION_MODELS.get(int(choice), NONE)


def case_tension(case):
    """The surface-tension model a case runs with (none where sigma = 0)."""
    ph = case.physics
    return tension_model(ph.surface_tension_model) if ph.surface_tension > 0.0 else NONE


class Features(NamedTuple):
    dim: int = 2
    scheme: int = int(Scheme.RIEMANN_RECONSTRUCTED)
    artificial_viscosity: bool = True
    laminar_viscosity: bool = False
    surface_tension: int = NO_SURFACE_TENSION  # or the value of a SurfaceTensionModel member
    xsph: bool = False
    wall: int = int(WallModel.DUMMY)  # or REPULSIVE, or NO_WALL
    shepard: bool = True
    periodic: tuple = (False, False)
    shifting: bool = False
    density_diffusion: bool = False
    declumping: bool = True
    free_slip: bool = False
    kernel_correction: bool = False
    integrator: int = int(Integrator.VERLET)
    materials: int = 1  # the number of materials (physics.eos)
    contact_angles: tuple = ()  # CSF wetting: case.Tank.contact_angles (degrees, 0 where none), or () for none
    dual_stepping: bool = False  # the advective terms once per advective step (sphnb.integrate)

    @property
    def verlet(self):
        return self.integrator == Integrator.VERLET

    @property
    def velocity_gradient(self):
        """The reconstructed Riemann solver reads grad v_i (passes.moments_parts)."""
        return self.scheme == Scheme.RIEMANN_RECONSTRUCTED

    @property
    def tension(self):
        """The surface-tension model object (physics.surface_tension)."""
        return tension_model(self.surface_tension)

    @property
    def volume_moments(self):
        """The step runs passes.volume_moments: colour gradient and div r (the surface-tension
        model's normals, shifting's free surface), the kernel correction B_i, and grad v_i for
        the reconstructed Riemann solver."""
        return (self.tension.needs_moments or bool(self.shifting) or bool(self.kernel_correction)
                or self.velocity_gradient)

    def tag(self):
        """A short stable text naming this feature set (cache keys, messages)."""
        return ",".join(f"{k}={int(v) if isinstance(v, bool) else v}" for k, v in self._asdict().items())


def features_for(case):
    """The feature set of a resolved case."""
    ph = case.physics
    periodic = tuple(bool(p) for p in case.tank.periodic)
    return Features(
        dim=case.dimension,
        scheme=int(ph.scheme),
        artificial_viscosity=ph.alpha > 0.0 or ph.beta > 0.0,
        laminar_viscosity=ph.viscosity > 0.0,
        surface_tension=int(ph.surface_tension_model) if ph.surface_tension > 0.0 else NO_SURFACE_TENSION,
        xsph=ph.xsph > 0.0,
        wall=NO_WALL if all(periodic) else int(case.tank.wall),
        shepard=ph.shepard_interval > 0,
        periodic=periodic,
        shifting=ph.shifting > 0.0,
        density_diffusion=ph.density_diffusion > 0.0,
        declumping=ph.declumping > 0.0,
        free_slip=bool(case.tank.free_slip) and not all(periodic) and case.tank.wall == WallModel.DUMMY,
        kernel_correction=bool(ph.kernel_correction),
        integrator=int(case.time.integrator),
        materials=len(case_materials(case)),
        contact_angles=wall_contact_angles(case),
        dual_stepping=case.time.stepping == Stepping.DUAL,
    )


def wall_contact_angles(case):
    """The contact angle of each wall that exists (case.Tank.contact_angles, 0 on a periodic
    axis, where there is no wall), or () where no wall has one."""
    tank = case.tank
    if not tank.wetting:
        return ()
    horizontal = [a for a in range(case.dimension) if a != case.vertical]
    present = [not tank.periodic[a] for a in horizontal for _ in (0, 1)] + [not tank.periodic[case.vertical]]
    return tuple(float(angle) if here else 0.0 for angle, here in zip(tank.contact_angles, present))


def case_materials(case):
    """The case's materials by id (physics.eos): its one fluid (physics.rho0, c0, gamma) is material 0."""
    ph = case.physics
    return (tait_material(ph.rho0, ph.c0, ph.gamma),)
