"""Command-line interface: `sphnb run | resume | check | info | validate | render | movie | plot | export`.

Every expected failure ends with one line on stderr and a non-zero status:
2 for bad input (case file, checkpoint, output directory), 3 for a run that
went unstable, 130 for an interrupt (after writing a checkpoint).
"""
import math
import sys
import time
from pathlib import Path

import click

from . import __version__

EXIT_BAD_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 2, 3, 130


def _exit_with(message, code):
    click.echo(f"sphnb: error: {message}", err=True)
    sys.exit(code)


def _set_threads(threads):
    if threads is None:
        return
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if not 1 <= threads <= limit:
        _exit_with(f"--threads {threads}: allowed 1 to {limit} on this machine", EXIT_BAD_INPUT)
    numba.set_num_threads(threads)


def _format_seconds(s):
    if not math.isfinite(s):
        return "--:--"
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


class ProgressDisplay:
    """A live status line on a terminal; a log line every `log_every` seconds otherwise."""

    def __init__(self, quiet=False, stream=None, log_every=10.0):
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = self.stream.isatty()
        self.log_every = log_every
        self.last = -math.inf

    def __call__(self, pr):
        if self.quiet:
            return
        now = time.monotonic()
        rate = (pr.t - self._t0) / pr.wall_s if pr.wall_s > 0 and hasattr(self, "_t0") else 0.0
        if not hasattr(self, "_t0"):
            self._t0 = pr.t
        eta = (pr.t_end - pr.t) / rate if rate > 0 else math.inf
        text = (f"t = {pr.t:8.4f} / {pr.t_end:g} s  step {pr.step:7d}  dt {pr.dt:.2e} s  "
                f"{pr.steps_per_s:6.0f} steps/s  elapsed {_format_seconds(pr.wall_s)}  ETA {_format_seconds(eta)}")
        if self.tty:
            self.stream.write("\r" + text)
            self.stream.flush()
        elif now - self.last >= self.log_every or pr.t >= pr.t_end:
            self.stream.write(text + "\n")
            self.stream.flush()
            self.last = now

    def finish(self):
        if self.tty and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()


def _execute(sim, end_time, quiet, overwrite=False):
    """Run a prepared simulation, mapping every expected failure to one line."""
    from .limits import ConfigurationError
    from .monitors import SimulationError
    from .options import Outflow
    from .output import CheckpointError, OutputError

    display = ProgressDisplay(quiet=quiet)
    try:
        result = sim.run(t_end=end_time, progress=display, overwrite=overwrite)
    except (OutputError, CheckpointError, ConfigurationError) as err:
        display.finish()
        _exit_with(str(err), EXIT_BAD_INPUT)
    except SimulationError as err:
        display.finish()
        _exit_with(str(err), EXIT_UNSTABLE)
    except OSError as err:  # an unwritable directory, a full disk, ...
        display.finish()
        _exit_with(_os_error_text(err, sim.out_dir), EXIT_BAD_INPUT)
    except KeyboardInterrupt as err:
        display.finish()
        what = str(err) or "SIGINT"
        _exit_with(f"interrupted by {what} at step {sim.state.step}, t = {sim.state.t:.6g} s; checkpoint written: "
              f"continue with `sphnb resume {sim.checkpoint_path}`", EXIT_INTERRUPTED)
    display.finish()
    if not quiet:
        removed = ""
        if sim.case.tank.outflow == Outflow.REMOVE:
            count, mass = sim.removed()
            removed = f"; {count} fluid particles ({mass:.4g} kg{'/m' if sim.case.dimension == 2 else ''}) left the domain and were removed"
        click.echo(f"finished t = {result.t:g} s in {result.step} steps, {result.wall_s:.1f} s wall "
                   f"({result.steps_per_s:.0f} steps/s){removed}; frames: {sim.run_path}; "
                   f"ParaView: {sim.run_path.with_suffix('.xdmf')}; checkpoint: {sim.checkpoint_path}")


def _os_error_text(err, where):
    """One line for a file-system failure: the path, the reason and what survived."""
    path = err.filename or where
    reason = err.strerror or str(err)
    return (f"{path}: {reason}; the frames and checkpoint written before this are intact "
            "(an interrupted write is rolled back)")


def _load(case_path, overrides):
    from .case import CaseError, load_case

    try:
        return load_case(case_path, overrides=overrides)
    except CaseError as err:
        _exit_with(str(err), EXIT_BAD_INPUT)


