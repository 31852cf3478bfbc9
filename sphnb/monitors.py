"""What watches a run between the compiled chunks: the energy monitor, the one-line failure
reports, and the capture of SIGINT and SIGTERM.

The compiled time loop checks every particle every step (sphnb.integrate, `inspect`); the
monitors here read the state it leaves and turn a failure into a `SimulationError` whose
message names the cause, the particle, and what was kept on disk.
"""
import signal
from contextlib import contextmanager

import numpy as np

from .integrate import FAIL_DENSITY_HIGH, FAIL_DENSITY_LOW, FAIL_DOMAIN, FAIL_DT, FAILURES
from .options import FLUID, KIND_NAMES
from .physics.csf import surface_length
from .physics.eos import C0, RHO_HIGH, RHO_LOW

# the run stops when its total energy (sphnb.diagnostics) rises above the start by this share
# of the energy that drives the flow (EnergyMonitor): the start's kinetic energy, its potential
# energy above the lowest fluid particle and its surface energy sigma L, or the largest kinetic
# plus elastic energy seen since. The solver conserves or dissipates that total, so a rise
# means an instability (the classic scheme at CFL 0.5 gained 9 % in the dam break and still
# looked healthy otherwise)
ENERGY_GROWTH_LIMIT = 0.05
# ... and never less than this share of the acoustic energy scale sum m c0^2: the round-off of
# the elastic energy, a difference of terms of order B / rho0 per unit mass. A fluid at rest
# under pressure has no energy that drives a flow, and without this floor 1e-12 J/m of
# round-off stopped it (the pressurised box of benchmarks/stability.py)
ENERGY_ROUND_OFF = 1e-10


class SimulationError(Exception):
    """A run that had to stop (instability, bad state); the message is one line."""


def particle_text(state, cause, row):
    """`cause`: kind particle id N at x = (...) m, v = (...) m/s."""
    kind = KIND_NAMES.get(int(state.kind[row]), "particle")
    pos = ", ".join(f"{c:.4g}" for c in state.x[row])
    vel = ", ".join(f"{c:.3g}" for c in state.v[row])
    return f"{cause}: {kind} particle id {int(state.pid[row])} at x = ({pos}) m, v = ({vel}) m/s"


def stopped(state, text, checkpoint_path, run_path):
    """The SimulationError of a run stopped at the state's step."""
    keep = f"; last good checkpoint: {checkpoint_path}" if checkpoint_path.exists() else ""
    return SimulationError(f"run stopped at step {state.step}, t = {state.t:.6g} s: {text}{keep}; "
                           f"frames kept in {run_path}")


def health_failure(state, status, report, checkpoint_path, run_path):
    """The SimulationError of a failed health check of the compiled loop (integrate.FAILURES)."""
    rep = report[0]
    cause = FAILURES[status]
    if status in (FAIL_DENSITY_LOW, FAIL_DENSITY_HIGH):
        bound = RHO_LOW if status == FAIL_DENSITY_LOW else RHO_HIGH
        cause += f" (rho = {rep['value']:.1f} kg/m^3, bound {bound} rho0)"
    if status == FAIL_DT:
        text = f"{cause} (dt = {rep['dt']:.3g} s)"
    else:  # a domain failure stops before the reorder, so the row still indexes the state
        text = particle_text(state, cause, int(rep["bad"]))
    if status == FAIL_DOMAIN:
        text += ' (tank.outflow = "remove" takes such particles out and goes on)'
    return stopped(state, text, checkpoint_path, run_path)


class EnergyMonitor:
    """Stops a run whose total energy grows beyond ENERGY_GROWTH_LIMIT of the energy that drives
    the flow: the initial scale, or the largest kinetic plus elastic energy seen so far when more
    has been set free since (a cohesive droplet turns surface and bulk energy into motion; an
    instability grows the kinetic energy it is judged by only as fast as its own error, so it is
    still caught)."""

    def __init__(self, sim):
        self.sim = sim
        self.reference = sim.energies()["total_energy"]
        self.scale = self.energy_scale()
        self.moving_peak = 0.0

    def energy_scale(self):
        """The energy that can turn into motion (J/m in 2-D, J in 3-D): kinetic, potential above the
        lowest fluid particle and, with surface tension, sigma times the free-surface length."""
        sim = self.sim
        s, prm = sim.state, sim.prm
        f = s.kind == FLUID
        gravity = np.array([prm.gx, prm.gy, prm.gz][: s.dim])
        height = -(s.x[f] @ gravity)  # potential per unit mass
        scale = 0.5 * float(np.sum(s.m[f] * np.einsum("ij,ij->i", s.v[f], s.v[f])))
        scale += float(np.sum(s.m[f] * (height - height.min())))
        if sim.features.surface_tension:
            scale += sim.case.physics.surface_tension * surface_length(s, prm, sim.passes, sim.grid_params)
        c0 = float(np.max(s.work.materials[:, C0]))
        return max(scale, ENERGY_ROUND_OFF * float(np.sum(s.m[f])) * c0 ** 2)

    def check(self):
        sim = self.sim
        budget = sim.energies()
        self.moving_peak = max(self.moving_peak, budget["kinetic_energy"] + budget["elastic_energy"])
        scale = max(self.scale, self.moving_peak)
        if not scale > 0.0:
            return
        e0, e = self.reference, budget["total_energy"]
        if e - e0 > ENERGY_GROWTH_LIMIT * scale:
            s = sim.state
            f = np.flatnonzero(s.kind == FLUID)
            fastest = int(f[np.argmax(np.einsum("ij,ij->i", s.v[f], s.v[f]))])
            cause = (f"total energy grew by {100 * (e - e0) / scale:.1f} % of the energy that drives the flow "
                     f"({e0:.6g} -> {e:.6g} {'J/m' if sim.case.dimension == 2 else 'J'}), an instability; fastest")
            raise stopped(s, particle_text(s, cause, fastest), sim.checkpoint_path, sim.run_path)


@contextmanager
def caught_signals(on_signal):
    """Within the block, SIGINT and SIGTERM call on_signal(name) instead of stopping the process
    (so the run can write a checkpoint first); the previous handlers come back after it."""
    def handler(signum, frame):
        on_signal(signal.Signals(signum).name)

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread
            pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
