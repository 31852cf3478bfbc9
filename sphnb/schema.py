"""The case-file schema: every key of every section with its type, default, allowed values
and meaning, written once.

sphnb.case reads every key through this table (defaults, ranges and choices come from
here only), and the key tables of docs/case-file.md (its "Sections") are generated from
it by :func:`reference_table`; tests/test_case.py checks that the two agree.  Conditions
that involve other keys (a body inside the tank, ``h`` against the lattice) are checked
by sphnb.case; a key's ``note`` says them in words for the reference, and it never
repeats a number of this table.

Run ``python -m sphnb.schema`` to print the reference tables. The meaning texts are
written for docs/case-file.md: their links are relative to docs/.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .options import Calibration, Integrator, LatticeKind, Outflow, Scheme, Stepping, SurfaceTensionModel, VelocityField, WallModel

# --------------------------------------------------------------------------
# Building blocks
# --------------------------------------------------------------------------


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the default of a key that the case file must give
REQUIRED = _Required()


@dataclass(frozen=True)
class Derived:
    """A default that the loader computes from other values; ``text`` says how."""

    text: str


def number_text(x: float) -> str:
    """A number as the reference and the messages write it: integral values without ``.0``."""
    return str(int(x)) if float(x).is_integer() else repr(float(x))


@dataclass(frozen=True)
class Range:
    """Allowed values ``lo (<|<=) x (<|<=) hi``; a missing bound is unlimited."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, x: float) -> bool:
        above = self.lo is None or (x > self.lo if self.lo_open else x >= self.lo)
        below = self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)
        return above and below

    def condition(self, name: str) -> str:
        """The range as an inequality on ``name``, e.g. ``0 < cfl <= 1``."""
        lo_op, hi_op = ("<" if self.lo_open else "<="), ("<" if self.hi_open else "<=")
        if self.lo is not None and self.hi is not None:
            return f"{number_text(self.lo)} {lo_op} {name} {hi_op} {number_text(self.hi)}"
        if self.lo is not None:
            return f"{name} {'>' if self.lo_open else '>='} {number_text(self.lo)}"
        return f"{name} {hi_op} {number_text(self.hi)}"

    def text(self) -> str:
        """The range as the reference writes it: ``0 to 5``, ``> 0``, ``> 0 and <= 1``."""
        lo = f"{'>' if self.lo_open else '>='} {number_text(self.lo)}" if self.lo is not None else ""
        hi = f"{'<' if self.hi_open else '<='} {number_text(self.hi)}" if self.hi is not None else ""
        if lo and hi:
            closed = not (self.lo_open or self.hi_open)
            return f"{number_text(self.lo)} to {number_text(self.hi)}" if closed else f"{lo} and {hi}"
        return lo or hi


POSITIVE = Range(0, lo_open=True)
NON_NEGATIVE = Range(0)

#: the kinds of value a key holds, with their type as the reference writes it
KIND_TYPES = {
    "number": "number",
    "integer": "integer",
    "boolean": "boolean",
    "string": "string",
    "choice": "string",  # one of `choices`, read into its enum member
    "speed": 'number or `"auto"`',  # a number, or "auto" (read as None)
    "vector": "[x, y] or [x, y, z]",  # one entry per axis; a 2-D default gains a 0 for y in 3-D
    "flags": "[bool, bool] or [bool, bool, bool]",
    "matrix": "[[a, b], [c, d]] (3 x 3 in 3-D)",
    "numbers": "array of numbers",  # `range` applies to each element
    "strings": "array of strings",
}


@dataclass(frozen=True)
class Key:
    """One key of a section."""

    name: str
    kind: str  # a key of KIND_TYPES
    default: Any  # the value as loaded (enum members, tuples), REQUIRED, or Derived
    meaning: str
    range: Range | None = None
    choices: tuple = ()  # allowed values, in the order messages and the reference list them
    note: str = ""  # conditions on other keys, checked by sphnb.case

    def __post_init__(self) -> None:
        assert self.kind in KIND_TYPES, self.kind

    @property
    def labels(self) -> tuple:
        """The choices as a case file writes them."""
        return tuple(getattr(c, "label", c) for c in self.choices)