def _say_if_compiling(sim, quiet):
    """Tell the user when the run starts by compiling its feature set (numba then caches it)."""
    if not quiet and not sim.compiled:
        click.echo("compiling this case's feature set (once: numba caches it on disk) ...")


def _simulation(case, out):
    from .case import CaseError
    from .limits import ConfigurationError
    from .solver import Simulation

    try:
        return Simulation.from_case(case, out_dir=out)
    except (CaseError, ConfigurationError, ValueError) as err:
        _exit_with(str(err), EXIT_BAD_INPUT)
    except ArithmeticError as err:  # an extreme case value that the guards did not foresee
        _exit_with(f"{case.source}: the case's numbers overflow ({err}): check its extreme values", EXIT_BAD_INPUT)
    except MemoryError:
        _exit_with(f"{case.source}: not enough memory for this case's particles and grid: make the tank smaller or "
              "the spacing larger", EXIT_BAD_INPUT)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sphnb")
def main():
    """sphnb: weakly compressible SPH for free-surface flows (Numba).

    Describe a scene in a TOML case file, run it, resume it from its
    checkpoint, and open the HDF5/XDMF output in ParaView or h5py.
    """


@main.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Output directory (default: output.directory, or runs/<name>).")
@click.option("--end-time", type=float, help="Stop at this simulated time (s) instead of time.end.")
@click.option("--threads", type=int, help="Number of numba threads.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a case value, e.g. --set physics.alpha=0.01 (repeatable).")
@click.option("--overwrite", is_flag=True, help="Replace an existing run in the output directory.")
@click.option("--quiet", "-q", is_flag=True, help="No progress display.")
def run(case_file, out, end_time, threads, overrides, overwrite, quiet):
    """Run the case described by CASE_FILE."""
    _set_threads(threads)
    case = _load(case_file, overrides)
    if end_time is not None and not end_time > 0:
        _exit_with(f"--end-time {end_time}: must be positive", EXIT_BAD_INPUT)
    sim = _simulation(case, out)
    _say_if_compiling(sim, quiet)
    if not quiet:
        click.echo(f"{case.name}: {sim.scene.n_fluid} fluid + {sim.scene.n_wall} wall particles, h = {case.h:.6g} m, "
                   f"c0 = {case.physics.c0:.4g} m/s, ~{sim.expected_steps(end_time)} steps to "
                   f"t = {end_time or case.time.end:g} s; output in {sim.out_dir}")
    _execute(sim, end_time, quiet, overwrite=overwrite)


@main.command()
@click.argument("checkpoint", type=click.Path(dir_okay=False))
@click.option("--end-time", type=float, help="Continue to this simulated time (s) instead of the case's end.")
@click.option("--threads", type=int, help="Number of numba threads (use the original count for bit-identical results).")
@click.option("--quiet", "-q", is_flag=True, help="No progress display.")
def resume(checkpoint, end_time, threads, quiet):
    """Continue a run from its CHECKPOINT file."""
    from .case import CaseError
    from .output import CheckpointError, OutputError
    from .monitors import SimulationError
    from .solver import Simulation

    _set_threads(threads)
    try:
        sim = Simulation.from_checkpoint(checkpoint)
    except (CheckpointError, CaseError, OutputError, SimulationError) as err:
        _exit_with(str(err), EXIT_BAD_INPUT)
    t_end = end_time if end_time is not None else sim.case.time.end
    if t_end <= sim.state.t:
        _exit_with(f"{checkpoint}: the run is already at t = {sim.state.t:g} s (end {t_end:g} s): "
              f"pass a later --end-time to go further", EXIT_BAD_INPUT)
    _say_if_compiling(sim, quiet)
    if not quiet:
        click.echo(f"{sim.case.name}: resuming at t = {sim.state.t:g} s, step {sim.state.step}, to t = {t_end:g} s")
    _execute(sim, t_end, quiet)


