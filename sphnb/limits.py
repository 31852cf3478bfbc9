"""What a run may do: its time-step limits, the bounds its health checks hold it to, the
memory it needs, and the settings of the compiled time loop that follow from them.

Everything here is decided once, before the first step, from the case and its scene.
"""
import math
import os

from .case import estimated_counts
from .features import case_tension, features_for
from .integrate import Control
from .options import Outflow, WallModel
from .physics.eos import RHO_HIGH, RHO_LOW
from .physics.timestep import viscous_limit
from .physics.walls import DUMMY_PENETRATION, REPULSIVE_PENETRATION
from .state import bytes_per_particle

# a case that would need more steps than this is refused: its time step is absurdly small
MAX_STEPS = 10 ** 10
# ... and one asking for more frames or checkpoints than this (an interval far too small)
MAX_EVENTS = 10 ** 6


class ConfigurationError(Exception):
    """A case that validates but cannot run as asked (e.g. an unstable fixed dt)."""


def time_step_limits(case, fluid_mass, strength):
    """The step limits of sphnb.physics.timestep at the initial state (s). The acoustic and
    force limits are re-evaluated every step; the others are constant."""
    ph = case.physics
    h = case.h
    return {
        "acoustic": case.time.cfl * h / (ph.c0 + case.reference_speed),
        "force": 0.25 * math.sqrt(h / case.gravity_magnitude) if case.gravity_magnitude > 0 else math.inf,
        "viscous": viscous_limit(h, ph.viscosity / ph.rho0),
        **case_tension(case).time_step_limits(case, fluid_mass, strength),  # capillary, pair stiffness
    }


LIMIT_KEYS = {"acoustic": "time.cfl", "force": "physics.gravity", "viscous": "physics.viscosity",
              "capillary": "physics.surface_tension", "pair stiffness": "physics.surface_tension"}


def wall_penetration(case, scene):
    """How far past a wall line a fluid particle may go before the run stops (m): to the
    first dummy layer for dummy walls, a quarter spacing for the repulsive row."""
    if case.tank.wall == WallModel.DUMMY:
        return DUMMY_PENETRATION * scene.wall_spacing
    return REPULSIVE_PENETRATION * case.nearest_spacing


def control(case, scene, limits):
    """The compiled time loop's settings."""
    lo, hi, top = case.tank.containment(wall_penetration(case, scene))
    lo, hi = lo + (-math.inf,) * (3 - case.dimension), hi + (math.inf,) * (3 - case.dimension)
    return Control(
        cfl=float(case.time.cfl),
        advective_cfl=float(case.time.advective_cfl),
        dt_const=float(min(limits["viscous"], limits["capillary"], limits["pair stiffness"], 1e30)),
        dt_fixed=float(case.time.dt),
        dt_min=float(1e-4 * min(limits.values())),
        rho_low=RHO_LOW,
        rho_high=RHO_HIGH,
        lo_x=lo[0],
        lo_y=lo[1],
        lo_z=lo[2],
        hi_x=hi[0],
        hi_y=hi[1],
        hi_z=hi[2],
        top=top,  # the side walls end at the tank's top
        shepard_interval=int(case.physics.shepard_interval),
        remove_outflow=case.tank.outflow == Outflow.REMOVE,
    )


# beyond the buffers of state.bytes_per_particle, a run holds for a while the scene it was
# built from and a frame's arrays in id order (x, v, rho, p, m, kind, id, surface): about
# this many bytes per particle and dimension, plus the interpreter's and numba's own share
TRANSIENT_BYTES_PER_AXIS = 56
BASE_BYTES = 250 * 2**20


def memory_estimate(case):
    """About how many bytes a run of `case` holds at its peak, and the counts behind it."""
    counts = estimated_counts(case)
    n = counts["fluid"] + counts["wall"]
    per_particle = bytes_per_particle(case.dimension, features_for(case)) + TRANSIENT_BYTES_PER_AXIS * case.dimension
    total = n * per_particle + 8 * counts["cells"] + BASE_BYTES
    return {"bytes": total, "per_particle": per_particle, "particles": n, **counts}


def available_memory():
    """The bytes this machine can still give a process (MemAvailable; the physical memory where
    /proc/meminfo is missing)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return math.inf


def check_memory(case):
    """Refuse, in one line, a case whose run would not fit in this machine's memory."""
    need = memory_estimate(case)
    have = available_memory()
    if not need["bytes"] <= have:
        raise ConfigurationError(
            f"{case.source}: the case needs about {need['bytes'] / 2**30:.3g} GiB ({need['particles']:.3g} particles "
            f"at {need['per_particle']:.0f} bytes each, {need['cells']:.3g} grid cells) and this machine has "
            f"{have / 2**30:.3g} GiB available: make the tank smaller or lattice.spacing larger")
    return need


def check_limits(case, limits, t_from):
    """Refuse a case whose time step would be zero, not a number, or absurdly small, or that asks
    for more output events than MAX_EVENTS."""
    for name, limit in limits.items():
        if not limit > 0.0:  # also NaN
            raise ConfigurationError(
                f"{case.source}: the {name} time-step limit is {limit:g} s, so the run could never "
                f"advance: check {LIMIT_KEYS[name]}")
    expected_steps(case, limits, t_from)
    out, span = case.output, case.time.end - t_from
    for key, interval in (("output.interval", out.interval), ("output.checkpoint_interval", out.checkpoint_interval)):
        if interval > 0 and not span / interval <= MAX_EVENTS:
            raise ConfigurationError(
                f"{case.source}: {key} = {interval:g} s asks for about {span / interval:.3g} events before "
                f"time.end (at most {MAX_EVENTS:.0e}): choose a longer interval")


def check_fixed_dt(case, limits):
    """Refuse a fixed time step above the smallest limit."""
    dt = case.time.dt
    if dt <= 0:
        return
    name, limit = min(limits.items(), key=lambda kv: kv[1])
    if dt > limit:
        raise ConfigurationError(
            f"{case.source}: time.dt = {dt:g} s exceeds the stable step {limit:.4g} s "
            f"({name} limit): lower time.dt, or set it to 0 for an adaptive step")


def expected_steps(case, limits, t_from, t_end=None):
    """Steps from t_from to t_end at the initial step size; refuses counts beyond MAX_STEPS."""
    t_end = case.time.end if t_end is None else t_end
    dt = case.time.dt or min(limits.values())
    steps = (t_end - t_from) / dt
    if not steps <= MAX_STEPS:  # also inf and NaN
        name = min(limits, key=limits.get)
        raise ConfigurationError(
            f"{case.source}: the run would need about {steps:.3g} steps of {dt:.3g} s (at most "
            f"{MAX_STEPS:.0e}): the {name} limit is too small, check {LIMIT_KEYS[name]} and time.end")
    return max(int(math.ceil(steps)), 0)
