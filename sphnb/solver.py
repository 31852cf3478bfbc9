"""Run orchestration: from a Case (or a checkpoint) to frames and checkpoints.

Python decides *when* things happen (outputs, checkpoints, progress, Ctrl-C); the
compiled `advance` (sphnb.integrate) does everything between two such events.
"""
import hashlib
import math
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from . import __version__
from .case import estimated_counts, load_case, parse_case
from .diagnostics import bulk_diagnostics, energy_budget, free_surface_flag, surface_length
from .features import features_for
from .integrate import (
    FAIL_DENSITY_HIGH, FAIL_DENSITY_LOW, FAIL_DOMAIN, FAIL_DT, FAILURES, REACHED_STOP, REPORT, Control, make_integrator,
)
from .options import FLUID, KIND_NAMES, REMOVED, Outflow, SurfaceTensionModel, WallModel
from .output import RunFile, list_frames, load_checkpoint, save_checkpoint
from .params import make_params
from .passes import make_passes
from .physics.eos import tait_pressure
from .physics.surface_tension import csf_applied_sigma
from .physics.timestep import capillary_limit, pair_stiffness_limit, viscous_limit
from .physics.walls import DUMMY_PENETRATION, REPULSIVE_PENETRATION
from .probes import frame_probe_values
from .scene import build_scene, case_pair_strength
from .state import CHECKPOINT_ARRAYS, State, bytes_per_particle, neighbour_capacity

# sane density bounds (ratio to rho0) watched every step
RHO_LOW, RHO_HIGH = 0.7, 1.5
# the run stops when its total energy (sphnb.diagnostics) rises above the start by this share
# of the energy that drives the flow (Simulation._check_energy): the start's kinetic energy,
# its potential energy above the lowest fluid particle and its surface energy sigma L, or the
# largest kinetic plus elastic energy seen since. The solver conserves or dissipates that
# total, so a rise means an instability (the classic scheme at CFL 0.5 gained 9 % in the dam
# break and still looked healthy otherwise)
ENERGY_GROWTH_LIMIT = 0.05
# ... and never less than this share of the acoustic energy scale sum m c0^2: the round-off of
# the elastic energy, a difference of terms of order B / rho0 per unit mass. A fluid at rest
# under pressure has no energy that drives a flow, and without this floor 1e-12 J/m of
# round-off stopped it (the pressurised box of benchmarks/stability.py still)
ENERGY_ROUND_OFF = 1e-10
# a case that would need more steps than this is refused: its time step is absurdly small
MAX_STEPS = 10 ** 10
# ... and one asking for more frames or checkpoints than this (an interval far too small)
MAX_EVENTS = 10 ** 6
CHECKPOINT_NAME = "checkpoint.h5"


class SimulationError(Exception):
    """A run that had to stop (instability, bad state); the message is one line."""


class ConfigurationError(Exception):
    """A case that validates but cannot run as asked (e.g. an unstable fixed dt)."""


# ------------------------------------------------------------------ set-up from a case


def applied_surface_tension(case):
    """The surface tension the chosen model actually applies (CSF: with its free-surface factor)."""
    ph = case.physics
    if ph.surface_tension_model == SurfaceTensionModel.CSF:
        return csf_applied_sigma(ph.surface_tension)
    return ph.surface_tension