@main.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a case value (repeatable).")
def check(case_file, overrides):
    """Validate CASE_FILE (or a sweep file) and print what a run (or each run of the sweep) would do."""
    from .limits import memory_estimate

    if _is_sweep_file(case_file):
        _check_sweep(case_file)
        return
    case = _load(case_file, overrides)
    sim = _simulation(case, None)
    sc = sim.scene
    need = memory_estimate(case)
    measure = "area" if case.dimension == 2 else "volume"
    unit = f"m^{case.dimension}"
    limits = ", ".join(f"{k} {v:.3g} s" for k, v in sim.limits.items() if math.isfinite(v))
    dt = case.time.dt or sim.stable_dt()
    lines = [
        f"case          {case.name}: {case.description}" if case.description else f"case          {case.name}",
        f"particles     {sc.n_fluid} fluid, {sc.n_wall} wall ({case.tank.wall}, {sc.wall_layers} layer(s)), {sc.n} total",
        f"fluid {measure:<7} {sc.n_fluid * case.particle_area:.6g} {unit} from the lattice",
        f"dimension     {case.dimension}-D, tank " + " x ".join(f"{n:g}" for n in case.tank.lengths) + " m"
        + (", periodic in " + ", ".join(a for a, p in zip("xyz", case.tank.periodic) if p) if any(case.tank.periodic) else ""),
        f"memory        about {need['bytes'] / 2**20:.0f} MiB at the peak ({need['per_particle']:.0f} bytes per particle, "
        f"{need['cells']:.3g} grid cells)",
        f"lattice       {case.lattice.kind}, spacing {case.lattice.spacing:g} m, nearest neighbour {case.nearest_spacing:.6g} m",
        f"smoothing     h = {case.h:.9g} m (h/dx = {case.h / case.nearest_spacing:.3f}), support {2 * case.h:.6g} m",
        f"sound speed   c0 = {case.physics.c0:.6g} m/s ({'10 x reference speed ' + format(case.reference_speed, '.4g') + ' m/s' if case.physics.c0_auto else 'given'})",
        f"scheme        {case.physics.scheme}, alpha {case.physics.alpha:g}, xsph {case.physics.xsph:g}, Shepard every {case.physics.shepard_interval} steps",
        _surface_tension_line(case, sim),
        *_capillarity_line(case),
        _corrections_line(case),
        f"time step     {'fixed' if case.time.dt else 'adaptive, initially'} {dt:.4g} s; limits: {limits}",
        f"steps         about {sim.expected_steps()} to t = {case.time.end:g} s",
        f"output        {sim.out_dir}: {len(case.output.times)} listed frame times" + (f", every {case.output.interval:g} s" if case.output.interval else ""),
    ]
    if case.probes or case.gauges:
        sampled = [f"probe {p.name} at (" + ", ".join(f"{c:g}" for c in p.point) + ") m" for p in case.probes]
        sampled += [f"gauge {g.name} at " + (f"x = {g.x:g} m" if g.y is None else f"(x, y) = ({g.x:g}, {g.y:g}) m")
                    for g in case.gauges]
        lines.append(f"sampled       {'; '.join(sampled)}")
    click.echo("\n".join(lines))


def _is_sweep_file(path):
    """A TOML file with a [sweep] table (read loosely: a broken file is the case loader's to report)."""
    import tomllib

    try:
        return "sweep" in tomllib.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False


def _load_sweep(path):
    from .sweep import SweepError, load_sweep

    try:
        return load_sweep(path)
    except SweepError as err:
        _exit_with(str(err), EXIT_BAD_INPUT)


def _check_sweep(path):
    """List a sweep's runs with their size and an estimate of their cost."""
    from .sweep import estimate
    from .sweep_runner import local_workers, read_result

    sweep = _load_sweep(path)
    rows = estimate(sweep)
    click.echo(f"sweep         {sweep.name}: {len(rows)} runs of {sweep.case_path} ({sweep.combine} of "
               f"{len(sweep.axes)} axes, {sweep.repeats} repeat(s)), {sweep.threads} thread(s) each, into {sweep.directory}")
    total = 0.0
    for v, n, steps, seconds in rows:
        done = read_result(v.directory, v.digest) is not None
        total += 0.0 if done else seconds
        click.echo(f"  {v.directory.name}  {v.label}: {n} particles, about {steps} steps, "
                   f"about {_format_seconds(seconds)}{' (done)' if done else ''}")
    workers = local_workers(sweep.threads)
    click.echo(f"cost          about {_format_seconds(total)} of runs left; about {_format_seconds(total / workers)} "
               f"on {workers} local worker(s)")