# --------------------------------------------------------------------------
# The sections
# --------------------------------------------------------------------------

#: h / nearest spacing, whether given as smoothing.ratio or through smoothing.h
SMOOTHING_RATIO = Range(0.8, 3.0)
OUTPUT_FIELDS = ("x", "v", "rho", "p", "m", "kind", "id", "surface")
ALWAYS_WRITTEN_FIELDS = ("x", "id")
_ZERO_MATRIX = ((0.0, 0.0), (0.0, 0.0))
_NAME_RULE = "letters, digits, `_`, `-`; unique among probes and gauges"

#: every section's keys, in the order the reference lists them
SECTIONS: dict[str, tuple[Key, ...]] = {
    "case": (
        Key("name", "string", Derived("file stem"), "run name; names the output directory and run file",
            note="letters, digits, `_`, `.`, `-`"),
        Key("dimension", "integer", 2, "spatial dimension; in 3-D the vertical axis is z, and every vector "
            "and flag array has three entries", choices=(2, 3)),
        Key("description", "string", "", "free text, shown by `sphnb check`"),
    ),
    "tank": (
        Key("width", "number", REQUIRED, "tank width along x (m)", POSITIVE),
        Key("depth", "number", Derived("3-D: required"), "tank depth along y (m), 3-D only: the tank is "
            "[0, width] x [0, depth] x [0, height]", POSITIVE),
        Key("height", "number", REQUIRED, "tank height along the vertical axis (y in 2-D, z in 3-D) (m); the "
            "side walls reach this height", POSITIVE),
        Key("wall", "choice", WallModel.DUMMY, "wall model (see below)", choices=tuple(WallModel)),
        Key("layers", "integer", 0, "dummy-wall layers; 0 means ceil(2h / dw)", NON_NEGATIVE),
        Key("repulsive_spacing", "number", 0.0,
            "spacing of the repulsive boundary row (m); 0 means lattice.spacing / 2", NON_NEGATIVE),
        Key("repulsive_strength", "number", 0.0,
            "Lennard-Jones strength D (m^2/s^2); 0 means 5 |g| max(deepest block, height/2)", NON_NEGATIVE),
        Key("periodic", "flags", (False, False),
            "periodic in x and/or y (and z in 3-D): no wall across that axis, minimum-image neighbours (the period must "
            "hold at least 2.5 kernel supports)"),
        Key("free_slip", "boolean", True,
            "dummy walls: the pair states see v_i mirrored in the wall (free slip) instead of -v_i (no slip); "
            "with no slip the limited Riemann solver drags the Martin & Moyce column at the wall (see "
            "[validation](validation.md#dam-break)). Laminar viscosity keeps the no-slip image"),
        Key("outflow", "choice", Outflow.STOP,
            "a fluid particle that leaves the domain (over a side wall's top, or out of the grid, which "
            "reaches twice the tank's height): `stop` ends the run with a message naming it; `remove` takes "
            "it out and goes on, with the count and mass removed in every frame's attributes",
            choices=tuple(Outflow)),
        Key("contact_angle", "number", 0.0,
            "static contact angle of the liquid on every wall (degrees, measured through the liquid), for "
            "the continuum surface force: near a wall the surface normal turns towards it "
            "([method](method.md#surface-tension)); 0 leaves the walls without a contact-angle model "
            "(the colour function counts them as liquid)", Range(0, 180, hi_open=True),
            note="only with `physics.surface_tension_model = \"csf\"` and dummy walls"),
        Key("contact_angle_floor", "number", Derived("contact_angle"), "the floor's contact angle (degrees; 0: none)",
            Range(0, 180, hi_open=True)),
        Key("contact_angle_left", "number", Derived("contact_angle"), "the wall x = 0 (degrees)",
            Range(0, 180, hi_open=True)),
        Key("contact_angle_right", "number", Derived("contact_angle"), "the wall x = width (degrees)",
            Range(0, 180, hi_open=True)),
        Key("contact_angle_front", "number", Derived("contact_angle"), "3-D: the wall y = 0 (degrees)",
            Range(0, 180, hi_open=True)),
        Key("contact_angle_back", "number", Derived("contact_angle"), "3-D: the wall y = depth (degrees)",
            Range(0, 180, hi_open=True)),
    ),
    "lattice": (
        Key("kind", "choice", Derived('`"staggered"` (2-D), `"bcc"` (3-D)'),
            "2-D: `square`, one square lattice; `staggered`, two interleaved square lattices offset by half "
            "a spacing in x and y. 3-D: `cubic`, one simple cubic lattice; `bcc`, two interleaved cubic "
            "lattices offset by half a spacing on every axis (body-centred cubic)", choices=tuple(LatticeKind),
            note="`square`, `staggered` in 2-D; `cubic`, `bcc` in 3-D"),
        Key("spacing", "number", REQUIRED, "row and column spacing of each square (cubic) lattice (m)", POSITIVE),
        Key("perturbation", "number", 0.0,
            "random displacement of each fluid particle, uniform in +- this fraction of the nearest spacing "
            "per axis (stress tests)", Range(0, 0.5)),
        Key("seed", "integer", 0, "seed of that displacement", NON_NEGATIVE),
    ),
    "smoothing": (
        Key("h", "number", Derived("from `ratio`"), "absolute smoothing length (m)", POSITIVE,
            note=f"with {SMOOTHING_RATIO.condition('h/dx')}"),
        Key("ratio", "number", 1.3, "h = ratio x dx (nearest-neighbour spacing)", SMOOTHING_RATIO),
    ),
    "fluid": (
        Key("lower", "vector", REQUIRED, "lowest corner (m): a rectangle in 2-D, a cuboid in 3-D",
            note="inside the tank"),
        Key("upper", "vector", REQUIRED, "highest corner (m)", note="inside the tank, > lower"),
        Key("velocity", "vector", (0.0, 0.0), "initial velocity (m/s)"),
        Key("hydrostatic", "boolean", True,
            "start at the Tait fluid's equilibrium `rho(y) = rho0 (1 + (gamma-1)/gamma rho0 g (top - y)/B)^(1/(gamma-1))` "
            "when gravity points down; otherwise rho0"),
        Key("velocity_field", "choice", VelocityField.UNIFORM,
            "`linear`: velocity + velocity_gradient (x - block centre); `taylor-green`: u = -A cos kx sin ky, "
            "v = A sin kx cos ky, k = 2 pi / block width (2-D only)", choices=tuple(VelocityField)),
        Key("amplitude", "number", 0.0, "A of the Taylor-Green field (m/s)"),
        Key("velocity_gradient", "matrix", _ZERO_MATRIX, "G of the linear field"),
    ),
    "droplet": (
        Key("centre", "vector", REQUIRED, "centre (m) of the circle (2-D) or sphere (3-D)",
            note="whole body inside the tank"),
        Key("radius", "number", REQUIRED, "radius (m)", POSITIVE, note=">= lattice.spacing"),
        Key("velocity", "vector", (0.0, 0.0), "initial velocity (m/s)"),
        Key("velocity_gradient", "matrix", _ZERO_MATRIX,
            "v = velocity + G (x - centre); [[A, 0], [0, -A]] starts a mode-2 oscillation"),
        Key("mode", "integer", 0, "2-D: start the surface mode n >= 2 with the potential flow "
            "v = U (r/R)^(n-1) (cos (n-1) theta, -sin (n-1) theta) about the centre, added to the velocity; "
            "0: none", NON_NEGATIVE, note="2-D only; not 1"),
        Key("mode_speed", "number", 0.0, "U of the mode's flow: its speed at the surface (m/s)"),
    ),
    "probe": (
        Key("name", "string", REQUIRED, "names the stored values `probe.<name>.p`, `.u`, `.v`", note=_NAME_RULE),
        Key("point", "vector", REQUIRED, "where p and v are interpolated (Shepard-corrected)",
            note="inside the tank, up to twice its height"),
    ),
    "gauge": (
        Key("name", "string", REQUIRED, "names `gauge.<name>.height`", note=_NAME_RULE),
        Key("x", "number", REQUIRED, "the vertical line whose free-surface height is measured",
            note="0 to `tank.width`"),
        Key("y", "number", Derived("3-D: required"), "3-D only: the line's y, so it stands at (x, y)",
            note="0 to `tank.depth`"),
    ),
    "physics": (
        Key("rho0", "number", 1000.0, "reference density (kg/m^3)", POSITIVE),
        Key("gamma", "number", 7.0, "Tait exponent", Range(1, 10)),
        Key("c0", "speed", Derived('`"auto"`'), "reference sound speed (m/s)", POSITIVE),
        Key("gravity", "vector", (0.0, -9.81), "gravitational acceleration (m/s^2); [0, 0, -9.81] in 3-D"),
        Key("scheme", "choice", Scheme.RIEMANN_RECONSTRUCTED,
            "pair pressure and velocity (see [Method](method.md#pair-states))",
            choices=(Scheme.RIEMANN_RECONSTRUCTED, Scheme.RIEMANN_LIMITED, Scheme.RIEMANN, Scheme.CLASSIC)),
        Key("alpha", "number", 0.02, "Monaghan artificial viscosity, linear term", Range(0, 5)),
        Key("beta", "number", 0.0, "Monaghan artificial viscosity, quadratic term", Range(0, 10)),
        Key("viscosity", "number", 0.0, "dynamic viscosity mu (Pa s) for the Morris laminar term; 0 is off",
            NON_NEGATIVE),
        Key("xsph", "number", 0.5, "XSPH coefficient epsilon; 0 is off", Range(0, 1)),
        Key("shepard_interval", "integer", 30,
            "Shepard density re-initialisation every this many steps; 0 is off", NON_NEGATIVE),
        Key("surface_tension", "number", 0.0, "surface tension coefficient sigma (N/m); 0 is off", NON_NEGATIVE),
        Key("surface_tension_model", "choice", SurfaceTensionModel.CSF,
            "a continuum surface force consistent with the pressure force (colour gradient, curvature; it "
            "passes the [Laplace and mode-2 tests](validation.md#static-droplet-laplace)), or the paper's "
            "pair force", choices=tuple(SurfaceTensionModel)),
        Key("surface_tension_range", "number", 2.0,
            "range R of the pair force, in units of h. Pairs rest at R/3, where the force changes sign: "
            "at 0.43 to 0.61 nearest spacings a free body of pairwise fluid collapses into clumps (the paper's "
            "R = h rests at 0.61), at 0.75 and more it does not ([validation.md](validation.md#flat-slab-the-pairwise-models-surface-stress))",
            Range(0, 2, lo_open=True)),
        Key("surface_tension_calibration", "choice", Calibration.LATTICE,
            "how the pair strength s is derived from sigma", choices=tuple(Calibration)),
        Key("background_pressure", "number", 0.0,
            "constant added to the Tait pressure (Pa) for closed flows; refused where a free surface exists. "
            "With shifting on it hurts (Taylor-Green at 50 x 50: 17 % decay error with 5 kPa, 2.8 % without)",
            NON_NEGATIVE),
        Key("density_diffusion", "number", 0.0,
            "delta-SPH density diffusion coefficient delta; 0 is off. Continuity gains "
            "`delta h c0 sum_j V_j psi_ij . grad_i W_ij` with the hydrostatic part of the density difference "
            "removed (Molteni & Colagrossi 2009, Fourtakas et al. 2019)", Range(0, 1)),
        Key("declumping", "number", 1.0,
            "declumping strength A; 0 is off. Fluid particles closer than 0.75 dx drift apart with "
            "`-A h U sum_j [(W_ij/W(0.75 dx))^4 - 1] V_j grad_i W_ij` (capped at U), the anti-pairing part of "
            "delta-plus SPH's shifting restricted to pairs below the spacing, free surfaces and spray included: "
            "without it spray particles glue into pairs (the splash's smallest gap 0.008 dx)", Range(0, 50)),
        Key("shifting", "number", 0.0,
            "particle-shifting coefficient A; 0 is off. Particles drift with "
            "`-A h U sum_j [1 + 0.2 (W_ij/W(dx))^4] V_j grad_i W_ij` (U the reference speed; delta-plus SPH, "
            "Sun et al. 2017, corresponds to A = 4); near a free surface only along it, and not at all at it",
            Range(0, 50)),
        Key("kernel_correction", "boolean", True,
            "the pressure force along `(B_i + B_j)/2 grad_i W_ij`, B_i the inverse of the kernel's moment matrix "
            "`-sum_j V_j x_ij (x) grad_i W_ij`, blended to the identity towards a free surface; exact for a "
            "linear pressure (a pool at rest) on any lattice (Bonet & Lok 1999)"),
    ),
    "time": (
        Key("end", "number", REQUIRED, "end time (s)", POSITIVE),
        Key("cfl", "number", 0.6,
            "coefficient of the acoustic time-step limit; measured stable to 0.7 (dam break) and 0.8 (splash) with "
            "the Verlet integrator and the default scheme (0.8 and 0.9 with `riemann-limited`), 0.35 and 0.4 with "
            "the predictor-corrector and `riemann-limited` (use 0.3 there)",
            Range(0, 1, lo_open=True)),
        Key("dt", "number", 0.0,
            "fixed time step (s); 0 is adaptive. A fixed step above the stable step at the start is refused "
            "(exit 2)", NON_NEGATIVE),
        Key("max_steps", "integer", 0,
            "stop after this many steps, writing a final frame and checkpoint; 0 means no cap", NON_NEGATIVE),
        Key("integrator", "choice", Integrator.VERLET,
            "`predictor-corrector`: kick-drift-kick with one evaluation of all rates per step, the rates at a "
            "predicted state; `verlet`: Stormer-Verlet on density and velocity, a momentum pass at the half-step "
            "density and a continuity pass with the new velocity (two lighter passes per step; see "
            "[Method](method.md#integrator))", choices=tuple(Integrator)),
        Key("stepping", "choice", Stepping.SINGLE,
            "`single`: every term at every step; `dual`: dual-criteria stepping (Zhang, Rezavand & Hu 2020), "
            "the sort, the volume moments and the viscous, surface-tension, gravity and position-correction "
            "terms once per advective step, and only the pressure force (with artificial viscosity and "
            "repulsive walls) and the continuity equation at the acoustic sub-steps between (Verlet only; see "
            "[Method](method.md#dual-criteria-stepping))", choices=tuple(Stepping)),
        Key("advective_cfl", "number", 0.15,
            "with `stepping = \"dual\"`: the advective step is at most this times h over the largest speed, "
            "and no longer than the force, viscous, capillary and pair-stiffness limits; 0.25 (Zhang et al.'s, "
            "whose h is 1.3 spacings against the paper's 1.84) let the splash's particles come to 0.39 "
            "spacings at dx = 0.02 m", Range(0, 1, lo_open=True)),
    ),
    "output": (
        Key("directory", "string", Derived('`"runs/<name>"`'),
            "output directory, relative to the working directory; `--out` overrides it"),
        Key("times", "numbers", (), "frame times (s)", POSITIVE, note="<= time.end, strictly increasing"),
        Key("interval", "number", 0.0, "also write a frame at every multiple of this time (s); 0 is off",
            NON_NEGATIVE),
        Key("fields", "strings", OUTPUT_FIELDS,
            "per-particle datasets in each frame; " + " and ".join(f"`{f}`" for f in ALWAYS_WRITTEN_FIELDS)
            + " are always written", choices=OUTPUT_FIELDS),
        Key("energy", "boolean", True, "write the diagnostics (energies, mass, area, ...) as frame attributes"),
        Key("checkpoint_interval", "number", 0.0,
            "checkpoint at every multiple of this simulated time (s); 0 is off", NON_NEGATIVE),
        Key("checkpoint_minutes", "number", 10.0,
            "also checkpoint after this many minutes of wall-clock time; 0 is off", NON_NEGATIVE),
    ),
}

