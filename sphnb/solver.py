"""Run orchestration: from a Case (or a checkpoint) to frames and checkpoints.

Python decides *when* things happen (outputs, checkpoints, progress, Ctrl-C);
the compiled `advance` does everything between two such events.
"""
import math
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from . import __version__
from .case import parse_case
from .integrate import (
    C_CFL, C_CHECK_WALLS, C_DT_CONST, C_DT_FIXED, C_DT_MIN, C_INV_CX, C_INV_CY, C_NX, C_OX, C_OY, C_RHO_HIGH,
    C_RHO_LOW, C_SHEPARD, C_UX, C_UY, C_WALL_X0, C_WALL_X1, C_WALL_Y0, C_WALL_Y1, FAILURES, FAIL_DENSITY_HIGH,
    FAIL_DENSITY_LOW, FAIL_DT, N_CONTROL, R_BAD, R_DT, R_STEP, R_T, R_VALUE, REACHED_STOP,
    make_integrator,
)
from .kernels import SUPPORT, wendland_c2_constant, wendland_w
from .output import RunFile, list_frames, load_checkpoint, save_checkpoint
from .passes import (
    DUMMY, NO_WALL, N_PARAMS, P_AD, P_ALPHA, P_B, P_BETA, P_C0, P_GAMMA, P_GX, P_GY, P_H, P_LJ_D, P_LJ_R0, P_MU,
    P_NX, P_NY, P_LX, P_LY, P_PB, P_RHO0, P_SHIFT, P_SHIFT_MAX, P_SIGMA, P_ST_R, P_ST_S, P_SUPPORT2, P_W0, P_W_DX,
    P_XSPH, REPULSIVE, SCHEMES,
    FREE_SURFACE_DIV_R, SURFACE_TENSION_MODELS, Features, make_passes,
)
from .physics import tait_elastic_energy, tait_pressure
from .probes import frame_probe_values
from .scene import KIND_NAMES, build_scene
from .state import CHECKPOINT_ARRAYS, State
from .surface import pair_stiffness_time_step, pair_strength

# sane density bounds (ratio to rho0) watched every step
RHO_LOW, RHO_HIGH = 0.7, 1.5
# the run stops when its total energy rises above the start by this share of the start's
# kinetic energy plus its potential energy above the lowest fluid particle: the solver
# only dissipates, so a rise means an instability (benchmarks/stability.py: the
# classic scheme at CFL 0.5 gained 9 % in the dam break and still looked healthy)
ENERGY_GROWTH_LIMIT = 0.05
CHECKPOINT_NAME = "checkpoint.h5"


class SimulationError(Exception):
    """A run that had to stop (instability, bad state); the message is one line."""


class ConfigurationError(Exception):
    """A case that validates but cannot run as asked (e.g. an unstable fixed dt)."""


# ------------------------------------------------------------------ set-up from a case


def features_for(case):
    ph = case.physics
    return Features(
        scheme=SCHEMES[ph.scheme],
        artificial_viscosity=int(ph.alpha > 0.0 or ph.beta > 0.0),
        laminar_viscosity=int(ph.viscosity > 0.0),
        surface_tension=int(ph.surface_tension > 0.0),
        xsph=int(ph.xsph > 0.0),
        wall=NO_WALL if all(case.tank.periodic) else DUMMY if case.tank.wall == "dummy" else REPULSIVE,
        shepard=int(ph.shepard_interval > 0),
        periodic=int(case.tank.periodic[0]) | 2 * int(case.tank.periodic[1]),
        surface_tension_model=SURFACE_TENSION_MODELS[ph.surface_tension_model],
        shifting=int(ph.shifting > 0.0),
    )