@main.command()
@click.argument("sweep_file", type=click.Path(dir_okay=False))
@click.option("--scheduler", metavar="ADDRESS", help="A running Dask scheduler (tcp://host:8786) instead of a local cluster.")
@click.option("--workers", type=click.IntRange(1), help="Workers of the local cluster (default: cores / sweep.threads).")
def sweep(sweep_file, scheduler, workers):
    """Run every variant of SWEEP_FILE on a Dask cluster; finished runs are kept and skipped, interrupted
    ones resume from their checkpoints. Writes results.csv, results.json and plots/ into its directory."""
    from .sweep_runner import run_sweep

    plan = _load_sweep(sweep_file)
    try:
        rows = run_sweep(plan, scheduler=scheduler, workers=workers, echo=click.echo)
    except KeyboardInterrupt:
        _exit_with("sweep interrupted: finished runs are kept in " + str(plan.directory), EXIT_INTERRUPTED)
    except OSError as err:
        _exit_with(_os_error_text(err, plan.directory) if err.filename else str(err), EXIT_BAD_INPUT)
    failed = [r for r in rows if r["status"] != "ok"]
    click.echo(f"wrote {plan.directory / 'results.csv'}, {plan.directory / 'results.json'} and {plan.directory / 'plots'}"
               + (f"; {len(failed)} run(s) failed, first: {failed[0]['label']}: {failed[0]['message']}" if failed else ""))
    if failed:
        sys.exit(EXIT_UNSTABLE)


def _surface_tension_line(case, sim):
    from .features import case_tension

    return f"surface tens. {case_tension(case).describe(case, sim.st_strength)}"


def _capillarity_line(case):
    """We, Bo, Oh (and Fr) of the body where surface tension matters most, if it is on."""
    from .case import capillary_scales

    sc = capillary_scales(case)
    if sc is None:
        return []
    oh = f"Oh {sc.ohnesorge:.3g}" if case.physics.viscosity else "Oh 0 (no viscosity set)"
    fr = f", Fr {sc.froude:.3g}" if math.isfinite(sc.froude) and sc.speed > 0.0 else ""
    return [f"capillarity   {sc.body}: L = {sc.length:g} m, U = {sc.speed:.4g} m/s -> We {sc.weber:.3g}, "
            f"Bo {sc.bond:.3g}, {oh}{fr}; surface tension {sc.regime}"]


def _corrections_line(case):
    """The options that act on particle order and walls, as the run will use them."""
    from .options import Stepping

    ph = case.physics

    def strength(value):
        return f"{value:g}" if value else "off"
    return (f"corrections   kernel correction {'on' if ph.kernel_correction else 'off'}, declumping "
            f"{strength(ph.declumping)}, shifting {strength(ph.shifting)}, density diffusion "
            f"{strength(ph.density_diffusion)}; {'free-slip' if case.tank.free_slip else 'no-slip'} walls; "
            f"{case.time.integrator} at CFL {case.time.cfl:g}"
            + (f", dual-criteria stepping (advective CFL {case.time.advective_cfl:g})"
               if case.time.stepping == Stepping.DUAL else ""))


@main.command()
@click.argument("file", type=click.Path(dir_okay=False))
def info(file):
    """Summarise a run file (.h5) or a checkpoint."""
    from .output import CheckpointError, OutputError, list_frames, load_checkpoint, open_readonly, read_run_attrs

    path = Path(file)
    if not path.exists():
        _exit_with(f"{file}: no such file", EXIT_BAD_INPUT)
    try:
        with open_readonly(path) as f:  # waits out a frame that a running run is writing
            fmt = f.attrs.get("format", "")
    except OSError as err:
        _exit_with(f"{file}: not a readable HDF5 file ({str(err).splitlines()[0]})", EXIT_BAD_INPUT)
    try:
        if fmt == "sphnb-run":
            attrs = read_run_attrs(path)
            frames = list_frames(path)
            click.echo(f"run file      {path} (format {attrs.get('format_version')})")
            click.echo(f"particles     {attrs.get('n_particles')} ({attrs.get('n_fluid')} fluid), dimension {attrs.get('dimension')}")
            click.echo(f"written by    sphnb {attrs.get('sphnb_version')}, numba {attrs.get('numba_version')}, "
                       f"numpy {attrs.get('numpy_version')}, {attrs.get('threads')} thread(s)")
            if frames:
                click.echo(f"frames        {len(frames)}: t = {frames[0][1]:g} ... {frames[-1][1]:g} s (steps {frames[0][2]} ... {frames[-1][2]})")
            else:
                click.echo("frames        none")
        elif fmt == "sphnb-checkpoint":
            arrays, attrs = load_checkpoint(path)
            n = len(arrays["kind"])
            click.echo(f"checkpoint    {path} (verified checksum)")
            click.echo(f"state         t = {attrs['t']:.6g} s, step {attrs['step']}, {n} particles")
            click.echo(f"run file      {path.parent / attrs.get('run_file', '?')}")
            click.echo(f"written by    sphnb {attrs.get('sphnb_version')}, {attrs.get('threads')} thread(s)")
        else:
            _exit_with(f"{file}: not an sphnb run file or checkpoint", EXIT_BAD_INPUT)
    except (OutputError, CheckpointError) as err:
        _exit_with(str(err), EXIT_BAD_INPUT)