#: sections written as arrays of tables (``[[fluid]]``)
ARRAY_SECTIONS = frozenset({"fluid", "droplet", "probe", "gauge"})


def in_dimension(value: Any, kind: str, dim: int) -> Any:
    """A vector, flags or matrix default written for 2-D, in `dim` dimensions: the vertical
    axis stays last, so (0, -9.81) becomes (0, 0, -9.81) and a 2 x 2 matrix gains a zero row
    and column for y."""
    if dim == 2 or kind not in ("vector", "flags", "matrix"):
        return value
    axes = (0, None, 1)  # where x, y and z of the 3-D value come from in the 2-D one
    if kind == "matrix":
        return tuple(tuple(0.0 if a is None or b is None else value[a][b] for b in axes) for a in axes)
    fill = False if kind == "flags" else 0.0
    return tuple(fill if a is None else value[a] for a in axes)


def key(section: str, name: str) -> Key:
    """The schema entry of ``section.name``."""
    return next(k for k in SECTIONS[section] if k.name == name)


# --------------------------------------------------------------------------
# The reference tables
# --------------------------------------------------------------------------

REFERENCE_COLUMNS = ("key", "type", "default", "allowed", "meaning")


def _literal(value: Any) -> str:
    """A value as a case file writes it, for the reference."""
    if isinstance(value, bool):
        return str(value).lower()
    if hasattr(value, "label"):
        value = value.label
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_literal(v) for v in value) + "]"
    return number_text(value)