def parameters(case, scene, st_strength):
    """The float parameter array read by the compiled passes (indices in passes.py)."""
    ph = case.physics
    h = case.h
    prm = np.zeros(N_PARAMS)
    prm[P_H] = h
    prm[P_AD] = wendland_c2_constant(h, case.dimension)
    prm[P_SUPPORT2] = (SUPPORT * h) ** 2
    prm[P_RHO0] = ph.rho0
    prm[P_B] = ph.rho0 * ph.c0 ** 2 / ph.gamma
    prm[P_GAMMA] = ph.gamma
    prm[P_C0] = ph.c0
    prm[P_GX], prm[P_GY] = ph.gravity
    prm[P_ALPHA] = ph.alpha
    prm[P_BETA] = ph.beta
    prm[P_MU] = ph.viscosity
    prm[P_XSPH] = ph.xsph
    csf = ph.surface_tension_model == "csf"
    prm[P_ST_S] = 0.0 if csf else st_strength  # the pair force is off with CSF
    prm[P_SIGMA] = ph.surface_tension if csf else 0.0
    prm[P_ST_R] = ph.surface_tension_range * h
    prm[P_LJ_R0] = scene.repulsive_r0
    prm[P_LJ_D] = scene.repulsive_strength
    prm[P_W0] = prm[P_AD]  # W(0) = a_D for Wendland C2
    prm[P_PB] = ph.background_pressure
    # shifting drift -A h U sum_j [...] V_j grad W (passes.shifting_velocity), capped at U
    prm[P_SHIFT] = ph.shifting * h * case.reference_speed
    prm[P_SHIFT_MAX] = case.reference_speed
    prm[P_W_DX] = wendland_w(case.nearest_spacing, h, prm[P_AD])
    prm[P_NX] = scene.grid.nx
    prm[P_NY] = scene.grid.ny
    prm[P_LX] = case.tank.width
    prm[P_LY] = case.tank.height
    return prm