@main.command()
@click.argument("cases", nargs=-1)
@click.option("--out", type=click.Path(file_okay=False), default="runs/validation", show_default=True,
              help="Where the runs, validation.json, validation.md and the plots go.")
@click.option("--quick", is_flag=True, help="Coarsest resolution only (minutes, not tens of minutes).")
@click.option("--threads", type=int, help="Number of numba threads (per run).")
@click.option("--workers", type=click.IntRange(min=0), default=0, show_default=True,
              help="Run on an embedded Dask cluster of this many worker processes (0: one run after another here).")
@click.option("--scheduler", metavar="ADDRESS", help="Run on the Dask cluster whose scheduler is at ADDRESS.")
@click.option("--scheme", "schemes", multiple=True, metavar="NAME",
              help="Only this scheme or variant of each case (repeatable; default: all of them).")
def validate(cases, out, quick, threads, workers, scheduler, schemes):
    """Run validation CASES (default: all) at several resolutions and schemes.

    Writes error-against-wall-time tables (Markdown, JSON) and log-log plots. The runs go through
    the sweep runner: with --workers or --scheduler, several at once (their wall times then share
    the machine).
    Cases: hydrostatic, dam_break, taylor_green, laplace, flat_slab, oscillating_droplet, sessile_drop,
    elliptical_drop, splash; in 3-D: hydrostatic_3d, dam_break_slab_3d, dam_break_column_3d, laplace_3d,
    oscillating_droplet_3d.
    """
    from .validation import CASES
    from .validation_runs import validate as run_validation

    _set_threads(threads)
    names = list(cases) or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        _exit_with(f"unknown validation case {unknown[0]!r}: choose from {', '.join(CASES)}", EXIT_BAD_INPUT)
    known = [s for n in names for s in CASES[n].schemes]
    strange = [s for s in schemes if s not in known]
    if strange:
        _exit_with(f"--scheme {strange[0]!r}: not a scheme of {', '.join(names)} (they have: "
                   f"{', '.join(dict.fromkeys(known))})", EXIT_BAD_INPUT)
    from .case import CaseError

    try:
        run_validation(names, out, level="quick" if quick else "full", log=click.echo, workers=workers,
                       scheduler=scheduler, threads=threads, schemes=set(schemes))
    except KeyboardInterrupt:
        _exit_with(f"validation interrupted: the finished runs are in {Path(out) / 'runs'}", EXIT_INTERRUPTED)
    except CaseError as err:
        _exit_with(str(err), EXIT_BAD_INPUT)
    except OSError as err:  # a shipped case missing from a broken install, an unwritable --out, ...
        _exit_with(_os_error_text(err, out) if err.filename else str(err), EXIT_BAD_INPUT)
    click.echo(f"wrote {Path(out) / 'validation.md'}, {Path(out) / 'validation.json'} and one PNG per case")


def _pictures(action):
    """Run a picture command, mapping a bad or missing run file to one line."""
    from .case import CaseError
    from .output import OutputError

    try:
        return action()
    except (OutputError, CaseError, ValueError) as err:
        _exit_with(str(err), EXIT_BAD_INPUT)
    except OSError as err:
        _exit_with(_os_error_text(err, "output"), EXIT_BAD_INPUT)


def _run_file(value):
    path = Path(value)
    if not path.is_file():
        _exit_with(f"{path}: no such run file", EXIT_BAD_INPUT)
    return path