def time_step_limits(case, fluid_mass, strength):
    """The step limits of sphnb.physics.timestep at the initial state (s). The acoustic and
    force limits are re-evaluated every step; the others are constant."""
    ph = case.physics
    h = case.h
    return {
        "acoustic": case.time.cfl * h / (ph.c0 + case.reference_speed),
        "force": 0.25 * math.sqrt(h / case.gravity_magnitude) if case.gravity_magnitude > 0 else math.inf,
        "viscous": viscous_limit(h, ph.viscosity / ph.rho0),
        "capillary": capillary_limit(ph.rho0, h, applied_surface_tension(case)),
        "pair stiffness": pair_stiffness_limit(strength, ph.surface_tension_range * h, case.particle_area,
                                               fluid_mass, case.dimension),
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
    periodic = tuple(case.tank.periodic) + (False,) * (3 - case.dimension)
    lengths = tuple(case.tank.lengths) + (0.0,) * (3 - case.dimension)
    vertical = case.dimension - 1
    pen = wall_penetration(case, scene)
    # fluid must stay above the floor's line and between the side walls' lines, each less the
    # penetration allowed; no walls across a periodic axis, none above the open top
    lo = [-math.inf if p or a >= case.dimension else -pen for a, p in enumerate(periodic)]
    hi = [math.inf if p or a >= vertical else n + pen for a, (n, p) in enumerate(zip(lengths, periodic))]
    return Control(
        cfl=float(case.time.cfl),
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
        top=math.inf if periodic[vertical] else case.tank.height,  # the side walls end at the tank's top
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
        import os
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


def output_times(case, t_from, t_end):
    """Requested frame times in (t_from, t_end], sorted, listed and interval-based."""
    times = set(t for t in case.output.times if t_from < t <= t_end + 1e-12)
    if case.output.interval > 0:
        k = math.floor(t_from / case.output.interval + 1e-9) + 1
        while k * case.output.interval <= t_end + 1e-12:
            times.add(round(k * case.output.interval, 12))
            k += 1
    return sorted(times)


_COMPILED = {}


def compiled_integrator(features):
    """Passes and integrator for a feature set, compiled once per process (and cached on disk)."""
    if features not in _COMPILED:
        # Start numba's threading layer first: a freshly compiled caller of parallel
        # functions loaded from the cache needs its symbols, and would otherwise abort
        # with "LLVM ERROR: Symbol not found: allocate_sched".
        nb.get_num_threads()
        _COMPILED[features] = make_integrator(make_passes(features))
    return _COMPILED[features]


def _cache_marker(features):
    """The file that says a feature set's code is in numba's disk cache for these sources."""
    from .loops import SOURCES_DIGEST
    from .physics.kernel import wendland_w

    folder = Path(wendland_w._cache._cache_path)  # where numba keeps sphnb's cache
    key = hashlib.sha1(f"{features.tag()}:{SOURCES_DIGEST}:{nb.__version__}".encode()).hexdigest()[:16]
    return folder / f"sphnb-warm-{key}"


def needs_child_compile(features):
    """Neither this process nor numba's disk cache holds the feature set's code yet: a command
    should call compile_in_child before it runs (a process that holds the code runs that)."""
    return features not in _COMPILED and not _cache_marker(features).exists()


def compile_in_child(case):
    """Compile the case's code in a child process, so that this process loads it from numba's
    disk cache like every later run does.

    With fastmath's reassociation a freshly compiled pass and the same pass loaded from the
    cache round differently in the last bits (the 50^2 Taylor-Green vortex's decay error
    0.164478 against 0.164095): a first run that compiled its own code, and its resume, which
    loads it, would part ways. Loading always keeps reruns and resumes bit for bit. Returns
    False (and the caller compiles in this process, as before) when the child fails or the
    cache is not writable."""
    features = features_for(case)
    marker = _cache_marker(features)
    if marker.exists():
        return True
    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "case.toml"
        toml.write_text(case.to_toml(), encoding="utf-8")
        code = f"from sphnb.solver import _warm; _warm({str(toml)!r}, {str(Path(tmp) / 'run')!r})"
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return done.returncode == 0 and marker.exists()


def _warm(case_path, out_dir):
    """The child of compile_in_child: a run of no length compiles every pass the case uses."""
    case = load_case(case_path)
    sim = Simulation.from_case(case, out_dir=out_dir)
    sim.run(t_end=1e-9 * case.time.end, overwrite=True)
    marker = _cache_marker(sim.features)
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(sim.features.tag() + "\n", encoding="utf-8")


# ------------------------------------------------------------------ the simulation


@dataclass
class Progress:
    t: float
    t_end: float
    step: int
    steps_per_s: float
    wall_s: float
    dt: float


class Simulation:
    """One run: its case, particle state, output files and compiled integrator."""

    def __init__(self, case, state, out_dir, scene=None, resumed=False):
        self.case = case
        self.state = state
        self.out_dir = Path(out_dir)
        self.scene = scene if scene is not None else build_scene(case)
        self.grid = self.scene.grid
        self.grid_params = self.grid.params()
        self.features = features_for(case)
        self.st_strength = case_pair_strength(case)
        fluid = state.kind == FLUID
        self.fluid_mass = float(np.mean(state.m[fluid]))
        self.limits = time_step_limits(case, self.fluid_mass, self.st_strength)
        self._check_limits()
        self.prm = make_params(case, self.scene, self.st_strength)
        self.ctl = control(case, self.scene, self.limits)
        self.report = np.zeros(1, REPORT)
        self.resumed = resumed
        self.interrupted = None
        self.run_file = None
        self.energy_reference = None
        self.moving_energy_peak = 0.0
        state.allocate_work(self.grid, neighbour_capacity(4, case.dimension), self.features)

    @classmethod
    def from_case(cls, case, out_dir=None):
        check_memory(case)
        scene = build_scene(case)
        state = State.from_scene(scene)
        out = Path(out_dir) if out_dir else Path(case.output.directory or f"runs/{case.name}")
        sim = cls(case, state, out, scene=scene)
        sim.check_fixed_dt()
        return sim

    @classmethod
    def from_checkpoint(cls, path):
        arrays, attrs = load_checkpoint(path, required=CHECKPOINT_ARRAYS)
        case = parse_case(attrs["case_toml"], source=f"{path} (stored case)")
        state = State.from_arrays(arrays, attrs["t"], attrs["step"])
        sim = cls(case, state, Path(path).parent, resumed=True)
        if state.n != sim.scene.n:
            raise SimulationError(f"{path}: checkpoint holds {state.n} particles but its case builds {sim.scene.n}")
        return sim

    # -------------------------------------------------------------- configuration

    def _check_limits(self):
        """Refuse a case whose time step would be zero, not a number, or absurdly small."""
        for name, limit in self.limits.items():
            if not limit > 0.0:  # also NaN
                raise ConfigurationError(
                    f"{self.case.source}: the {name} time-step limit is {limit:g} s, so the run could never "
                    f"advance: check {LIMIT_KEYS[name]}")
        self.expected_steps()
        out, span = self.case.output, self.case.time.end - self.state.t
        for key, interval in (("output.interval", out.interval), ("output.checkpoint_interval", out.checkpoint_interval)):
            if interval > 0 and not span / interval <= MAX_EVENTS:
                raise ConfigurationError(
                    f"{self.case.source}: {key} = {interval:g} s asks for about {span / interval:.3g} events before "
                    f"time.end (at most {MAX_EVENTS:.0e}): choose a longer interval")

    def stable_dt(self):
        return min(self.limits.values())

    def check_fixed_dt(self):
        dt = self.case.time.dt
        if dt <= 0:
            return
        name, limit = min(self.limits.items(), key=lambda kv: kv[1])
        if dt > limit:
            raise ConfigurationError(
                f"{self.case.source}: time.dt = {dt:g} s exceeds the stable step {limit:.4g} s "
                f"({name} limit): lower time.dt, or set it to 0 for an adaptive step"
            )

    def expected_steps(self, t_end=None):
        """Steps to t_end at the initial step size; refuses counts beyond MAX_STEPS."""
        t_end = self.case.time.end if t_end is None else t_end
        dt = self.case.time.dt or self.stable_dt()
        steps = (t_end - self.state.t) / dt
        if not steps <= MAX_STEPS:  # also inf and NaN
            name = min(self.limits, key=self.limits.get)
            raise ConfigurationError(
                f"{self.case.source}: the run would need about {steps:.3g} steps of {dt:.3g} s (at most "
                f"{MAX_STEPS:.0e}): the {name} limit is too small, check {LIMIT_KEYS[name]} and time.end")
        return max(int(math.ceil(steps)), 0)

    # -------------------------------------------------------------- compiled calls

    @property
    def integrator(self):
        return compiled_integrator(self.features)

    @property
    def passes(self):
        return self.integrator.passes

    def initialise(self):
        """Sort the particles; for a fresh run also evaluate the initial rates."""
        it, s = self.integrator, self.state
        bad = it.initialise(s.particles, s.work, self.prm, self.grid_params, self.report)
        if bad >= 0:
            raise SimulationError(self._particle_text("initial particle outside the domain", bad))
        s.grow_neighbour_lists(int(self.report[0]["capacity"]))
        if not self.resumed:
            it.evaluate(s.particles, s.work, self.prm, self.grid_params, s.work.nbr)
        self.report[0]["t"] = s.t
        self.report[0]["step"] = s.step

    def advance(self, t_stop, max_steps):
        s = self.state
        status = self.integrator.advance(s.particles, s.work, self.prm, self.grid_params, self.ctl, self.report,
                                         float(t_stop), int(max_steps))
        s.t = float(self.report[0]["t"])
        s.step = int(self.report[0]["step"])
        s.grow_neighbour_lists(int(self.report[0]["capacity"]))
        return status

    # -------------------------------------------------------------- diagnostics

    def pressure(self):
        prm = self.prm
        return tait_pressure(self.state.rho, prm.rho0, prm.b, prm.gamma) + prm.p_b

    def energies(self):
        s = self.state
        return energy_budget(s.particles, s.work, self.prm, self.passes, self.grid_params)

    def diagnostics(self):
        """Energies, mass, fluid area, centroid, density extremes, speed, last step (sphnb.diagnostics)."""
        out = self.energies()
        out.update(bulk_diagnostics(self.state.particles, self.prm.rho0))
        out["dt"] = float(self.report[0]["dt"])
        return out

    def free_surface(self):
        s = self.state
        return free_surface_flag(s.particles, s.work, self.prm, self.passes, self.grid_params)

    def removed(self):
        """(count, mass) of the fluid particles removed so far with `tank.outflow = "remove"`."""
        gone = self.state.kind == REMOVED
        return int(np.count_nonzero(gone)), float(np.sum(self.state.m[gone]))

    def frame_arrays(self, surface=None):
        s = self.state
        order = s.in_id_order()
        order = order[s.kind[order] != REMOVED]  # removed particles are not in the frames
        full = {"x": s.x, "v": s.v, "rho": s.rho, "p": self.pressure(), "m": s.m, "kind": s.kind, "id": s.pid}
        if "surface" in self.case.output.fields:
            full["surface"] = self.free_surface() if surface is None else surface
        return {k: np.ascontiguousarray(full[k][order]) for k in self.case.output.fields}

    # -------------------------------------------------------------- files

    @property
    def run_path(self):
        return self.out_dir / f"{self.case.name}.h5"

    @property
    def checkpoint_path(self):
        return self.out_dir / CHECKPOINT_NAME

    def metadata(self):
        return {
            "sphnb_version": __version__,
            "numba_version": nb.__version__,
            "numpy_version": np.__version__,
            "threads": nb.get_num_threads(),
            "dimension": self.case.dimension,
            "n_particles": self.state.n,
            "n_fluid": int(np.count_nonzero(self.state.kind == FLUID)),
            "pair_strength": self.st_strength,
        }

    def open_output(self, overwrite=False):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.resumed:
            self.run_file = RunFile.open_append(self.run_path, after_time=self.state.t)
        else:
            if not overwrite and (self.run_path.exists() or self.checkpoint_path.exists()):
                raise ConfigurationError(
                    f"{self.out_dir}: a run already exists here: resume it with `sphnb resume "
                    f"{self.checkpoint_path}`, choose another --out, or pass --overwrite"
                )
            if self.checkpoint_path.exists():
                self.checkpoint_path.unlink()
            self.run_file = RunFile.create(self.run_path, case_toml=self.case.to_toml(), dim=self.case.dimension,
                                           attrs=self.metadata())

    def write_frame(self):
        attrs = self.diagnostics() if self.case.output.energy else {}
        if self.case.tank.outflow == Outflow.REMOVE:
            attrs["removed_particles"], attrs["removed_mass"] = self.removed()
        surface = None
        if self.case.probes or self.case.gauges:
            s = self.state
            surface = self.free_surface()
            attrs.update(frame_probe_values(self.case, s.x, s.v, self.pressure(), s.rho, s.m, s.kind, surface))
        self.run_file.write_frame(t=self.state.t, step=self.state.step, arrays=self.frame_arrays(surface),
                                  attrs=attrs)

    def write_checkpoint(self):
        attrs = {"t": self.state.t, "step": self.state.step, "case_toml": self.case.to_toml(),
                 "run_file": self.run_path.name, "last_dt": float(self.report[0]["dt"])}
        attrs.update(self.metadata())
        save_checkpoint(self.checkpoint_path, self.state.checkpoint_arrays(), attrs)

    # -------------------------------------------------------------- the event loop

    def run(self, t_end=None, progress=None, overwrite=False, chunk_seconds=0.5):
        """Advance to t_end, writing frames and checkpoints; returns the final Progress."""
        case = self.case
        t_end = case.time.end if t_end is None else float(t_end)
        self.open_output(overwrite=overwrite)
        try:
            self.initialise()
            if not self.resumed:
                self.write_frame()
            self.energy_reference = (self.energies()["total_energy"], self.energy_scale())
            self.moving_energy_peak = 0.0
            frames = output_times(case, self.state.t, t_end)
            ck_int = case.output.checkpoint_interval
            # checkpoint k falls at k * interval, computed afresh (not accumulated) so that a
            # resumed run stops at bit-identical event times
            ck_index = math.floor(self.state.t / ck_int + 1e-9) + 1 if ck_int > 0 else 0
            next_ck = ck_index * ck_int if ck_int > 0 else math.inf
            ck_wall = case.output.checkpoint_minutes * 60.0 if case.output.checkpoint_minutes > 0 else math.inf
            last_ck_wall = time.perf_counter()
            start_wall = time.perf_counter()
            start_step = self.state.step
            chunk = 10
            old_handlers = self._install_signal_handlers()
            try:
                while self.state.t < t_end - 1e-12 * max(1.0, t_end):
                    if case.time.max_steps and self.state.step >= case.time.max_steps:
                        break
                    t_stop = min([t_end, next_ck] + frames[:1])
                    steps = chunk
                    if case.time.max_steps:
                        steps = min(steps, case.time.max_steps - self.state.step)
                    c0 = time.perf_counter()
                    status = self.advance(t_stop, steps)
                    elapsed = time.perf_counter() - c0
                    if status >= 10:
                        self._fail(status)
                    self._check_energy()
                    # aim each compiled chunk at chunk_seconds of wall time
                    if elapsed > 0:
                        chunk = int(min(max(chunk * chunk_seconds / max(elapsed, 1e-6), 1), 100000))
                    if status == REACHED_STOP:
                        if frames and abs(self.state.t - frames[0]) <= 1e-9 * max(1.0, frames[0]):
                            self.write_frame()
                            frames.pop(0)
                        if self.state.t >= next_ck - 1e-9 * max(1.0, next_ck):
                            self.write_checkpoint()
                            last_ck_wall = time.perf_counter()
                            ck_index += 1
                            next_ck = ck_index * ck_int
                    if time.perf_counter() - last_ck_wall > ck_wall:
                        self.write_checkpoint()
                        last_ck_wall = time.perf_counter()
                    if progress is not None:
                        wall = time.perf_counter() - start_wall
                        progress(Progress(self.state.t, t_end, self.state.step,
                                          (self.state.step - start_step) / wall if wall > 0 else 0.0,
                                          wall, float(self.report[0]["dt"])))
                    if self.interrupted is not None:
                        self.write_checkpoint()
                        raise KeyboardInterrupt(self.interrupted)
            finally:
                self._restore_signal_handlers(old_handlers)
            # the final state is always a frame and a checkpoint
            if not self.run_file.n_frames or abs(self._last_frame_time() - self.state.t) > 1e-12:
                self.write_frame()
            self.write_checkpoint()
            wall = time.perf_counter() - start_wall
            return Progress(self.state.t, t_end, self.state.step,
                            (self.state.step - start_step) / wall if wall > 0 else 0.0, wall,
                            float(self.report[0]["dt"]))
        finally:
            self.run_file.close()

    def _last_frame_time(self):
        frames = list_frames(self.run_path)
        return frames[-1][1] if frames else -1.0

    # -------------------------------------------------------------- failures and signals

    def _particle_text(self, cause, row):
        s = self.state
        kind = KIND_NAMES.get(int(s.kind[row]), "particle")
        pos = ", ".join(f"{c:.4g}" for c in s.x[row])
        vel = ", ".join(f"{c:.3g}" for c in s.v[row])
        return f"{cause}: {kind} particle id {int(s.pid[row])} at x = ({pos}) m, v = ({vel}) m/s"

    def energy_scale(self):
        """The energy that can turn into motion (J/m in 2-D, J in 3-D): kinetic, potential above the lowest fluid
        particle and, with surface tension, sigma times the free-surface length."""
        s, prm = self.state, self.prm
        f = s.kind == FLUID
        gravity = np.array([prm.gx, prm.gy, prm.gz][: s.dim])
        height = -(s.x[f] @ gravity)  # potential per unit mass
        scale = 0.5 * float(np.sum(s.m[f] * np.einsum("ij,ij->i", s.v[f], s.v[f])))
        scale += float(np.sum(s.m[f] * (height - height.min())))
        if self.features.surface_tension:
            scale += self.case.physics.surface_tension * surface_length(s.particles, s.work, prm, self.passes,
                                                                         self.grid_params)
        return max(scale, ENERGY_ROUND_OFF * float(np.sum(s.m[f])) * prm.c0 ** 2)

    def _check_energy(self):
        """Stop when the total energy has grown beyond ENERGY_GROWTH_LIMIT of the energy that
        drives the flow: the initial scale, or the largest kinetic plus elastic energy seen so
        far when more has been set free since (a cohesive droplet turns surface and bulk
        energy into motion; an instability grows the kinetic energy it is judged by only as
        fast as its own error, so it is still caught)."""
        e0, scale = self.energy_reference
        budget = self.energies()
        self.moving_energy_peak = max(self.moving_energy_peak, budget["kinetic_energy"] + budget["elastic_energy"])
        scale = max(scale, self.moving_energy_peak)
        if not scale > 0.0:
            return
        e = budget["total_energy"]
        if e - e0 > ENERGY_GROWTH_LIMIT * scale:
            s = self.state
            f = np.flatnonzero(s.kind == FLUID)
            fastest = int(f[np.argmax(np.einsum("ij,ij->i", s.v[f], s.v[f]))])
            cause = (f"total energy grew by {100 * (e - e0) / scale:.1f} % of the energy that drives the flow "
                     f"({e0:.6g} -> {e:.6g} {'J/m' if self.case.dimension == 2 else 'J'}), an instability; fastest")
            where = f"step {s.step}, t = {s.t:.6g} s"
            keep = f"; last good checkpoint: {self.checkpoint_path}" if self.checkpoint_path.exists() else ""
            raise SimulationError(f"run stopped at {where}: {self._particle_text(cause, fastest)}{keep}; "
                                  f"frames kept in {self.run_path}")

    def _fail(self, status):
        s = self.state
        rep = self.report[0]
        row = int(rep["bad"])
        where = f"step {s.step}, t = {s.t:.6g} s"
        cause = FAILURES[status]
        if status in (FAIL_DENSITY_LOW, FAIL_DENSITY_HIGH):
            bound = RHO_LOW if status == FAIL_DENSITY_LOW else RHO_HIGH
            cause += f" (rho = {rep['value']:.1f} kg/m^3, bound {bound} rho0)"
        if status == FAIL_DT:
            text = f"{cause} (dt = {rep['dt']:.3g} s)"
        else:  # a domain failure stops before the reorder, so the row still indexes the state
            text = self._particle_text(cause, row)
        if status == FAIL_DOMAIN:
            text += ' (tank.outflow = "remove" takes such particles out and goes on)'
        keep = f"; last good checkpoint: {self.checkpoint_path}" if self.checkpoint_path.exists() else ""
        raise SimulationError(f"run stopped at {where}: {text}{keep}; frames kept in {self.run_path}")

    def _install_signal_handlers(self):
        def handler(signum, frame):
            self.interrupted = signal.Signals(signum).name

        old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                old[sig] = signal.signal(sig, handler)
            except ValueError:  # not the main thread
                pass
        return old

    def _restore_signal_handlers(self, old):
        for sig, h in old.items():
            signal.signal(sig, h)