def time_step_limits(case, fluid_mass, st_strength):
    """The step limits of physics.md at the initial state (s). The acoustic and
    force limits are re-evaluated every step; the others are constant."""
    ph = case.physics
    h = case.h
    v_ref = case.reference_speed
    limits = {
        "acoustic": case.time.cfl * h / (ph.c0 + v_ref),
        "force": 0.25 * math.sqrt(h / case.gravity_magnitude) if case.gravity_magnitude > 0 else math.inf,
        "viscous": 0.125 * h * h / (ph.viscosity / ph.rho0) if ph.viscosity > 0 else math.inf,
        "capillary": 0.25 * math.sqrt(ph.rho0 * h ** 3 / (2 * math.pi * ph.surface_tension)) if ph.surface_tension > 0 else math.inf,
        "pair stiffness": (pair_stiffness_time_step(case, st_strength, fluid_mass)
                           if ph.surface_tension_model == "pairwise" else math.inf),
    }
    return limits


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
        # functions loaded from the cache needs its symbols, and would otherwise
        # abort with "LLVM ERROR: Symbol not found: allocate_sched".
        nb.get_num_threads()
        _COMPILED[features] = make_integrator(make_passes(features))
    return _COMPILED[features]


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
        self.features = features_for(case)
        self.st_strength = pair_strength(case)
        fluid = state.kind == 0
        self.fluid_mass = float(np.mean(state.m[fluid]))
        self.limits = time_step_limits(case, self.fluid_mass, self.st_strength)
        self.prm = parameters(case, self.scene, self.st_strength)
        self.ctl = self._control()
        self.report = np.zeros(5)
        self.resumed = resumed
        self.interrupted = None
        self.run_file = None
        self.wall_start = time.perf_counter()
        state.allocate_work(self.grid.n_cells)

    @classmethod
    def from_case(cls, case, out_dir=None):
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

    def _control(self):
        case, g = self.case, self.grid
        ctl = np.zeros(N_CONTROL)
        ctl[C_CFL] = case.time.cfl
        ctl[C_DT_CONST] = min(self.limits["viscous"], self.limits["capillary"], self.limits["pair stiffness"], 1e30)
        ctl[C_DT_FIXED] = case.time.dt
        ctl[C_DT_MIN] = 1e-4 * min(self.limits.values())
        ctl[C_RHO_LOW] = RHO_LOW
        ctl[C_RHO_HIGH] = RHO_HIGH
        px, py = case.tank.periodic
        ctl[C_WALL_X0] = -math.inf if px else 0.0  # no walls across a periodic axis
        ctl[C_WALL_X1] = math.inf if px else case.tank.width
        ctl[C_WALL_Y0] = -math.inf if py else 0.0
        ctl[C_WALL_Y1] = math.inf if py else case.tank.height  # top of the side walls
        ctl[C_CHECK_WALLS] = 1.0
        ctl[C_OX], ctl[C_OY] = g.origin
        ctl[C_UX], ctl[C_UY] = g.upper
        ctl[C_INV_CX] = 1.0 / g.cell[0]
        ctl[C_INV_CY] = 1.0 / g.cell[1]
        ctl[C_NX] = g.nx
        ctl[C_SHEPARD] = case.physics.shepard_interval
        return ctl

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
        t_end = self.case.time.end if t_end is None else t_end
        dt = self.case.time.dt or self.stable_dt()
        return int(math.ceil((t_end - self.state.t) / dt))

    # -------------------------------------------------------------- compiled calls

    @property
    def integrator(self):
        return compiled_integrator(self.features)

    def _args(self):
        s, w = self.state, self.state.work
        return (s.x, s.v, s.rho, s.m, s.kind, s.pid, s.acc, s.drho, s.xsph, w["vh"], w["rhoh"], w["p"], w["c"],
                w["cell_of"], w["cell"], w["order"], w["cell_start"], w["tmp2"], w["tmp1"], w["tmp_kind"],
                w["tmp_pid"], w["nbr"], w["colour"], self.prm)

    def initialise(self):
        """Sort the particles; for a fresh run also evaluate the initial rates."""
        it = self.integrator
        bad = it.initialise(*self._args(), self.ctl)
        if bad >= 0:
            raise SimulationError(self._particle_text("initial particle outside the domain", bad))
        if not self.resumed:
            s, w = self.state, self.state.work
            it.evaluate(s.x, s.v, s.rho, w["p"], w["c"], s.m, s.kind, w["cell"], w["cell_start"], self.prm,
                        s.acc, s.drho, s.xsph, w["nbr"], w["colour"])
        self.report[R_T] = self.state.t
        self.report[R_STEP] = self.state.step

    def advance(self, t_stop, max_steps):
        status = self.integrator.advance(*self._args(), self.ctl, self.report, float(t_stop), int(max_steps))
        self.state.t = float(self.report[R_T])
        self.state.step = int(self.report[R_STEP])
        return status

    # -------------------------------------------------------------- diagnostics

    def pressure(self):
        ph = self.case.physics
        b = ph.rho0 * ph.c0 ** 2 / ph.gamma
        return tait_pressure(self.state.rho, ph.rho0, b, ph.gamma) + ph.background_pressure

    def diagnostics(self):
        """Mass, fluid area and energies of the fluid (physics.md, "Energy")."""
        s, ph = self.state, self.case.physics
        f = s.kind == 0
        m, v, x, rho = s.m[f], s.v[f], s.x[f], s.rho[f]
        b = ph.rho0 * ph.c0 ** 2 / ph.gamma
        g = np.asarray(ph.gravity)
        ratio = rho / ph.rho0
        elastic = tait_elastic_energy(rho, ph.rho0, b, ph.gamma)
        kinetic = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
        potential = -float(np.sum(m * (x @ g)))
        elastic_total = float(np.sum(m * elastic))
        mass = float(np.sum(m))
        centroid = (m @ x) / mass
        return {
            "kinetic_energy": kinetic,
            "potential_energy": potential,
            "elastic_energy": elastic_total,
            "total_energy": kinetic + potential + elastic_total,
            "mass": mass,
            "fluid_area": float(np.sum(m / rho)),
            "centroid_x": float(centroid[0]),
            "centroid_y": float(centroid[1]),
            "max_density_ratio": float(np.max(ratio)),
            "min_density_ratio": float(np.min(ratio)),
            "max_speed": float(np.sqrt(np.max(np.einsum("ij,ij->i", v, v)))),
            "dt": float(self.report[R_DT]),
        }

    def free_surface(self):
        """int8 flag of the free-surface fluid particles, div r < FREE_SURFACE_DIV_R
        (passes.colour_gradient), on the current (sorted) state. With CSF this
        overwrites the colour buffer with the same values the next evaluation computes."""
        s, w = self.state, self.state.work
        self.integrator.passes.colour_gradient(s.x, s.rho, s.m, s.kind, w["cell"], w["cell_start"], self.prm,
                                               w["colour"])  # its third column is div r
        return ((s.kind == 0) & (w["colour"][:, 2] < FREE_SURFACE_DIV_R)).astype(np.int8)

    def frame_arrays(self, surface=None):
        s = self.state
        order = s.in_id_order()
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
            "n_fluid": int(np.count_nonzero(self.state.kind == 0)),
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
        surface = None
        if self.case.probes or self.case.gauges:
            s = self.state
            surface = self.free_surface()
            attrs.update(frame_probe_values(self.case, s.x, s.v, self.pressure(), s.rho, s.m, s.kind, surface))
        self.run_file.write_frame(t=self.state.t, step=self.state.step, arrays=self.frame_arrays(surface),
                                  attrs=attrs)

    def write_checkpoint(self):
        attrs = {"t": self.state.t, "step": self.state.step, "case_toml": self.case.to_toml(),
                 "run_file": self.run_path.name, "last_dt": float(self.report[R_DT])}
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
            self.energy_reference = (self.diagnostics()["total_energy"], self.energy_scale())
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
                                          wall, float(self.report[R_DT])))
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
                            float(self.report[R_DT]))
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
        """Kinetic energy plus potential energy above the lowest fluid particle (J/m)."""
        s, ph = self.state, self.case.physics
        f = s.kind == 0
        g = np.asarray(ph.gravity)
        height = -(s.x[f] @ g)  # potential per unit mass
        d = self.diagnostics()
        return d["kinetic_energy"] + float(np.sum(s.m[f] * (height - height.min())))

    def _check_energy(self):
        """Stop when the total energy has grown beyond ENERGY_GROWTH_LIMIT (see there)."""
        e0, scale = self.energy_reference
        if not scale > 0.0:
            return
        e = self.diagnostics()["total_energy"]
        if e - e0 > ENERGY_GROWTH_LIMIT * scale:
            s = self.state
            f = np.flatnonzero(s.kind == 0)
            fastest = int(f[np.argmax(np.einsum("ij,ij->i", s.v[f], s.v[f]))])
            cause = (f"total energy grew by {100 * (e - e0) / scale:.1f} % of the initial kinetic + potential "
                     f"energy ({e0:.6g} -> {e:.6g} J/m), an instability; fastest")
            where = f"step {s.step}, t = {s.t:.6g} s"
            keep = f"; last good checkpoint: {self.checkpoint_path}" if self.checkpoint_path.exists() else ""
            raise SimulationError(f"run stopped at {where}: {self._particle_text(cause, fastest)}{keep}; "
                                  f"frames kept in {self.run_path}")

    def _fail(self, status):
        s = self.state
        row = int(self.report[R_BAD])
        where = f"step {s.step}, t = {s.t:.6g} s"
        cause = FAILURES[status]
        if status in (FAIL_DENSITY_LOW, FAIL_DENSITY_HIGH):
            bound = RHO_LOW if status == FAIL_DENSITY_LOW else RHO_HIGH
            cause += f" (rho = {self.report[R_VALUE]:.1f} kg/m^3, bound {bound} rho0)"
        if status == FAIL_DT:
            text = f"{cause} (dt = {self.report[R_DT]:.3g} s)"
        else:  # a domain failure stops before the reorder, so the row still indexes the state
            text = self._particle_text(cause, row)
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