def _view_options(command):
    """--slice, --thickness and --project: the plane in which a 3-D run is drawn (sphnb.plots.make_view
    checks them against the run, so a bad value gives one line, not click's usage text)."""
    options = [
        click.option("--slice", "slice_at", metavar="AXIS=VALUE",
                     help="3-D runs: draw the particles within THICKNESS/2 of the plane AXIS = VALUE (m, inside "
                          "the tank), e.g. --slice y=1.0, on the other two axes: x and z for y, y and z for x, "
                          "x and y (seen from above) for z. Default for a 3-D run without --project: "
                          "--slice y=DEPTH/2, through the middle of the tank."),
        click.option("--thickness", metavar="T",
                     help="Thickness (m) of the --slice slab; default one lattice spacing (the nearest-neighbour "
                          "distance)."),
        click.option("--project", metavar="AXIS",
                     help="3-D runs: draw every particle projected along AXIS (x, y or z) onto the other two, "
                          "the particle nearest the viewer on top (seen from -y, from +x, or from above)."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


@main.command()
@click.argument("run_file")
@click.option("--times", help="Comma-separated times (s); the nearest frames are shown. Default: the case's "
                              "output times (the paper's twelve for the splash), else up to 12 frames.")
@click.option("--field", type=click.Choice(["speed", "p", "rho", "kind", "surface"]), default="speed",
              show_default=True, help="Colour of the particles.")
@click.option("--columns", type=click.IntRange(1, 12), default=3, show_default=True)
@click.option("--dpi", type=click.IntRange(30, 600), default=150, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), help="PNG file (default: RUN_<field>.png).")
@_view_options
def render(run_file, times, field, columns, dpi, out, slice_at, thickness, project):
    """A grid of frames of RUN_FILE, particles coloured by a field.

    A 3-D run is drawn in one plane: a slab (--slice, default y = depth/2) or a projection (--project).
    """
    from .plots import render as draw

    path = _run_file(run_file)
    try:
        wanted = [float(t) for t in times.split(",")] if times else None
    except ValueError:
        _exit_with(f"--times {times!r}: give comma-separated numbers, e.g. --times 0.3,0.6,1.2", EXIT_BAD_INPUT)
    t0 = time.perf_counter()
    png = _pictures(lambda: draw(path, wanted, field, out, columns, dpi=dpi, slice_at=slice_at,
                                 thickness=thickness, project=project))
    click.echo(f"wrote {png} ({time.perf_counter() - t0:.1f} s)")


@main.command()
@click.argument("run_file")
@click.option("--field", type=click.Choice(["speed", "p", "rho", "surface"]), default="speed", show_default=True)
@click.option("--fps", type=click.IntRange(1, 120), default=20, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), help="run.gif (Pillow) or run.mp4 (needs ffmpeg).")
@click.option("-q", "--quiet", is_flag=True, help="No progress display.")
@_view_options
def movie(run_file, field, fps, out, quiet, slice_at, thickness, project):
    """An animation of every frame of RUN_FILE.

    A 3-D run is drawn in one plane: a slab (--slice, default y = depth/2) or a projection (--project).
    """
    from .plots import movie as animate

    path = _run_file(run_file)

    def progress(k, n):
        if not quiet:
            click.echo(f"\rframe {k}/{n}", nl=k == n, err=True)

    t0 = time.perf_counter()
    result = _pictures(lambda: animate(path, field, fps, out, progress, slice_at=slice_at, thickness=thickness,
                                       project=project))
    click.echo(f"wrote {result} ({time.perf_counter() - t0:.1f} s)")


@main.command()
@click.argument("run_file")
@click.option("--out", type=click.Path(dir_okay=False), help="PNG file (default: RUN_diagnostics.png).")
def plot(run_file, out):
    """Time series of RUN_FILE: energies, fluid area, density, time step, probes."""
    from .plots import plot as draw

    path = _run_file(run_file)
    t0 = time.perf_counter()
    png = _pictures(lambda: draw(path, out))
    click.echo(f"wrote {png} ({time.perf_counter() - t0:.1f} s)")


@main.command()
@click.argument("run_file")
@click.option("--probes", "probes_csv", type=click.Path(dir_okay=False), required=True,
              help="CSV file for the probe and gauge values, one row per frame.")
def export(run_file, probes_csv):
    """Export the probe and gauge records of RUN_FILE."""
    from .plots import export_probes

    path = _run_file(run_file)
    csv_path = _pictures(lambda: export_probes(path, probes_csv))
    click.echo(f"wrote {csv_path}")


if __name__ == "__main__":
    main()
