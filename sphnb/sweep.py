"""Sweeps: one case file run under a set of overrides, each run in its own directory, on Dask.

A sweep file (TOML) names a base case, the axes of `--set` overrides to combine (their
product, or zipped), repeats, and the metrics to collect:

    [sweep]
    name = "splash_resolution"
    case = "splash.toml"            # relative to the sweep file, or a shipped case ("splash")
    combine = "product"             # or "zip": the axes' values taken together, one run each
    set = ["time.end=1.0"]          # overrides of every run
    repeats = 1                     # runs of each variant (timing spread)
    threads = 1                     # numba threads per run
    metrics = ["steps", "wall_time", "drift:mass", "max:crater_depth"]
    directory = "runs/splash_resolution"   # default runs/<name>, relative to the working directory
    checkpoint_minutes = 2.0        # each run checkpoints this often, to resume from

    [[axis]]
    key = "lattice.spacing"
    values = [0.04, 0.028, 0.02]

    [[axis]]                        # several keys that move together: one list of values per run
    keys = ["physics.scheme", "physics.alpha"]
    values = [["riemann-reconstructed", 0.02], ["classic", 0.1]]

Metrics (`METRIC_HELP`): the run's own numbers (steps, advective_steps, wall_time, loop_time,
particles, fluid_particles, t_end), a frame attribute's final, largest, smallest value or largest relative
drift from the first frame (`final:total_energy`, `max:kinetic_energy`, `drift:mass`), the
crater below the fluid's first surface level under a gauge (`max:crater_depth` from the
`impact` gauge, or `max:crater_depth.NAME`), and a validation case's metrics
(`validation:NAME.METRIC`, sphnb.validation).

Each variant is keyed by the digest of its resolved case and sphnb's version: a finished
run (its `result.json` with that key) is not run again, an interrupted one resumes from its
checkpoint. sphnb.sweep_runner runs the variants on a dask.distributed cluster.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from pathlib import Path

from . import __version__
from .case import CaseError, load_case

COMBINE = ("product", "zip")
RUN_METRICS = {
    "steps": "steps taken",
    "advective_steps": "advective steps (each step with single stepping)",
    "wall_time": "wall time of the run (s)",
    "loop_time": "wall time inside the compiled time loop (s)",
    "particles": "particles in the run",
    "fluid_particles": "fluid particles at the start",
    "t_end": "simulated time reached (s)",
}
REDUCTIONS = ("final", "max", "min", "drift")
METRIC_HELP = ("a run metric (" + ", ".join(RUN_METRICS) + "), REDUCTION:ATTRIBUTE with REDUCTION one of "
               + ", ".join(REDUCTIONS) + " over the frames' attributes (crater_depth[.GAUGE] for the crater "
               "under a gauge), or validation:CASE.METRIC")
SWEEP_KEYS = {"name", "case", "set", "combine", "repeats", "threads", "metrics", "directory", "checkpoint_minutes"}
AXIS_KEYS = {"key", "keys", "values"}
#: a fluid particle-step costs about this on one thread (the running splash, docs/performance.md)
PARTICLE_STEPS_PER_THREAD_SECOND = 0.95e6


class SweepError(Exception):
    """A malformed or impossible sweep file; the message is one line naming the file and the key."""

    def __init__(self, message):
        super().__init__(" ".join(str(message).split()))


@dataclasses.dataclass(frozen=True)
class Axis:
    keys: tuple  # the case keys it sets
    values: tuple  # one tuple of values (one per key) per point of the axis


@dataclasses.dataclass(frozen=True)
class Sweep:
    name: str
    source: str  # the sweep file
    case_path: Path
    base: tuple  # the overrides of every run
    combine: str
    axes: tuple
    repeats: int
    threads: int
    metrics: tuple
    directory: Path
    checkpoint_minutes: float


@dataclasses.dataclass(frozen=True)
class Variant:
    """One run of a sweep: its overrides, its resolved case, the key that says it is done."""

    index: int
    repeat: int
    settings: tuple  # (key, value) pairs of the axes
    overrides: tuple  # the --set strings
    digest: str
    directory: Path

    @property
    def label(self):
        text = settings_text(self.settings) or "base case"
        return text + (f" (repeat {self.repeat + 1})" if self.repeat else "")


def settings_text(settings):
    """key=value, ... of an axis point (strings quoted)."""
    return ", ".join(f"{k}={json.dumps(v) if isinstance(v, str) else repr(v)}" for k, v in settings)


def _override(key, value):
    """The --set text of one value (TOML syntax)."""
    if isinstance(value, bool):
        return f"{key}={'true' if value else 'false'}"
    if isinstance(value, str):
        return f"{key}={json.dumps(value)}"
    if isinstance(value, list):
        return f"{key}=[" + ", ".join(_override('x', v)[2:] for v in value) + "]"
    return f"{key}={value!r}"


def _fail(source, where, detail):
    raise SweepError(f"{source}: {where}: {detail}")


def _read_axis(source, k, table):
    where = f"axis[{k}]"
    if not isinstance(table, dict):
        _fail(source, where, "each [[axis]] must be a table with key (or keys) and values")
    unknown = sorted(set(table) - AXIS_KEYS)
    if unknown:
        _fail(source, f"{where}.{unknown[0]}", f"unknown key (allowed: {', '.join(sorted(AXIS_KEYS))})")
    if ("key" in table) == ("keys" in table):
        _fail(source, where, "give either key = \"section.name\" or keys = [...], not both or neither")
    keys = [table["key"]] if "key" in table else table["keys"]
    if not isinstance(keys, list) or not keys or not all(isinstance(x, str) and "." in x for x in keys):
        _fail(source, f"{where}.key", "a case key is written section.name (e.g. lattice.spacing)")
    values = table.get("values")
    if not isinstance(values, list) or not values:
        _fail(source, f"{where}.values", "a non-empty list of values")
    if "keys" in table:
        bad = [v for v in values if not (isinstance(v, list) and len(v) == len(keys))]
        if bad:
            _fail(source, f"{where}.values", f"each value must be a list of {len(keys)} (one per key), got {bad[0]!r}")
        points = tuple(tuple(v) for v in values)
    else:
        points = tuple((v,) for v in values)
    return Axis(tuple(keys), points)


def _read_metrics(source, metrics):
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        _fail(source, "sweep.metrics", "a list of metric names")
    for m in metrics:
        if m in RUN_METRICS:
            continue
        head, sep, rest = m.partition(":")
        if sep and head in REDUCTIONS and rest:
            continue
        if sep and head == "validation" and "." in rest:
            from .validation import CASES

            case = rest.split(".", 1)[0]
            if case not in CASES:
                _fail(source, "sweep.metrics", f"{m!r}: no validation case {case!r} (known: {', '.join(CASES)})")
            continue
        _fail(source, "sweep.metrics", f"{m!r} is not a metric: use {METRIC_HELP}")
    return tuple(metrics)


def _case_path(source, text):
    if not isinstance(text, str) or not text:
        _fail(source, "sweep.case", "the base case file (a path relative to the sweep file, or a shipped case name)")
    from .validation import shipped_case

    path = Path(source).parent / text
    if path.is_file():
        return path
    try:
        return Path(shipped_case(text if text.endswith(".toml") else f"{text}.toml"))
    except FileNotFoundError:
        _fail(source, "sweep.case", f"{text!r}: no such case file (looked at {path}) and no shipped case of that name")


def load_sweep(path):
    """Read and check a sweep file: its keys, its axes, and that every variant's case resolves."""
    source = str(path)
    try:
        doc = tomllib.loads(Path(path).read_text())
    except OSError as err:
        raise SweepError(f"{source}: cannot read the sweep file ({err.strerror or err})") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{source}: not valid TOML ({err})") from None
    unknown = sorted(set(doc) - {"sweep", "axis"})
    if unknown:
        _fail(source, unknown[0], "unknown section (allowed: [sweep] and [[axis]])")
    table = doc.get("sweep")
    if not isinstance(table, dict):
        _fail(source, "sweep", "the [sweep] table is missing")
    extra = sorted(set(table) - SWEEP_KEYS)
    if extra:
        _fail(source, f"sweep.{extra[0]}", f"unknown key (allowed: {', '.join(sorted(SWEEP_KEYS))})")
    name = table.get("name", Path(path).stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        _fail(source, "sweep.name", "a name without path separators")
    combine = table.get("combine", "product")
    if combine not in COMBINE:
        _fail(source, "sweep.combine", f"{combine!r}: allowed {' or '.join(map(repr, COMBINE))}")
    numbers = {}
    for key, default, kind, lo in (("repeats", 1, int, 1), ("threads", 1, int, 1), ("checkpoint_minutes", 2.0, float, 0.0)):
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
            _fail(source, f"sweep.{key}", f"{value!r} is not {'an integer' if kind is int else 'a number'}")
        if value < lo or (kind is float and not math.isfinite(value)):
            _fail(source, f"sweep.{key}", f"{value!r} must be at least {lo}")
        numbers[key] = kind(value)
    axes_doc = doc.get("axis", [])
    if not isinstance(axes_doc, list):
        _fail(source, "axis", "write each axis as [[axis]]")
    axes = tuple(_read_axis(source, k, t) for k, t in enumerate(axes_doc))
    keys = [key for axis in axes for key in axis.keys]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        _fail(source, "axis", f"{twice[0]} is set by two axes")
    if combine == "zip" and len({len(a.values) for a in axes}) > 1:
        _fail(source, "axis", "zipped axes must have as many values each (" + ", ".join(str(len(a.values)) for a in axes) + ")")
    base = table.get("set", [])
    if not isinstance(base, list) or not all(isinstance(x, str) and "=" in x for x in base):
        _fail(source, "sweep.set", 'a list of "section.key=value" overrides')
    directory = Path(table.get("directory", f"runs/{name}"))
    sweep = Sweep(name=name, source=source, case_path=_case_path(source, table.get("case")), base=tuple(base),
                  combine=combine,
                  axes=axes, repeats=numbers["repeats"], threads=numbers["threads"],
                  metrics=_read_metrics(source, table.get("metrics", ["steps", "wall_time"])),
                  directory=directory, checkpoint_minutes=numbers["checkpoint_minutes"])
    variants(sweep)  # every variant's case must resolve
    return sweep


def points(sweep):
    """The axes' settings of each variant: tuples of (key, value) pairs."""
    per_axis = [[tuple(zip(a.keys, v)) for v in a.values] for a in sweep.axes]
    if not per_axis:
        return [()]
    combos = itertools.product(*per_axis) if sweep.combine == "product" else zip(*per_axis)
    return [tuple(pair for part in combo for pair in part) for combo in combos]


def case_digest(case):
    """The key of a resolved case: its TOML without where it writes, and sphnb's version."""
    doc = case.to_dict()
    doc["output"].pop("directory", None)
    text = json.dumps(doc, sort_keys=True, default=str) + __version__
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def variant_case(sweep, variant):
    return load_case(sweep.case_path, overrides=list(variant.overrides))


def variants(sweep):
    """Every run of the sweep, in order; SweepError names the first whose case does not resolve."""
    out = []
    for index, settings in enumerate(points(sweep)):
        overrides = sweep.base + tuple(_override(k, v) for k, v in settings) + (
            f"output.checkpoint_minutes={sweep.checkpoint_minutes!r}",)
        try:
            case = load_case(sweep.case_path, overrides=list(overrides))
        except CaseError as err:
            raise SweepError(f"{sweep.source}: run {index} ({settings_text(settings)}): {err}") from None
        digest = case_digest(case)
        for repeat in range(sweep.repeats):
            name = f"{index:03d}" + (f"-r{repeat}" if sweep.repeats > 1 else "")
            out.append(Variant(index=index, repeat=repeat, settings=settings, overrides=overrides, digest=digest,
                               directory=sweep.directory / name))
    return out


def estimate(sweep):
    """(variant, particles, expected steps, estimated seconds at the sweep's threads) per run."""
    from .solver import Simulation

    rows = []
    for v in variants(sweep):
        sim = Simulation.from_case(variant_case(sweep, v), out_dir=None)
        steps = sim.expected_steps()
        seconds = sim.scene.n_fluid * steps / (PARTICLE_STEPS_PER_THREAD_SECOND * sweep.threads)
        rows.append((v, sim.scene.n, steps, seconds))
    return rows