def default_text(k: Key) -> str:
    """The reference's default cell of a key."""
    if k.default is REQUIRED:
        return "required"
    if isinstance(k.default, Derived):
        return k.default.text
    if k.choices and k.kind == "strings" and tuple(k.default) == k.labels:
        return "all"
    return _literal(k.default)


def allowed_text(k: Key) -> str:
    """The reference's allowed cell of a key: its range or choices, then its note."""
    parts = []
    if k.range is not None:
        parts.append(("each " if k.kind == "numbers" else "") + k.range.text())
    if k.choices:
        parts.append(", ".join(_literal(c) for c in k.choices))
    if k.note:
        parts.append(k.note)
    return ", ".join(parts)


def reference_row(k: Key) -> tuple[str, ...]:
    """The reference's cells of a key, in REFERENCE_COLUMNS order."""
    return (f"`{k.name}`", KIND_TYPES[k.kind], default_text(k), allowed_text(k), k.meaning)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def reference_table(section: str) -> str:
    """The Markdown table of a section for docs/case-file.md ("Sections")."""
    rows = [REFERENCE_COLUMNS] + [reference_row(k) for k in SECTIONS[section]]
    lines = ["|" + "|".join(f" {_cell(c)} " if c else " " for c in row) + "|" for row in rows]
    lines.insert(1, "|" + "---|" * len(REFERENCE_COLUMNS))
    return "\n".join(lines)


if __name__ == "__main__":
    for name in SECTIONS:
        heading = f"[[{name}]]" if name in ARRAY_SECTIONS else f"[{name}]"
        print(f"### `{heading}`\n\n{reference_table(name)}\n")
