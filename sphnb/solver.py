"""Run orchestration: from a Case (or a checkpoint) to frames and checkpoints.

Python decides *when* things happen (outputs, checkpoints, progress, Ctrl-C); the
compiled `advance` (sphnb.integrate) does everything between two such events. What a run
may do is fixed before it starts (sphnb.limits), its compiled code comes from
sphnb.compiled, and sphnb.monitors watches it between the compiled chunks.
"""
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from . import __version__
from .case import parse_case
from .compiled import compiled_integrator, is_compiled, mark_compiled
from .diagnostics import bulk_diagnostics, energy_budget, free_surface_flag
from .features import case_materials, features_for
from .integrate import REACHED_STOP, REPORT
from .limits import (
    ConfigurationError, check_fixed_dt, check_limits, check_memory, control, expected_steps, time_step_limits,
)
from .monitors import EnergyMonitor, SimulationError, caught_signals, health_failure, particle_text
from .options import FLUID, REMOVED, Outflow
from .output import CheckpointError, RunFile, list_frames, load_checkpoint, save_checkpoint
from .params import make_params
from .physics.eos import material_table, tait_pressure_of
from .probes import frame_probe_values
from .scene import build_scene, case_pair_strength
from .state import State, missing_checkpoint_arrays, neighbour_capacity

CHECKPOINT_NAME = "checkpoint.h5"


def output_times(case, t_from, t_end):
    """Requested frame times in (t_from, t_end], sorted, listed and interval-based."""
    times = set(t for t in case.output.times if t_from < t <= t_end + 1e-12)
    if case.output.interval > 0:
        k = math.floor(t_from / case.output.interval + 1e-9) + 1
        while k * case.output.interval <= t_end + 1e-12:
            times.add(round(k * case.output.interval, 12))
            k += 1
    return sorted(times)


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
        check_limits(case, self.limits, state.t)
        self.prm = make_params(case, self.scene, self.st_strength)
        self.ctl = control(case, self.scene, self.limits)
        self.report = np.zeros(1, REPORT)
        self.loop_seconds = 0.0  # wall time inside the compiled time loop (`run`), frames and checkpoints apart
        self.resumed = resumed
        self.interrupted = None
        self.run_file = None
        self.energy_monitor = None
        state.allocate_work(self.grid, neighbour_capacity(4, case.dimension), self.features,
                            material_table(case_materials(case)))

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
        arrays, attrs = load_checkpoint(path, required=("case_toml", "t", "step"))
        missing = missing_checkpoint_arrays(arrays)
        if missing:
            raise CheckpointError(f"{path}: checkpoint lacks required entries: {', '.join(missing)}")
        case = parse_case(attrs["case_toml"], source=f"{path} (stored case)")
        state = State.from_arrays(arrays, attrs["t"], attrs["step"])
        sim = cls(case, state, Path(path).parent, resumed=True)
        if state.n != sim.scene.n:
            raise SimulationError(f"{path}: checkpoint holds {state.n} particles but its case builds {sim.scene.n}")
        return sim

    # -------------------------------------------------------------- limits (sphnb.limits)

    def stable_dt(self):
        return min(self.limits.values())

    def check_fixed_dt(self):
        check_fixed_dt(self.case, self.limits)

    def expected_steps(self, t_end=None):
        """Steps to t_end at the initial step size; refuses counts beyond MAX_STEPS."""
        return expected_steps(self.case, self.limits, self.state.t, t_end)

    # -------------------------------------------------------------- compiled calls

    @property
    def integrator(self):
        return compiled_integrator(self.features)

    @property
    def compiled(self):
        """numba's disk cache holds this run's code (sphnb.compiled)."""
        return is_compiled(self.features)

    @property
    def passes(self):
        return self.integrator.passes

    def initialise(self):
        """Sort the particles; for a fresh run also evaluate the initial rates."""
        it, s = self.integrator, self.state
        bad = it.initialise(s.particles, s.work, self.prm, self.grid_params, self.report)
        if bad >= 0:
            raise SimulationError(particle_text(s, "initial particle outside the domain", bad))
        s.grow_neighbour_lists(int(self.report[0]["capacity"]))
        if not self.resumed:
            it.evaluate(s.particles, s.work, self.prm, self.grid_params, s.work.nbr)
        self.report[0]["t"] = s.t
        self.report[0]["step"] = s.step

    @property
    def advective_steps(self):
        """The advective steps this process has begun (dual-criteria stepping; every step with
        single stepping): each sorts the particles and computes the moments and advective forces."""
        return int(self.report[0]["advective_steps"])

    def advance(self, t_stop, max_steps):
        s = self.state
        status = self.integrator.advance(s.particles, s.work, self.prm, self.grid_params, self.ctl, self.report,
                                         float(t_stop), int(max_steps))
        mark_compiled(self.features)
        s.t = float(self.report[0]["t"])
        s.step = int(self.report[0]["step"])
        s.grow_neighbour_lists(int(self.report[0]["capacity"]))
        return status

    # -------------------------------------------------------------- diagnostics

    def pressure(self):
        return tait_pressure_of(self.state.rho, self.state.material, self.state.work.materials, self.prm.p_b)

    def energies(self):
        s = self.state
        return energy_budget(s, self.prm, self.passes, self.grid_params)

    def diagnostics(self):
        """Energies, mass, fluid area, centroid, density extremes, speed, last step (sphnb.diagnostics)."""
        out = self.energies()
        out.update(bulk_diagnostics(self.state.particles, self.state.work.materials))
        out["dt"] = float(self.report[0]["dt"])
        return out

    def free_surface(self):
        s = self.state
        return free_surface_flag(s, self.prm, self.passes, self.grid_params)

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
            self.energy_monitor = EnergyMonitor(self)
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
            with caught_signals(self._interrupt):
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
                    self.loop_seconds += elapsed
                    if status >= 10:
                        raise health_failure(self.state, status, self.report, self.checkpoint_path, self.run_path)
                    self.energy_monitor.check()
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

    def _interrupt(self, name):
        self.interrupted = name
