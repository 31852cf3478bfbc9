"""Case files: parse, validate and resolve a TOML description of a 2-D or 3-D SPH scene.

A case file describes the tank, the particle lattice, the fluid bodies
(rectangular or cuboid ``[[fluid]]`` blocks, circular or spherical ``[[droplet]]``
bodies), the
physical model, the time integration and the output.  :func:`load_case` and
:func:`parse_case` turn such a file into an immutable, fully resolved
:class:`Case` (every default filled, ``h`` absolute, ``c0`` a number).

Every key is read through the schema of :mod:`sphnb.schema`, which holds each
key's type, default, range or choices; this module adds the checks that involve
several keys, and refuses cases whose derived quantities (particle area and
mass, counts, reference speed, Tait stiffness, initial densities) floating
point cannot hold.

Every problem with the input raises :class:`CaseError` whose message is a
single line ``"<source>: <detail>"`` naming the key path and what is allowed,
so that a command-line tool can print it as it is.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, NoReturn, Sequence

import numpy as np

from .options import Calibration, Choice, Integrator, LatticeKind, Outflow, Scheme, Stepping, SurfaceTensionModel, VelocityField, WallModel
from .physics.eos import hydrostatic_density, tait_stiffness
from .physics.kernel import SUPPORT
from .schema import ALWAYS_WRITTEN_FIELDS, ARRAY_SECTIONS, OUTPUT_FIELDS, REQUIRED, SECTIONS, Derived, Key
from .schema import in_dimension
from .schema import key as schema_key

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

__all__ = [
    "CaseError",
    "Tank",
    "Lattice",
    "FluidBlock",
    "Droplet",
    "Physics",
    "Time",
    "Output",
    "Case",
    "load_case",
    "parse_case",
    "case_from_dict",
    "apply_override",
    "reference_speed",
    "WALL_KINDS",
    "LATTICE_KINDS",
    "SCHEME_LABELS",
    "SURFACE_TENSION_CALIBRATIONS",
    "OUTPUT_FIELDS",
]

# --------------------------------------------------------------------------
# Choices and limits
# --------------------------------------------------------------------------

WALL_KINDS = schema_key("tank", "wall").labels
VELOCITY_FIELDS = schema_key("fluid", "velocity_field").labels
SURFACE_TENSION_MODELS = schema_key("physics", "surface_tension_model").labels
LATTICE_KINDS = schema_key("lattice", "kind").labels
SCHEME_LABELS = schema_key("physics", "scheme").labels
SURFACE_TENSION_CALIBRATIONS = schema_key("physics", "surface_tension_calibration").labels

C0_PER_REFERENCE_SPEED = 10.0
# the domain reaches this many tank heights above the floor (Tank.reach)
TOP_REACH = 2.0
GEOMETRY_TOLERANCE = 1e-12
FULL_WIDTH_TOLERANCE = 1e-9

#: Allowed keys of every section (sphnb.schema), in the order the reference lists them.
SCHEMA: dict[str, tuple[str, ...]] = {name: tuple(k.name for k in keys) for name, keys in SECTIONS.items()}
#: Keys of which at most one may be given; an override of one drops the other.
_EXCLUSIVE_KEYS = {("smoothing", "h"): "ratio", ("smoothing", "ratio"): "h"}

_NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
_TOML_LOCATION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_END = re.compile(r"\s*\(at end of document\)\s*$")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
#: TOML integers are 64-bit; tomllib reads longer ones, which compiled code cannot take
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


# --------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------


class CaseError(Exception):
    """Invalid or unreadable case file; the message is always a single line."""

    def __init__(self, message: str) -> None:
        one_line = str(message).replace("\r\n", " ").replace("\n", " ").replace("\r", " ")
        super().__init__(one_line)


def _refuse(source: str, detail: str) -> NoReturn:
    raise CaseError(f"{source}: {detail}")


def _hint(word: str, candidates: Iterable[str], template: str = "'{}'") -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest candidate, or ``""``."""
    matches = difflib.get_close_matches(word, list(candidates), n=1)
    return f" (did you mean {template.format(matches[0])}?)" if matches else ""


def _choices(options: Sequence[Any]) -> str:
    quoted = [repr(o) for o in options]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _describe(value: Any) -> str:
    """Describe a TOML value by type and content, e.g. ``string 'x'``."""
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int):
        return f"integer {_short(str(value))}"
    if isinstance(value, float):
        return f"float {value!r}"
    if isinstance(value, str):
        return f"string {_short(repr(value))}"
    if isinstance(value, list):
        return f"array {_short(repr(value))}"
    if isinstance(value, dict):
        return "a table"
    return f"{type(value).__name__} {_short(str(value))}"


def _g(x: float) -> str:
    """Format a derived quantity compactly for messages."""
    return f"{x:.6g}"


def _usable(x: float) -> bool:
    """Whether a positive derived quantity can be computed with: finite and not below the
    smallest normal float (a subnormal has lost its precision, and its square is 0)."""
    return sys.float_info.min <= x < math.inf  # False for NaN too


# --------------------------------------------------------------------------
# Reading one table through the schema
# --------------------------------------------------------------------------


class _Table:
    """One TOML table, read key by key as its section's schema says, for error messages by key path."""

    def __init__(self, source: str, path: str, data: dict, label: str | None = None, dim: int = 2):
        self.source = source
        self.path = path
        self.data = data
        self.dim = dim  # the case's dimension: the length of every vector, flags and matrix
        self.keys = {k.name: k for k in SECTIONS[path.split("[")[0]]}
        where = label or f"[{path}]"
        for name in data:
            if name not in self.keys:
                _refuse(source, f"unknown key {name!r} in {where}{_hint(name, self.keys)}")

    def key(self, name: str) -> str:
        return f"{self.path}.{name}"

    def fail(self, detail: str) -> NoReturn:
        _refuse(self.source, detail)

    def has(self, name: str) -> bool:
        return name in self.data

    def spec(self, name: str) -> Key:
        return self.keys[name]

    def build(self, cls, **given):
        """An instance of the dataclass ``cls``: the fields in ``given`` as given, every other
        field read from the key of its name."""
        values = {f.name: given[f.name] if f.name in given else self.read(f.name)
                  for f in dataclasses.fields(cls) if f.init}
        return cls(**values)

    def read(self, name: str) -> Any:
        """The checked value of ``name``, or its schema default where it is absent (None
        for a derived default, which the caller computes)."""
        spec = self.keys[name]
        if name not in self.data:
            if spec.default is REQUIRED:
                self.fail(f"missing required key {self.key(name)}")
            return None if isinstance(spec.default, Derived) else in_dimension(spec.default, spec.kind, self.dim)
        return _READERS[spec.kind](self, spec, self.key(name), self.data[name])


