"""Surface tension models: what each model is to the rest of sphnb, in one object.

A model (`SurfaceTension`, one object per `options.SurfaceTensionModel` member, in a physics
module of its own) gives:
    strength, params     the numbers its compiled terms read (sphnb.params)
    time_step_limits     its step limits (physics.timestep)
    cohesion_pressure    the equation-of-state pressure a body at rest needs beyond its
                         Laplace pressure sigma (d - 1) / R (sphnb.scene's equilibrium start)
    momentum_terms       the term records it adds to the momentum pass (sphnb.scheme)
    force_passes         passes of its own after the momentum pass, the last adding to dv/dt
    needs_moments        whether its terms read the moments pass (the colour gradient)
    surface_geometry     whether its passes keep a surface geometry in the moments buffer
    surface_energy       its term of the energy budget (sphnb.diagnostics)
    virial_pressure      its share of the mechanical pressure beyond the equation of state's
    describe             its line in `sphnb check`
This class is also the model of a case without surface tension; the models are
physics.pairwise.PAIRWISE and physics.csf.CSF, and sphnb.features finds a case's.
"""
import math

import numpy as np

from .timestep import capillary_limit


class SurfaceTension:
    """No surface tension; the defaults every model starts from."""

    choice = None
    needs_moments = False
    surface_geometry = False

    def strength(self, case):
        """The pair strength s (force per pair; per unit depth in 2-D), 0 but for the pairwise model."""
        return 0.0

    def params(self, case, strength):
        return {"pair_strength": 0.0, "pair_range": float(case.physics.surface_tension_range * case.h),
                "csf_sigma": 0.0}

    def time_step_limits(self, case, fluid_mass, strength):
        ph = case.physics
        return {"capillary": capillary_limit(ph.rho0, case.h, ph.surface_tension),
                "pair stiffness": math.inf}

    def cohesion_pressure(self, case):
        return 0.0

    def start_pressure(self, case, radius):
        """The equation-of-state pressure of a body of this radius at rest in mechanical
        equilibrium: its Laplace pressure sigma (d - 1) / R plus the cohesion pressure."""
        sigma = case.physics.surface_tension
        if sigma <= 0.0:
            return 0.0
        return sigma * (case.dimension - 1) / radius + self.cohesion_pressure(case)

    def momentum_terms(self, dim):
        return []

    def force_passes(self, features, present, columns):
        """The PassSpecs of its own passes for a feature set, in the order they run
        (sphnb.state.MomentColumns `columns` gives where the moments buffer holds what)."""
        return ()

    def surface_energy(self, state, prm, passes, grid):
        return 0.0

    def virial_pressure(self, x, rho, m, core, case, strength):
        return np.zeros(int(np.count_nonzero(core)))

    def describe(self, case, strength):
        return "off"


NONE = SurfaceTension()
