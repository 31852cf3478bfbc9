"""What a case needs compiled in: the feature set, one specialisation of the passes per set.

Every field is a small integer, a boolean or a tuple of booleans; the passes read them
as closure constants, so the branches of terms that are off are folded away and the
compiled loop holds no trace of them. Numeric parameters (sphnb.params) travel at run
time, so one specialisation serves every case with the same features, and numba's disk
cache keeps it between processes.
"""
from typing import NamedTuple

from .options import Integrator, Scheme, SurfaceTensionModel, WallModel

NO_WALL = 0  # every axis periodic: no tank walls at all
NO_SURFACE_TENSION = 0


class Features(NamedTuple):
    dim: int = 2
    scheme: int = int(Scheme.RIEMANN_RECONSTRUCTED)
    artificial_viscosity: bool = True
    laminar_viscosity: bool = False
    surface_tension: int = NO_SURFACE_TENSION  # or SurfaceTensionModel.PAIRWISE / CSF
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

    @property
    def verlet(self):
        return self.integrator == Integrator.VERLET

    @property
    def velocity_gradient(self):
        """The reconstructed Riemann solver reads grad v_i (passes.moments_parts)."""
        return self.scheme == Scheme.RIEMANN_RECONSTRUCTED

    @property
    def volume_moments(self):
        """The step runs passes.volume_moments: colour gradient and div r (CSF normals,
        shifting's free surface), the kernel correction B_i, and grad v_i for the reconstructed
        Riemann solver."""
        return self.csf or bool(self.shifting) or bool(self.kernel_correction) or self.velocity_gradient

    @property
    def pairwise(self):
        return self.surface_tension == SurfaceTensionModel.PAIRWISE

    @property
    def csf(self):
        return self.surface_tension == SurfaceTensionModel.CSF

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
    )