def _number(t: _Table, spec: Key, path: str, value: Any) -> float:
    """A finite float within the key's range; ints are accepted, booleans are not."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        t.fail(f"{path}: expected a number, got {_describe(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        t.fail(f"{path} = {_short(str(value))} is too large for a floating-point number")
    if not math.isfinite(number):
        t.fail(f"{path} = {value!r} is not a finite number")
    _check_range(t, spec, path, value)
    return number


def _check_range(t: _Table, spec: Key, path: str, value: float) -> None:
    if spec.range is not None and value not in spec.range:
        name = spec.name  # without the index of an array element
        t.fail(f"{path} = {value!r} is out of range: allowed {spec.range.condition(name)}")


def _integer(t: _Table, spec: Key, path: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        t.fail(f"{path}: expected an integer, got {_describe(value)}")
    if not _INT64_MIN <= value <= _INT64_MAX:
        t.fail(f"{path} = {_short(str(value))} does not fit in a 64-bit integer")
    _check_range(t, spec, path, value)
    if spec.choices and value not in spec.choices:
        t.fail(f"{path} = {value!r} is not a valid choice: allowed {_choices(spec.choices)}")
    return value


def _boolean(t: _Table, spec: Key, path: str, value: Any) -> bool:
    if not isinstance(value, bool):
        t.fail(f"{path}: expected true or false, got {_describe(value)}")
    return value


def _string(t: _Table, spec: Key, path: str, value: Any) -> str:
    if not isinstance(value, str):
        t.fail(f"{path}: expected a string, got {_describe(value)}")
    return value


def _choice(t: _Table, spec: Key, path: str, value: Any) -> Choice:
    """A string option, parsed into its enum member."""
    labels = spec.labels
    if _string(t, spec, path, value) not in labels:
        t.fail(f"{path} = {value!r} is not a valid choice: allowed {_choices(labels)}{_hint(value, labels)}")
    return spec.choices[labels.index(value)]


def _speed(t: _Table, spec: Key, path: str, value: Any) -> float | None:
    """A number, or None for ``"auto"``."""
    if value == "auto":
        return None
    if isinstance(value, str):
        t.fail(f"{path} = {value!r} is not valid: give a number with {spec.range.condition(spec.name)} or 'auto'")
    return _number(t, spec, path, value)


def _in_dims(t: _Table) -> str:
    return f"in a {t.dim}-D case"


def _vector(t: _Table, spec: Key, path: str, value: Any) -> tuple[float, ...]:
    """One number per axis: [x, y] in 2-D, [x, y, z] in 3-D."""
    if not isinstance(value, list) or len(value) != t.dim:
        axes = ", ".join("xyz"[: t.dim])
        t.fail(f"{path}: expected an array of {t.dim} numbers [{axes}] {_in_dims(t)}, got {_describe(value)}")
    return tuple(_number(t, spec, f"{path}[{i}]", v) for i, v in enumerate(value))


def _flags(t: _Table, spec: Key, path: str, value: Any) -> tuple[bool, ...]:
    if not isinstance(value, list) or len(value) != t.dim or not all(isinstance(v, bool) for v in value):
        axes = ", ".join("xyz"[: t.dim])
        flags = ", ".join(["true|false"] * t.dim)
        t.fail(f"{path}: expected [{flags}] for [{axes}] {_in_dims(t)}, got {_describe(value)}")
    return tuple(value)


def _matrix(t: _Table, spec: Key, path: str, value: Any) -> tuple[tuple[float, ...], ...]:
    """A dim x dim matrix, as rows: [[a, b], [c, d]] in 2-D."""
    n = t.dim
    if not isinstance(value, list) or len(value) != n or not all(isinstance(r, list) and len(r) == n for r in value):
        shape = "[[a, b], [c, d]]" if n == 2 else "[[a, b, c], [d, e, f], [g, h, i]]"
        t.fail(f"{path}: expected a {n} x {n} array {shape} {_in_dims(t)}, got {_describe(value)}")
    return tuple(tuple(_number(t, spec, f"{path}[{i}][{k}]", v) for k, v in enumerate(r)) for i, r in enumerate(value))


def _numbers(t: _Table, spec: Key, path: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list):
        t.fail(f"{path}: expected an array of numbers, got {_describe(value)}")
    return tuple(_number(t, spec, f"{path}[{i}]", v) for i, v in enumerate(value))


def _strings(t: _Table, spec: Key, path: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list):
        t.fail(f"{path}: expected an array of strings, got {_describe(value)}")
    return tuple(_string(t, spec, f"{path}[{i}]", item) for i, item in enumerate(value))


#: the reader of each kind of sphnb.schema.KIND_TYPES
_READERS = {
    "number": _number,
    "integer": _integer,
    "boolean": _boolean,
    "string": _string,
    "choice": _choice,
    "speed": _speed,
    "vector": _vector,
    "flags": _flags,
    "matrix": _matrix,
    "numbers": _numbers,
    "strings": _strings,
}


# --------------------------------------------------------------------------
# The resolved case
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Tank:
    """Rectangular tank ``[0, width] x [0, height]`` (2-D) or box ``[0, width] x [0, depth] x
    [0, height]`` (3-D, z vertical), open at the top, and its wall model (0 = automatic)."""

    width: float
    height: float
    wall: WallModel
    layers: int
    repulsive_spacing: float
    repulsive_strength: float
    periodic: tuple[bool, bool] = (False, False)
    #: dummy walls: the pair states see v_i mirrored in the wall (free slip) instead of -v_i
    free_slip: bool = True
    #: what a fluid particle leaving the domain does: stop the run or be removed
    outflow: Outflow = Outflow.STOP
    #: the extent along y in 3-D (0 in 2-D)
    depth: float = 0.0
    #: static contact angles (degrees) of the walls, 0 for none: every wall, and per wall
    contact_angle: float = 0.0
    contact_angle_floor: float = 0.0
    contact_angle_left: float = 0.0
    contact_angle_right: float = 0.0
    contact_angle_front: float = 0.0
    contact_angle_back: float = 0.0

    @property
    def wetting(self) -> bool:
        """Whether any wall has a contact angle."""
        return any(a > 0.0 for a in self.contact_angles)

    @property
    def contact_angles(self) -> tuple[float, ...]:
        """The walls' contact angles (degrees): the lower and upper wall of every horizontal axis
        (x, then y in 3-D), then the floor; 0 for none."""
        sides = (self.contact_angle_left, self.contact_angle_right)
        if self.depth > 0.0:
            sides += (self.contact_angle_front, self.contact_angle_back)
        return sides + (self.contact_angle_floor,)

    @property
    def lengths(self) -> tuple[float, ...]:
        """The tank's extent along each axis, the vertical one last."""
        return (self.width, self.depth, self.height) if self.depth > 0.0 else (self.width, self.height)

    # The tank's geometry, in one place: the fluid fills [0, length] on every axis; walls stand
    # beyond 0 and beyond the length on every axis that is not periodic, except above the open
    # top: the side walls end at the tank's height, and the domain reaches TOP_REACH heights,
    # where a splash may rise before a particle counts as lost.

    @property
    def reach(self) -> tuple[float, ...]:
        """The extent of the domain a particle may be in: the tank's lengths, and TOP_REACH
        heights up (the probes' range)."""
        return self.lengths[:-1] + (TOP_REACH * self.height,)

    def domain(self, margin: float, support: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(lower, upper) corners of the neighbour grid: the tank, the walls' `margin` beyond it
        on walled axes, a kernel `support` more, and TOP_REACH heights plus a support up."""
        lower = tuple(0.0 if p else -margin - support for p in self.periodic)
        upper = tuple(n if p else n + margin + support for n, p in zip(self.lengths[:-1], self.periodic[:-1]))
        return lower, upper + (self.height if self.periodic[-1] else TOP_REACH * self.height + support,)

    def containment(self, penetration: float) -> tuple[tuple[float, ...], tuple[float, ...], float]:
        """(lo, hi, top): fluid must stay above lo and, on the horizontal axes, below hi (each wall's
        line less the penetration allowed; unbounded across a periodic axis and above the open
        top); the side walls end at `top`."""
        vertical = len(self.lengths) - 1
        lo = tuple(-math.inf if p else -penetration for p in self.periodic)
        hi = tuple(math.inf if p or a == vertical else n + penetration
                   for a, (n, p) in enumerate(zip(self.lengths, self.periodic)))
        return lo, hi, math.inf if self.periodic[vertical] else self.height

    def inside(self, x, margin: float):
        """Rows of the (N, dim) positions x at least `margin` inside every side wall (the
        horizontal axes)."""
        keep = np.ones(len(x), bool)
        for a, n in enumerate(self.lengths[:-1]):
            keep &= (x[:, a] > margin) & (x[:, a] < n - margin)
        return keep


@dataclass(frozen=True)
class Lattice:
    """Initial particle lattice: ``kind`` and row/column ``spacing``."""

    kind: LatticeKind
    spacing: float
    #: random displacement of every fluid particle, uniform in +-perturbation x nearest
    #: spacing on each axis (a stress test of a disordered start); 0 is a perfect lattice
    perturbation: float = 0.0
    #: seed of that displacement, so a perturbed run is reproducible
    seed: int = 0

    @property
    def dimension(self) -> int:
        return self.kind.dimension

    @property
    def nearest_spacing(self) -> float:
        """Distance between nearest neighbours on the lattice: spacing sqrt(d) / 2 on the
        centred lattices (staggered, bcc), the spacing on the square and cubic ones."""
        return self.spacing * math.sqrt(self.dimension) / 2.0 if self.kind.centred else self.spacing

    @property
    def particle_area(self) -> float:
        """The area (2-D) or volume (3-D) carried by one particle: spacing^d, halved on the
        centred lattices."""
        cell = self.spacing ** self.dimension
        return cell / 2.0 if self.kind.centred else cell


@dataclass(frozen=True)
class FluidBlock:
    """Rectangular fluid body from ``lower`` to ``upper`` corner."""

    lower: tuple[float, float]
    upper: tuple[float, float]
    velocity: tuple[float, float]
    hydrostatic: bool
    #: "uniform" (velocity), "linear" (velocity + velocity_gradient (x - block centre)),
    #: or "taylor-green" (u = -A cos kx sin ky, v = A sin kx cos ky, k = 2 pi / block width)
    velocity_field: VelocityField = VelocityField.UNIFORM
    amplitude: float = 0.0
    velocity_gradient: tuple = ((0.0, 0.0), (0.0, 0.0))


@dataclass(frozen=True)
class Droplet:
    """Circular fluid body."""

    centre: tuple[float, float]
    radius: float
    velocity: tuple[float, float]
    #: v = velocity + velocity_gradient (x - centre); [[A, 0], [0, -A]] starts a mode-2 oscillation
    velocity_gradient: tuple = ((0.0, 0.0), (0.0, 0.0))
    #: 2-D: the surface mode n started by its potential flow of surface speed mode_speed (0: none)
    mode: int = 0
    mode_speed: float = 0.0


@dataclass(frozen=True)
class Probe:
    """A point where pressure and velocity are sampled at every frame (Shepard-corrected)."""

    name: str
    point: tuple[float, float]


@dataclass(frozen=True)
class Gauge:
    """A vertical line, x = const (2-D) or (x, y) = const (3-D), where the free-surface height is
    measured at every frame."""

    name: str
    x: float
    y: float | None = None  # 3-D only

    @property
    def line(self) -> tuple[float, ...]:
        """The line's horizontal coordinates."""
        return (self.x,) if self.y is None else (self.x, self.y)


@dataclass(frozen=True)
class Physics:
    """Equation of state, momentum scheme and physical constants.

    ``c0_auto`` records whether ``c0`` was derived from the reference speed;
    it is informational and excluded from equality, so a case written with
    :meth:`Case.to_toml` (which stores the number) reads back equal.
    """

    rho0: float
    gamma: float
    c0: float
    c0_auto: bool = field(compare=False)
    gravity: tuple[float, float]
    scheme: Scheme
    alpha: float
    beta: float
    viscosity: float
    xsph: float
    shepard_interval: int
    surface_tension: float
    surface_tension_range: float
    surface_tension_calibration: Calibration
    #: "pairwise" (Tartakovsky & Meakin, calibrated from sigma) or "csf" (continuum surface force)
    surface_tension_model: SurfaceTensionModel = SurfaceTensionModel.CSF
    #: constant added to the Tait pressure (Pa); keeps closed flows (Taylor-Green) out of
    #: negative pressure and the tensile instability. Must stay 0 with a free surface.
    background_pressure: float = 0.0
    #: particle-shifting coefficient A (0: off): the particles drift with the extra
    #: velocity -A h U sum_j [1 + 0.2 (W_ij/W(dx))^4] V_j grad_i W_ij, U the reference
    #: speed (Sun et al. 2017, delta-plus SPH, whose choice corresponds to A = 4)
    shifting: float = 0.0
    #: delta-SPH density diffusion coefficient delta (0: off), hydrostatic part removed
    density_diffusion: float = 0.0
    #: declumping strength A (pairs closer than 0.75 dx moved apart; 0: off)
    declumping: float = 1.0
    #: the pressure force along B_ij grad W_ij, B_i the inverse of the kernel's moment matrix
    kernel_correction: bool = True


@dataclass(frozen=True)
class Time:
    """Time integration: end time, CFL number, fixed ``dt`` (0 = adaptive), step cap (0 = none), integrator,
    single or dual-criteria stepping and the advective step's CFL number."""

    end: float
    cfl: float
    dt: float
    max_steps: int
    integrator: Integrator = Integrator.VERLET
    stepping: Stepping = Stepping.SINGLE
    advective_cfl: float = 0.15


@dataclass(frozen=True)
class Output:
    """Where, when and what to write."""

    directory: str
    times: tuple[float, ...]
    interval: float
    fields: tuple[str, ...]
    energy: bool
    checkpoint_interval: float
    checkpoint_minutes: float


@dataclass(frozen=True)
class Case:
    """A fully resolved, validated case; ``source`` is excluded from equality."""

    name: str
    dimension: int
    description: str
    tank: Tank
    lattice: Lattice
    h: float
    fluids: tuple[FluidBlock, ...]
    droplets: tuple[Droplet, ...]
    physics: Physics
    time: Time
    output: Output
    probes: tuple[Probe, ...] = ()
    gauges: tuple[Gauge, ...] = ()
    source: str = field(default="<case>", compare=False)

    @property
    def nearest_spacing(self) -> float:
        """Nearest-neighbour distance of the initial lattice."""
        return self.lattice.nearest_spacing

    @property
    def particle_area(self) -> float:
        """Area carried by one particle."""
        return self.lattice.particle_area

    @property
    def reference_speed(self) -> float:
        """Characteristic flow speed (see :func:`reference_speed`)."""
        return reference_speed(self)

    @property
    def gravity_magnitude(self) -> float:
        """``|gravity|``."""
        return math.hypot(*self.physics.gravity)

    @property
    def vertical(self) -> int:
        """The vertical axis: y in 2-D, z in 3-D."""
        return self.dimension - 1

    def to_dict(self) -> dict[str, Any]:
        """The resolved case as a plain TOML-shaped document (lists, no tuples)."""
        physics = _plain_fields(self.physics)
        del physics["c0_auto"]
        tank = _plain_fields(self.tank)
        gauges = [_plain_fields(g) for g in self.gauges]
        if self.dimension == 2:  # the 3-D-only keys
            del tank["depth"]
            for g in gauges:
                del g["y"]
        return {
            "case": {"name": self.name, "dimension": self.dimension, "description": self.description},
            "tank": tank,
            "lattice": _plain_fields(self.lattice),
            "smoothing": {"h": self.h},
            "fluid": [_plain_fields(block) for block in self.fluids],
            "droplet": [_plain_fields(drop) for drop in self.droplets],
            "probe": [_plain_fields(p) for p in self.probes],
            "gauge": gauges,
            "physics": physics,
            "time": _plain_fields(self.time),
            "output": _plain_fields(self.output),
        }

    def to_toml(self) -> str:
        """The resolved case as TOML text that :func:`parse_case` reads back equal."""
        header = [f"# sphnb case {self.name!r}, fully resolved"]
        if self.physics.c0_auto:
            header.append(
                f"# physics.c0 was derived automatically: {C0_PER_REFERENCE_SPEED:g} x reference "
                f"speed {self.reference_speed!r} m/s"
            )
        return "\n".join(header) + "\n" + _dump_toml(self.to_dict())


def _plain_fields(obj: Any) -> dict[str, Any]:
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def _plain(value: Any) -> Any:
    if isinstance(value, Choice):
        return value.label
    return [_plain(v) for v in value] if isinstance(value, (tuple, list)) else value


# --------------------------------------------------------------------------
# Reference speed
# --------------------------------------------------------------------------


def reference_speed(case_like: Any) -> float:
    """Characteristic flow speed of a case; the automatic sound speed is 10x this.

    ``case_like`` needs ``tank.lengths``, ``fluids``, ``droplets`` and
    ``physics.gravity`` (a :class:`Case` qualifies).  Blocks spanning the tank
    contribute ``sqrt(g H)`` (a dam-break front ``2 sqrt(g H)`` otherwise) plus
    their speed; droplets contribute their impact speed after falling onto the
    highest block top beneath them (or the floor).
    """
    return _reference_speed(
        case_like.tank.lengths, case_like.fluids, case_like.droplets, case_like.physics.gravity
    )


def _reference_speed(lengths, fluids, droplets, gravity) -> float:
    return max((speed for _, speed in _body_speeds(lengths, fluids, droplets, gravity)), default=0.0)


def _body_speeds(lengths, fluids, droplets, gravity) -> Iterable[tuple[str, float]]:
    """``(body, speed)`` of every fluid body, as :func:`reference_speed` describes; ``lengths``
    is the tank's extent per axis, the vertical one last.  Extreme inputs give an infinite
    speed rather than an overflow."""
    g = math.hypot(*gravity)
    up = len(lengths) - 1
    horizontal = range(up)
    for i, block in enumerate(fluids):
        depth = block.upper[up] - block.lower[up]
        spans_tank = all(block.lower[a] <= FULL_WIDTH_TOLERANCE and block.upper[a] >= lengths[a] - FULL_WIDTH_TOLERANCE
                         for a in horizontal)
        wave = math.sqrt(g * depth) * (1.0 if spans_tank else 2.0)
        size = math.hypot(*(u - l for l, u in zip(block.lower, block.upper)))
        field = abs(block.amplitude) if block.velocity_field == VelocityField.TAYLOR_GREEN else 0.0
        if block.velocity_field == VelocityField.LINEAR:
            field = _matrix_norm(block.velocity_gradient) * 0.5 * size
        yield f"fluid[{i}]", wave + math.hypot(*block.velocity) + field
    for i, drop in enumerate(droplets):
        c = drop.centre
        bottom = c[up] - drop.radius
        surface = max(
            (
                block.upper[up]
                for block in fluids
                if all(block.lower[a] <= c[a] <= block.upper[a] for a in horizontal)
                and block.upper[up] <= bottom + GEOMETRY_TOLERANCE
            ),
            default=0.0,
        )
        fall = max(bottom - surface, 0.0)
        v2 = sum(v * v for v in drop.velocity)
        yield f"droplet[{i}]", (math.sqrt(v2 + 2.0 * g * fall)
                                + _matrix_norm(drop.velocity_gradient) * drop.radius + abs(drop.mode_speed))


@dataclasses.dataclass(frozen=True)
class CapillaryScales:
    """How much surface tension matters to one body, from the case's own scales.

    With L the body's size (a droplet's diameter, a block's smaller side) and U its
    reference speed (:func:`reference_speed`):
        We = rho0 U^2 L / sigma     inertia against surface tension
        Bo = rho0 g L^2 / sigma     gravity against surface tension
        Oh = mu / sqrt(rho0 sigma L)  viscosity against inertia-capillarity (mu the laminar one)
        Fr = U^2 / (g L)
    """

    body: str
    length: float
    speed: float
    weber: float
    bond: float
    ohnesorge: float
    froude: float

    @property
    def regime(self) -> str:
        """A reading of We and Bo: which force balance surface tension enters."""
        if self.weber > 1e3 and self.bond > 1e3:
            return "negligible next to inertia and gravity"
        if self.weber < 1e2 or self.bond < 1e2:
            return "shapes the flow"
        return "noticeable"


def capillary_scales(case: Case) -> CapillaryScales | None:
    """The dimensionless groups of the body where surface tension matters most (the
    smallest droplet, or the smallest block when there is none); None without surface
    tension."""
    sigma = case.physics.surface_tension
    if not sigma:
        return None
    speeds = dict(_body_speeds(case.tank.lengths, case.fluids, case.droplets, case.physics.gravity))
    sizes = {f"droplet[{i}]": 2.0 * d.radius for i, d in enumerate(case.droplets)}
    if not sizes:
        sizes = {f"fluid[{i}]": min(u - l for l, u in zip(b.lower, b.upper)) for i, b in enumerate(case.fluids)}
    body = min(sizes, key=sizes.get)
    length, speed = sizes[body], speeds[body]
    rho, g, mu = case.physics.rho0, case.gravity_magnitude, case.physics.viscosity
    return CapillaryScales(
        body=body, length=length, speed=speed,
        weber=rho * speed * speed * length / sigma,
        bond=rho * g * length * length / sigma,
        ohnesorge=mu / math.sqrt(rho * sigma * length),
        froude=speed * speed / (g * length) if g * length > 0.0 else math.inf,  # g * length may underflow
    )


def _matrix_norm(m) -> float:
    """Frobenius norm of a square matrix (bounds the speed of a linear field per metre)."""
    return math.sqrt(sum(v * v for row in m for v in row))


# --------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------


def load_case(path: str | Path, overrides: Sequence[str] = ()) -> Case:
    """Read, override and validate the case file at ``path``."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        _refuse(source, f"cannot read case file: not valid UTF-8 ({exc.reason} at byte {exc.start})")
    except OSError as exc:
        _refuse(source, f"cannot read case file: {exc.strerror or exc}")
    return parse_case(text, source=source, overrides=overrides)


def parse_case(text: str, source: str = "<case>", overrides: Sequence[str] = ()) -> Case:
    """Parse TOML ``text``, apply ``overrides`` (``"section.key=value"``) and validate."""
    doc = _parse_toml(text, source)
    for assignment in overrides:
        apply_override(doc, assignment, source)
    return case_from_dict(doc, source)


def _parse_toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        at = _TOML_LOCATION.search(message)
        if at:
            where = f" at line {at[1]}, column {at[2]}"
            message = message[: at.start()]
        elif _TOML_END.search(message):
            where = " at end of document"
            message = message[: _TOML_END.search(message).start()]
        else:
            where = ""
        _refuse(source, f"TOML syntax error{where}: {message}")


# --------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------


def _parse_override_value(raw: str) -> Any:
    """Read ``raw`` as a TOML value, or keep it as a plain string."""
    try:
        return tomllib.loads("v = " + raw)["v"]
    except tomllib.TOMLDecodeError:
        return raw


def apply_override(doc: dict, assignment: str, source: str = "<case>") -> None:
    """Apply one ``--set`` assignment such as ``physics.alpha=0.01`` or ``droplet.0.radius=0.1``.

    Arrays of tables take a 0-based index; the index one past the end adds an
    entry.  Setting ``smoothing.h`` drops ``smoothing.ratio`` and vice versa.
    """
    text = str(assignment)
    where = f"--set {text!r}"
    if "=" not in text:
        _refuse(source, f"{where}: expected section.key=value, e.g. --set physics.alpha=0.01")
    path, raw = (part.strip() for part in text.split("=", 1))
    parts = path.split(".")
    section = parts[0]
    if section not in SCHEMA:
        _refuse(source, f"{where}: unknown section [{section}]{_hint(section, SCHEMA, '[{}]')}")
    allowed = SCHEMA[section]

    if section in ARRAY_SECTIONS:
        if len(parts) != 3 or not parts[1].isdigit():
            _refuse(
                source,
                f"{where}: [[{section}]] is an array of tables: address an entry by its index, "
                f"e.g. --set {section}.0.{allowed[0]}=...",
            )
        index, key = int(parts[1]), parts[2]
        if key not in allowed:
            _refuse(source, f"{where}: unknown key {key!r} in [[{section}]]{_hint(key, allowed)}")
        entries = doc.setdefault(section, [])
        if not isinstance(entries, list):
            _refuse(source, f"{where}: {section} in the case file is not an array of tables [[{section}]]")
        if index > len(entries):
            _refuse(
                source,
                f"{where}: there is no {section}[{index}]: the case has {len(entries)} "
                f"[[{section}]] entries (use index {len(entries)} to add one)",
            )
        if index == len(entries):
            entries.append({})
        target = entries[index]
    else:
        if len(parts) != 2:
            _refuse(source, f"{where}: expected section.key=value, got the path {path!r}")
        key = parts[1]
        if key not in allowed:
            _refuse(source, f"{where}: unknown key {key!r} in [{section}]{_hint(key, allowed)}")
        target = doc.setdefault(section, {})

    if not isinstance(target, dict):
        _refuse(source, f"{where}: {section} in the case file is not a table")
    target[key] = _parse_override_value(raw)
    other = _EXCLUSIVE_KEYS.get((section, key))
    if other:
        target.pop(other, None)


# --------------------------------------------------------------------------
# Validation and resolution
# --------------------------------------------------------------------------


def _section(doc: dict, source: str, name: str, dim: int = 2) -> _Table:
    return _Table(source, name, doc.get(name, {}), dim=dim)


def _array_section(doc: dict, source: str, name: str, dim: int = 2) -> list[_Table]:
    tables = []
    for i, entry in enumerate(doc.get(name, [])):
        path = f"{name}[{i}]"
        if not isinstance(entry, dict):
            _refuse(source, f"{path}: expected a table written as [[{name}]], got {_describe(entry)}")
        tables.append(_Table(source, path, entry, label=path, dim=dim))
    return tables


def _check_top_level(doc: dict, source: str) -> None:
    for key, value in doc.items():
        if key in SCHEMA:
            if key in ARRAY_SECTIONS and not isinstance(value, list):
                _refuse(source, f"{key}: expected an array of tables written as [[{key}]], got {_describe(value)}")
            if key not in ARRAY_SECTIONS and not isinstance(value, dict):
                _refuse(source, f"{key}: expected a single table written as [{key}], got {_describe(value)}")
            continue
        if isinstance(value, (dict, list)):
            _refuse(source, f"unknown section [{key}]{_hint(key, SCHEMA, '[{}]')}")
        owners = [name for name, keys in SCHEMA.items() if key in keys]
        hint = f" (did you mean {owners[0]}.{key}?)" if owners else ""
        _refuse(source, f"unknown top-level key {key!r}: keys belong inside a section such as [case]{hint}")


def _default_name(source: str) -> str:
    if source.startswith("<"):
        return "case"
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(source).stem)
    return stem or "case"


def case_from_dict(doc: dict, source: str = "<case>") -> Case:
    """Validate a parsed TOML document and resolve it into a :class:`Case`."""
    _check_top_level(doc, source)

    meta = _section(doc, source, "case")
    name = meta.read("name")
    if name is None:
        name = _default_name(source)
    if not _NAME_PATTERN.fullmatch(name):
        meta.fail(f"case.name = {name!r} is not valid: use only letters, digits, '_', '.' and '-'")
    dimension = meta.read("dimension")
    description = meta.read("description")
    d = dimension

    tank = _read_tank(_section(doc, source, "tank", d))
    lattice = _read_lattice(_section(doc, source, "lattice", d))
    h = _read_smoothing(_section(doc, source, "smoothing", d), lattice)
    fluids = tuple(_read_fluid(t) for t in _array_section(doc, source, "fluid", d))
    droplets = tuple(_read_droplet(t) for t in _array_section(doc, source, "droplet", d))
    physics_table = _section(doc, source, "physics", d)
    physics = _read_physics(physics_table)
    time = _read_time(_section(doc, source, "time", d))
    output = _read_output(_section(doc, source, "output", d), name, time)
    probes = tuple(_read_probe(t, tank) for t in _array_section(doc, source, "probe", d))
    gauges = tuple(_read_gauge(t, tank) for t in _array_section(doc, source, "gauge", d))
    names = [p.name for p in probes] + [g.name for g in gauges]
    for i, n in enumerate(names):
        if n in names[:i]:
            _refuse(source, f"probe/gauge name {n!r} is used twice: names must be unique")

    _check_geometry(source, tank, lattice, h, fluids, droplets)
    _check_size(source, tank, lattice, h)
    pair_range = physics.surface_tension_range * h
    if (physics.surface_tension > 0 and physics.surface_tension_model == SurfaceTensionModel.PAIRWISE
            and not pair_range > lattice.nearest_spacing):
        physics_table.fail(
            f"physics.surface_tension_range = {physics.surface_tension_range!r} gives a pair range of "
            f"{_g(pair_range)} m, not beyond the nearest spacing {_g(lattice.nearest_spacing)} m: no pair "
            f"would feel the force; raise it above {_g(lattice.nearest_spacing / h)}"
        )
    if tank.wetting and not (physics.surface_tension > 0 and physics.surface_tension_model == SurfaceTensionModel.CSF
                             and tank.wall == WallModel.DUMMY):
        _refuse(source, "tank.contact_angle: a contact angle needs physics.surface_tension > 0 with "
                'physics.surface_tension_model = "csf" and tank.wall = "dummy"')
    if time.stepping == Stepping.DUAL and time.integrator != Integrator.VERLET:
        _refuse(source, 'time.stepping = "dual" needs time.integrator = "verlet" (its acoustic sub-steps are '
                "Verlet's two half passes)")
    if physics.background_pressure > 0 and not (all(tank.periodic) and not droplets):
        everywhere = ", ".join(["true"] * dimension)
        physics_table.fail(
            f"physics.background_pressure = {physics.background_pressure!r} needs a flow without a free "
            f"surface (tank.periodic = [{everywhere}] and no droplets): at a free surface it would push "
            "the particles apart"
        )

    speed = _checked_reference_speed(source, tank, fluids, droplets, physics)
    if physics.c0_auto:
        if speed <= 0.0:
            physics_table.fail(
                "physics.c0: cannot derive c0 automatically (no gravity and no motion): set physics.c0"
            )
        physics = dataclasses.replace(physics, c0=C0_PER_REFERENCE_SPEED * speed)
    _check_densities(source, lattice, fluids, physics)

    case = Case(
        name=name,
        dimension=dimension,
        description=description,
        tank=tank,
        lattice=lattice,
        h=h,
        fluids=fluids,
        droplets=droplets,
        physics=physics,
        time=time,
        output=output,
        probes=probes,
        gauges=gauges,
        source=source,
    )
    return case


def _read_tank(t: _Table) -> Tank:
    depth = t.read("depth")
    if t.dim == 2 and depth is not None:
        t.fail(f"tank.depth = {depth!r}: a 2-D case has no depth (set case.dimension = 3 for a box tank)")
    if t.dim == 3 and depth is None:
        t.fail("missing required key tank.depth: a 3-D tank is [0, width] x [0, depth] x [0, height]")
    every = t.read("contact_angle")
    angles = {}
    for wall in CONTACT_ANGLE_WALLS:
        name = f"contact_angle_{wall}"
        angle = t.read(name)
        if angle and t.dim == 2 and wall in ("front", "back"):
            t.fail(f"tank.{name} = {angle!r}: a 2-D tank has no {wall} wall")
        angles[name] = every if angle is None else angle
    return t.build(Tank, depth=depth or 0.0, **angles)


#: the walls a contact angle can be given for, as their keys name them
CONTACT_ANGLE_WALLS = ("floor", "left", "right", "front", "back")


def _read_lattice(t: _Table) -> Lattice:
    kind = t.read("kind")
    if kind is None:
        kind = LatticeKind.STAGGERED if t.dim == 2 else LatticeKind.BCC
    if kind.dimension != t.dim:
        fits = [k.label for k in LatticeKind if k.dimension == t.dim]
        t.fail(f"lattice.kind = {kind.label!r} is a {kind.dimension}-D lattice: a {t.dim}-D case takes "
               f"{_choices(fits)}")
    lattice = Lattice(
        kind=kind,
        spacing=t.read("spacing"),
        perturbation=t.read("perturbation"),
        seed=t.read("seed"),
    )
    area = _particle_area(lattice)
    if not _usable(area):
        t.fail(f"lattice.spacing = {lattice.spacing!r} gives a particle {'area' if t.dim == 2 else 'volume'} "
               f"of {_g(area)} m^{t.dim}, beyond what "
               "floating point can compute with: choose a spacing of a physical size")
    return lattice


def _particle_area(lattice: Lattice) -> float:
    """``lattice.particle_area``, or inf where it overflows."""
    try:
        return lattice.particle_area
    except OverflowError:
        return math.inf


def _read_smoothing(t: _Table, lattice: Lattice) -> float:
    """Resolve the absolute smoothing length from ``h`` or ``ratio``."""
    nearest = lattice.nearest_spacing
    if t.has("h") and t.has("ratio"):
        t.fail("smoothing: give either smoothing.h or smoothing.ratio, not both")
    h = t.read("h")
    if h is None:
        return t.read("ratio") * nearest
    ratio = h / nearest
    allowed = t.spec("ratio").range
    slack = 1e-9  # lets a ratio at a bound survive the round trip through h
    if not allowed.lo * (1 - slack) <= ratio <= allowed.hi * (1 + slack):
        t.fail(
            f"smoothing.h = {h!r} gives h / nearest spacing = {ratio:.4g} on the {lattice.kind} "
            f"lattice (nearest spacing {_g(nearest)}), outside the allowed {allowed.text()}: choose h "
            f"between {_g(allowed.lo * nearest)} and {_g(allowed.hi * nearest)}"
        )
    return h


def _read_fluid(t: _Table) -> FluidBlock:
    lower = t.read("lower")
    upper = t.read("upper")
    for axis, label in enumerate("xyz"[: t.dim]):
        if lower[axis] >= upper[axis]:
            t.fail(
                f"{t.path}: lower {label} = {lower[axis]!r} must be less than upper "
                f"{label} = {upper[axis]!r} (lower is the lowest corner)"
            )
    if t.dim == 3 and t.read("velocity_field") == VelocityField.TAYLOR_GREEN:
        t.fail(f"{t.key('velocity_field')} = 'taylor-green' is a 2-D field: a 3-D block takes 'uniform' or 'linear'")
    return t.build(FluidBlock, lower=lower, upper=upper)


def _read_droplet(t: _Table) -> Droplet:
    mode = t.read("mode")
    if mode == 1 or (mode and t.dim == 3):
        t.fail(f"{t.key('mode')} = {mode}: a surface mode is 2 or more, and a 2-D droplet's only "
               "(start a 3-D mode 2 with velocity_gradient)")
    return t.build(Droplet)


def _probe_name(t: _Table) -> str:
    name = t.read("name")
    if not _BARE_KEY.fullmatch(name):
        t.fail(f"{t.key('name')} = {name!r} is not valid: use only letters, digits, '_' and '-'")
    return name


def _read_probe(t: _Table, tank: Tank) -> Probe:
    name = _probe_name(t)
    point = t.read("point")
    reach = tank.reach
    if not all(0.0 <= c <= r for c, r in zip(point, reach)):
        across = " and ".join(f"0 to {r:g} m along {a}" for a, r in zip("xyz", reach[:-1]))
        t.fail(f"{t.key('point')} = {list(point)} lies outside the tank ({across}, "
               f"0 to {reach[-1]:g} m up)")
    return Probe(name=name, point=point)


def _read_gauge(t: _Table, tank: Tank) -> Gauge:
    name = _probe_name(t)
    x = t.read("x")
    if not 0.0 <= x <= tank.width:
        t.fail(f"{t.key('x')} = {x!r} lies outside the tank (0 to {tank.width:g} m)")
    y = t.read("y")
    if t.dim == 2 and y is not None:
        t.fail(f"{t.key('y')} = {y!r}: a 2-D gauge is the line x = const and takes no y")
    if t.dim == 3:
        if y is None:
            t.fail(f"missing required key {t.key('y')}: a 3-D gauge is the vertical line at (x, y)")
        if not 0.0 <= y <= tank.depth:
            t.fail(f"{t.key('y')} = {y!r} lies outside the tank (0 to {tank.depth:g} m)")
    return Gauge(name=name, x=x, y=y)


def _read_physics(t: _Table) -> Physics:
    """Read ``[physics]``; an automatic ``c0`` is left as NaN for the caller to resolve."""
    c0 = t.read("c0")
    return t.build(Physics, c0=math.nan if c0 is None else c0, c0_auto=c0 is None)


def _read_time(t: _Table) -> Time:
    return t.build(Time)


def _read_output(t: _Table, name: str, time: Time) -> Output:
    times = t.read("times")
    for i, value in enumerate(times):
        if value > time.end:
            t.fail(
                f"output.times[{i}] = {value!r} is after time.end = {time.end!r}: "
                "remove it or increase time.end"
            )
        if i and value <= times[i - 1]:
            t.fail(
                f"output.times[{i}] = {value!r} is not after output.times[{i - 1}] = "
                f"{times[i - 1]!r}: output times must be strictly increasing"
            )

    known = t.spec("fields").choices
    requested = t.read("fields")
    for i, item in enumerate(requested):
        if item not in known:
            t.fail(
                f"output.fields[{i}] = {item!r} is not a known field: allowed "
                f"{_choices(known)}{_hint(item, known)}"
            )
        if item in requested[:i]:
            t.fail(f"output.fields[{i}]: {item!r} is listed twice")
    fields = tuple(f for f in known if f in requested or f in ALWAYS_WRITTEN_FIELDS)

    return Output(
        directory=t.read("directory") or f"runs/{name}",
        times=times,
        interval=t.read("interval"),
        fields=fields,
        energy=t.read("energy"),
        checkpoint_interval=t.read("checkpoint_interval"),
        checkpoint_minutes=t.read("checkpoint_minutes"),
    )


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------


def _check_geometry(source, tank: Tank, lattice: Lattice, h: float, fluids, droplets) -> None:
    """Check that the bodies fit the tank, resolve on the lattice and do not overlap."""
    if not fluids and not droplets:
        _refuse(source, "the case has no fluid: add a [[fluid]] block or a [[droplet]]")
    lengths = tank.lengths
    dim = len(lengths)
    labels = "xyz"[:dim]
    size_keys = ("tank.width", "tank.depth", "tank.height") if dim == 3 else ("tank.width", "tank.height")
    extents = ("width", "depth", "height") if dim == 3 else ("width", "height")
    spacing = lattice.spacing
    tol = GEOMETRY_TOLERANCE
    tank_text = "the tank spans " + " x ".join(f"[0, {_g(n)}]" for n in lengths)

    for i, block in enumerate(fluids):
        body = f"fluid[{i}]"
        for axis, label in enumerate(labels):
            if block.lower[axis] < -tol:
                _refuse(source, f"{body} lies partly outside the tank: lower {label} = "
                              f"{block.lower[axis]!r} is below 0 ({tank_text})")
            if block.upper[axis] > lengths[axis] + tol:
                _refuse(source, f"{body} lies partly outside the tank: upper {label} = "
                              f"{block.upper[axis]!r} exceeds {size_keys[axis]} = {lengths[axis]!r} ({tank_text})")
        for axis, label in enumerate(extents):
            extent = block.upper[axis] - block.lower[axis]
            if extent < 2.0 * spacing * (1 - 1e-9):
                _refuse(source, f"{body} is too small for the lattice: its {label} {_g(extent)} is less "
                              f"than 2 x lattice.spacing = {_g(2.0 * spacing)}: reduce lattice.spacing "
                              "or enlarge the block")

    shape = "circle" if dim == 2 else "sphere"
    for i, drop in enumerate(droplets):
        body = f"droplet[{i}]"
        c, r = drop.centre, drop.radius
        for axis, label in enumerate(labels):
            vertical = axis == dim - 1
            near, far = ("bottom", "top") if vertical else (("left edge", "right edge") if axis == 0 else
                                                              ("front", "back"))
            low = f"the floor {label} = 0" if vertical else "0"
            if c[axis] - r < -tol:
                _refuse(source, f"{body} lies partly outside the tank: its {near} {label} = centre {label} - radius "
                              f"= {_g(c[axis] - r)} is below {low} ({tank_text})")
            if c[axis] + r > lengths[axis] + tol:
                _refuse(source, f"{body} lies partly outside the tank: its {far} {label} = centre {label} + "
                              f"radius = {_g(c[axis] + r)} exceeds {size_keys[axis]} = {lengths[axis]!r} "
                              f"({tank_text})")
        if r < spacing * (1 - 1e-9):
            _refuse(source, f"{body} is too small for the lattice: its radius {r!r} is less than "
                          f"lattice.spacing = {spacing!r}: reduce lattice.spacing or enlarge the droplet")

    for j, second in enumerate(fluids):
        for i, first in enumerate(fluids[:j]):
            lo = [max(a, b) for a, b in zip(first.lower, second.lower)]
            hi = [min(a, b) for a, b in zip(first.upper, second.upper)]
            if all(u - l > tol for l, u in zip(lo, hi)):
                region = " x ".join(f"[{_g(l)}, {_g(u)}]" for l, u in zip(lo, hi))
                _refuse(source, f"fluid[{j}] overlaps fluid[{i}] (they share the region {region}): fluid "
                              "bodies must not intersect")

    for j, second in enumerate(droplets):
        for i, first in enumerate(droplets[:j]):
            distance = math.dist(first.centre, second.centre)
            reach = first.radius + second.radius
            if distance < reach - tol:
                _refuse(source, f"droplet[{j}] overlaps droplet[{i}] (their centres are {_g(distance)} apart, "
                              f"less than the sum of their radii {_g(reach)}): fluid bodies must not intersect")

    for i, drop in enumerate(droplets):
        for j, block in enumerate(fluids):
            why = _droplet_block_overlap(drop, block, shape)
            if why:
                _refuse(source, f"droplet[{i}] overlaps fluid[{j}] ({why}): fluid bodies must not intersect")

    half_side = min(lengths) / 2.0
    if 2.0 * h >= half_side:
        _refuse(source, f"kernel support 2h = {_g(2.0 * h)} is not smaller than half the smaller tank "
                      f"side ({_g(half_side)}): reduce smoothing.h or lattice.spacing, or enlarge the tank")


def _point_text(p) -> str:
    return "(" + ", ".join(_g(v) for v in p) + ")"


def _droplet_block_overlap(drop: Droplet, block: FluidBlock, shape: str = "circle") -> str | None:
    """Explain how a droplet intersects a block, or return None if it does not."""
    c, r = drop.centre, drop.radius
    dim = len(c)
    up = dim - 1
    nearest = [min(max(ci, lo), hi) for ci, lo, hi in zip(c, block.lower, block.upper)]
    distance = math.dist(c, nearest)
    if distance >= r - GEOMETRY_TOLERANCE:
        return None
    within = [lo <= ci <= hi for ci, lo, hi in zip(c, block.lower, block.upper)]
    label = "xyz"[:dim]
    if all(within):
        return f"its centre {_point_text(c)} lies inside the block"
    if all(within[:up]) and c[up] > block.upper[up]:
        return f"the {shape} reaches down to {label[up]} = {_g(c[up] - r)}, below the block top {label[up]} = {_g(block.upper[up])}"
    if all(within[:up]):
        return f"the {shape} reaches up to {label[up]} = {_g(c[up] + r)}, above the block bottom {label[up]} = {_g(block.lower[up])}"
    outside = [a for a in range(dim) if not within[a]]
    if len(outside) == 1:
        a = outside[0]
        if c[a] > block.upper[a]:
            return f"the {shape} reaches {label[a]} = {_g(c[a] - r)}, below the block's upper {label[a]} = {_g(block.upper[a])}"
        return f"the {shape} reaches {label[a]} = {_g(c[a] + r)}, above the block's lower {label[a]} = {_g(block.lower[a])}"
    what = "corner" if len(outside) == dim else "edge"
    return (f"the block {what} point {_point_text(nearest)} is {_g(distance)} from the droplet centre, "
            f"less than the radius {_g(r)}")


# --------------------------------------------------------------------------
# Size and floating-point range of the derived quantities
# --------------------------------------------------------------------------


#: the most particles or grid cells a case may need: far beyond what one machine runs,
#: and it stops a typo (a 1e16 m tank) from trying to allocate petabytes
MAX_ELEMENTS = 10**9


def _check_size(source, tank: Tank, lattice: Lattice, h: float) -> None:
    """Refuse a case whose tank would need more than MAX_ELEMENTS particles or cells."""
    for what, count, fix in _element_counts(tank, lattice, h):
        if not count <= MAX_ELEMENTS:
            size = " x ".join(f"{n:g} m" for n in tank.lengths)
            _refuse(source, f"the tank ({size}) at lattice.spacing = "
                          f"{lattice.spacing:g} m would need about {count:.3g} {what} (limit "
                          f"{MAX_ELEMENTS:.0e}): {fix}")


def _element_counts(tank: Tank, lattice: Lattice, h: float) -> list[tuple[str, float, str]]:
    """``(what, count, how to lower it)`` for the fluid particles (at most a full tank), the
    wall particles and the grid cells that scene.build_scene would create.  The counts are
    ratios of lengths, so extreme sizes give inf rather than an overflow or a division by 0."""
    lengths = tank.lengths
    dim = len(lengths)
    dw = lattice.particle_area ** (1.0 / dim)  # the dummy-wall spacing
    support = SUPPORT * h
    horizontal = lengths[:-1]
    height = lengths[-1]
    floor = math.prod(horizontal)  # the floor's length (2-D) or area (3-D)
    sides = 2.0 * height * (sum(horizontal) if dim == 2 else horizontal[0] + horizontal[1])
    if tank.wall == WallModel.DUMMY:
        layers = tank.layers or math.ceil(support / dw)
        pad = 2.0 * layers * dw  # the corners and edges the layers add on each horizontal axis
        walls = layers * ((math.prod(x + pad for x in horizontal) + sides) / dw ** (dim - 1))
        walls_fix = "lower tank.layers" if tank.layers else "make the tank smaller or the spacing larger"
        margin = layers * dw
    else:
        walls = (floor + sides) / (tank.repulsive_spacing or 0.5 * lattice.spacing) ** (dim - 1)
        walls_fix, margin = "raise tank.repulsive_spacing", 0.0
    reach = 2.0 * (margin + support) / h  # cells of side h beyond the tank, both sides together
    cells = math.prod(x / h + reach for x in horizontal) * (2.0 * height / h + reach)
    return [
        ("fluid particles", math.prod(x / dw for x in lengths), "make the tank smaller or the spacing larger"),
        ("wall particles", walls, walls_fix),
        ("grid cells", cells, "make the tank smaller or the spacing larger"),
    ]


def estimated_counts(case: Case) -> dict[str, float]:
    """About how many fluid particles (the bodies' areas or volumes over the particle's),
    wall particles and grid cells a case's scene holds, without building it (for the memory
    estimate that `sphnb check` prints and `sphnb run` checks)."""
    dim = case.dimension
    ball = math.pi if dim == 2 else 4.0 / 3.0 * math.pi
    size = sum(math.prod(u - l for l, u in zip(b.lower, b.upper)) for b in case.fluids)
    size += sum(ball * d.radius ** dim for d in case.droplets)
    counts = {what: count for what, count, _ in _element_counts(case.tank, case.lattice, case.h)}
    return {"fluid": size / case.particle_area, "wall": counts["wall particles"], "cells": counts["grid cells"]}


def _checked_reference_speed(source, tank: Tank, fluids, droplets, physics: Physics) -> float:
    """The reference speed, after refusing a body whose speed is not finite."""
    speeds = dict(_body_speeds(tank.lengths, fluids, droplets, physics.gravity))
    for body, speed in speeds.items():
        if not math.isfinite(speed):
            _refuse(source, f"{body}: its reference speed (from physics.gravity and its size, velocity and "
                          f"velocity field) is {speed}: use values of a physical size")
    return max(speeds.values(), default=0.0)


def _check_densities(source, lattice: Lattice, fluids, physics: Physics) -> None:
    """Refuse a Tait stiffness, initial density or particle mass that floating point cannot
    hold, and a Taylor-Green pressure that would make a density negative."""
    rho0, c0, gamma = physics.rho0, physics.c0, physics.gamma
    stiffness = tait_stiffness(rho0, c0, gamma)
    if not _usable(stiffness):
        c0_text = f"{_g(c0)} (auto)" if physics.c0_auto else repr(c0)
        _refuse(source, f"the Tait stiffness B = rho0 c0^2 / gamma = {_g(stiffness)} Pa (physics.rho0 = {rho0!r}, "
                      f"physics.c0 = {c0_text}, physics.gamma = {gamma!r}) is beyond what floating point "
                      "can compute with")
    area = lattice.particle_area
    if not _usable(rho0 * area):
        _refuse(source, f"physics.rho0 = {rho0!r} and lattice.spacing = {lattice.spacing!r} give a particle "
                      f"mass of {_g(rho0 * area)} kg{'/m' if lattice.dimension == 2 else ''}, beyond what "
                      "floating point can compute with")
    g = -physics.gravity[-1]
    for i, block in enumerate(fluids):
        # the branches of scene.block_density
        if block.hydrostatic and g > 0.0:
            bottom = hydrostatic_density(block.upper[-1] - block.lower[-1], rho0, stiffness, gamma, g)
            if not _usable(bottom * area):
                _refuse(source, f"fluid[{i}]: its hydrostatic density at the bottom is {_g(bottom)} kg/m^3 "
                              "(from physics.rho0, physics.gravity, physics.c0 and its height), beyond what "
                              "floating point can compute with")
        elif block.velocity_field == VelocityField.TAYLOR_GREEN:
            swing = 0.5 * rho0 * block.amplitude * block.amplitude  # the largest |p| of the field
            if not swing < stiffness:
                _refuse(source, f"fluid[{i}].amplitude = {block.amplitude!r}: the Taylor-Green pressure swing "
                              f"rho0 A^2 / 2 = {_g(swing)} Pa is not below the Tait stiffness B = "
                              f"{_g(stiffness)} Pa, so the initial density would be negative: raise "
                              "physics.c0 or lower the amplitude")


# --------------------------------------------------------------------------
# TOML writer
# --------------------------------------------------------------------------

_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as a TOML value")


def _dump_toml(doc: dict[str, Any]) -> str:
    """Write a document of tables and arrays of tables holding scalar/array values."""
    lines: list[str] = []

    def table(header: str, body: dict[str, Any]) -> None:
        lines.append("")
        lines.append(header)
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in body.items())

    for name, body in doc.items():
        if isinstance(body, list):
            for entry in body:
                table(f"[[{_toml_key(name)}]]", entry)
        else:
            table(f"[{_toml_key(name)}]", body)
    return "\n".join(lines).lstrip("\n") + "\n"
