"""Tests for sphnb.case: parsing, defaults, round trip, overrides and error messages."""

import math
import re
import tomllib
from pathlib import Path

import pytest

from sphnb.case import (
    OUTPUT_FIELDS,
    Case,
    CaseError,
    apply_override,
    load_case,
    parse_case,
    reference_speed,
)
from sphnb.case import SCHEMA
from sphnb.options import Calibration, Integrator, LatticeKind, Scheme, WallModel
from sphnb.schema import ARRAY_SECTIONS, REFERENCE_COLUMNS, REQUIRED, SECTIONS, Derived, allowed_text, default_text
from sphnb.schema import key as schema_key
from sphnb.schema import reference_row

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

SPLASH = """\
[case]
name = "splash"
description = "A droplet falling into a pool"

[tank]
width = 2.0
height = 2.0

[lattice]
kind = "staggered"
spacing = 0.02

[smoothing]
h = 0.026021529

[[fluid]]
lower = [0.0, 0.0]
upper = [2.0, 1.0]

[[droplet]]
centre = [1.0, 1.84]
radius = 0.16

[time]
end = 3.5

[output]
times = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0, 2.5, 3.309427]
"""

SPLASH_C0 = 10.0 * math.sqrt(2.0 * 9.81 * 0.68)


@pytest.fixture
def splash_text():
    return SPLASH


def replace(text, old, new):
    """Edit the splash text, failing loudly if ``old`` is not in it."""
    assert old in text, old
    return text.replace(old, new, 1)


def raises(text, pattern, overrides=()):
    """Parse ``text``, expect a CaseError matching ``pattern``; return its one-line message."""
    with pytest.raises(CaseError, match=pattern) as info:
        parse_case(text, source="splash.toml", overrides=overrides)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("splash.toml: ")
    return message


# -- resolution ---------------------------------------------------------------


def test_defaults_filled(splash_text):
    case = parse_case(splash_text)
    assert case.name == "splash"
    assert case.dimension == 2
    assert case.tank.wall == WallModel.DUMMY
    assert case.tank.layers == 0
    assert case.lattice.kind == LatticeKind.STAGGERED
    assert case.h == pytest.approx(0.026021529)
    assert case.fluids[0].velocity == (0.0, 0.0)
    assert case.fluids[0].hydrostatic is True
    assert case.droplets[0].velocity == (0.0, 0.0)
    physics = case.physics
    assert (physics.rho0, physics.gamma, physics.gravity) == (1000.0, 7.0, (0.0, -9.81))
    assert physics.scheme == Scheme.RIEMANN_RECONSTRUCTED
    assert (physics.alpha, physics.beta, physics.viscosity, physics.xsph) == (0.02, 0.0, 0.0, 0.5)
    assert physics.shepard_interval == 30
    assert physics.surface_tension == 0.0
    assert physics.surface_tension_range == 2.0  # pairs rest at R/3: one spacing at h = 1.5 dx (no clumping)
    assert physics.surface_tension_calibration == Calibration.LATTICE
    assert (case.time.cfl, case.time.dt, case.time.max_steps) == (0.6, 0.0, 0)
    assert case.time.integrator == Integrator.VERLET
    assert case.output.directory == "runs/splash"
    assert case.output.fields == OUTPUT_FIELDS
    assert case.output.energy is True
    assert case.output.checkpoint_interval == 0.0
    assert case.output.checkpoint_minutes == 10.0
    assert len(case.output.times) == 12 and case.output.times[-1] == 3.309427
    assert isinstance(case.fluids, tuple) and isinstance(case.output.times, tuple)


def test_lattice_properties(splash_text):
    case = parse_case(splash_text)
    assert case.nearest_spacing == pytest.approx(0.02 / math.sqrt(2.0))
    assert case.particle_area == pytest.approx(0.02**2 / 2.0)
    assert case.gravity_magnitude == pytest.approx(9.81)
    square = parse_case(replace(splash_text, 'kind = "staggered"', 'kind = "square"').replace(
        "h = 0.026021529", "ratio = 1.3"))
    assert square.nearest_spacing == 0.02
    assert square.particle_area == pytest.approx(0.02**2)
    assert square.h == pytest.approx(1.3 * 0.02)


def test_default_ratio_and_name(splash_text):
    text = replace(splash_text, "[smoothing]\nh = 0.026021529\n", "")
    text = replace(text, 'name = "splash"\n', "")
    case = parse_case(text)
    assert case.h == pytest.approx(1.3 * 0.02 / math.sqrt(2.0))
    assert case.name == "case"
    assert case.output.directory == "runs/case"


def test_c0_auto(splash_text):
    case = parse_case(splash_text)
    assert case.physics.c0_auto is True
    assert case.reference_speed == pytest.approx(3.6527, abs=1e-4)
    assert reference_speed(case) == pytest.approx(SPLASH_C0 / 10.0)
    assert case.physics.c0 == pytest.approx(SPLASH_C0)


def test_c0_explicit_and_dam_break(splash_text):
    case = parse_case(splash_text, overrides=["physics.c0=50"])
    assert case.physics.c0 == 50.0 and case.physics.c0_auto is False
    # A block not spanning the tank is a dam-break front: 2 sqrt(g H).
    dam = parse_case(splash_text, overrides=["fluid.0.upper=[0.5, 1.0]"])
    assert dam.reference_speed == pytest.approx(2.0 * math.sqrt(9.81))


# (what is set, the refusal it gets): one-key changes the splash refuses
REFUSED_OVERRIDES = {
    "c0_auto_without_gravity_or_motion": (["physics.gravity=[0, 0]"],
        r"physics\.c0: cannot derive c0 automatically.*set physics\.c0"),
    "h_ratio_out_of_range": (["smoothing.h=0.1"],
        r"smoothing\.h = 0\.1 gives h / nearest spacing = 7\.07.*allowed 0\.8 to 3"),
    "droplet_outside_tank": (["droplet.0.centre=[1.0, 1.88]"],
        r"droplet\[0\] lies partly outside the tank: its top y .*= 2\.04 exceeds tank\.height"),
    "kernel_support_too_large": (["lattice.spacing=0.2", "smoothing.ratio=2.0", "droplet.0.radius=0.2",
                                  "tank.height=1.8", "tank.width=0.9", "fluid.0.upper=[0.9, 1.0]",
                                  "droplet.0.centre=[0.45, 1.5]"],
        r"kernel support 2h = .* is not smaller than half the smaller tank side"),
    "output_times_unsorted": (["output.times=[1.0, 0.5]"],
        r"output\.times\[1\] = 0\.5 is not after output\.times\[0\] = 1\.0: .*strictly increasing"),
    "output_times_after_end": (["output.times=[1.0, 4.0]"],
        r"output\.times\[1\] = 4\.0 is after time\.end = 3\.5"),
}


@pytest.mark.parametrize("name", REFUSED_OVERRIDES)
def test_a_refused_override(splash_text, name):
    overrides, pattern = REFUSED_OVERRIDES[name]
    raises(splash_text, pattern, overrides=overrides)


def test_round_trip(splash_text):
    case = parse_case(splash_text, overrides=["physics.scheme=classic", "output.fields=['rho']"])
    text = case.to_toml()
    again = parse_case(text, source="again.toml")
    assert again == case
    assert again.physics.c0 == case.physics.c0
    assert "[[fluid]]" in text and "[[droplet]]" in text
    assert "c0 = " in text and "h = " in text
    def body(toml):
        return [line for line in toml.splitlines() if not line.startswith("#")]

    assert body(again.to_toml()) == body(text)


def test_round_trip_escapes_strings(splash_text):
    text = replace(splash_text, 'description = "A droplet falling into a pool"',
                   'description = "quote \\" backslash \\\\ tab \\t newline \\n"')
    case = parse_case(text)
    assert parse_case(case.to_toml()) == case


def test_load_case_file(tmp_path, splash_text):
    path = tmp_path / "my-splash.toml"
    path.write_text(replace(splash_text, 'name = "splash"\n', ""), encoding="utf-8")
    case = load_case(path, overrides=["physics.alpha=0.05"])
    assert case.name == "my-splash"
    assert case.source == str(path)
    assert case.physics.alpha == 0.05


# -- overrides ----------------------------------------------------------------


def test_override_scalar(splash_text):
    case = parse_case(splash_text, overrides=["physics.alpha=0.01", "time.max_steps = 100"])
    assert case.physics.alpha == 0.01
    assert case.time.max_steps == 100


def test_override_string_fallback(splash_text):
    case = parse_case(splash_text, overrides=["physics.scheme=classic", "physics.c0=auto"])
    assert case.physics.scheme == Scheme.CLASSIC
    assert case.physics.c0_auto


def test_override_array_of_tables(splash_text):
    case = parse_case(splash_text, overrides=["droplet.0.radius=0.1", "droplet.0.velocity=[0, -1]"])
    assert case.droplets[0].radius == 0.1
    assert case.droplets[0].velocity == (0.0, -1.0)


def test_override_smoothing_replaces_other_key(splash_text):
    case = parse_case(splash_text, overrides=["smoothing.ratio=1.5"])
    assert case.h == pytest.approx(1.5 * 0.02 / math.sqrt(2.0))


def test_override_unknown_path(splash_text):
    message = raises(splash_text, r"--set.*unknown key 'alpah' in \[physics\] \(did you mean 'alpha'\?\)",
                     overrides=["physics.alpah=0.01"])
    assert "physics.alpah=0.01" in message
    raises(splash_text, r"--set.*unknown section \[phyiscs\] \(did you mean \[physics\]\?\)",
           overrides=["phyiscs.alpha=0.01"])
    raises(splash_text, r"--set.*there is no droplet\[5\]", overrides=["droplet.5.radius=0.1"])
    raises(splash_text, r"--set.*droplet\.0\.", overrides=["droplet.radius=0.1"])


def test_override_missing_equals():
    doc = {}
    with pytest.raises(CaseError, match=r"--set 'physics\.alpha'.*section\.key=value"):
        apply_override(doc, "physics.alpha", "splash.toml")


# -- bad input ----------------------------------------------------------------


def test_syntax_error(splash_text):
    text = replace(splash_text, "width = 2.0", "width = = 2.0")
    message = raises(text, r"TOML syntax error at line 6, column \d+: ")
    assert "(at line" not in message


def test_unknown_key_with_suggestion(splash_text):
    text = replace(splash_text, "[time]", "[physics]\nalpah = 0.1\n\n[time]")
    raises(text, r"unknown key 'alpah' in \[physics\] \(did you mean 'alpha'\?\)$")


def test_unknown_key_without_suggestion(splash_text):
    text = replace(splash_text, "[time]", "[physics]\nzzzz = 0.1\n\n[time]")
    message = raises(text, r"unknown key 'zzzz' in \[physics\]$")
    assert "did you mean" not in message


def test_unknown_key_in_array_table(splash_text):
    raises(replace(splash_text, "radius = 0.16", "radius = 0.16\nradus = 1"),
           r"unknown key 'radus' in droplet\[0\] \(did you mean 'radius'\?\)")


def test_unknown_section(splash_text):
    raises(splash_text + "\n[phsyics]\nalpha = 0.1\n", r"unknown section \[phsyics\] \(did you mean \[physics\]\?\)")


def test_wrong_type(splash_text):
    raises(splash_text, r"physics\.alpha: expected a number, got string 'x'", overrides=["physics.alpha='x'"])
    raises(splash_text, r"physics\.alpha: expected a number, got boolean true", overrides=["physics.alpha=true"])
    raises(splash_text, r"time\.max_steps: expected an integer, got float 10\.0", overrides=["time.max_steps=10.0"])
    raises(splash_text, r"fluid\[0\]\.lower: expected an array of 2 numbers", overrides=["fluid.0.lower=[0]"])


def test_out_of_range(splash_text):
    raises(splash_text, r"physics\.xsph = 2\.0 is out of range: allowed 0 <= xsph <= 1$",
           overrides=["physics.xsph=2.0"])
    raises(splash_text, r"time\.cfl = 0 is out of range: allowed 0 < cfl <= 1$", overrides=["time.cfl=0"])
    raises(splash_text, r"tank\.width = -1\.0 is out of range: allowed width > 0",
           overrides=["tank.width=-1.0"])


def test_bad_choice(splash_text):
    raises(splash_text,
           r"physics\.scheme = 'riemman' is not a valid choice: allowed 'riemann-reconstructed', "
           r"'riemann-limited', 'riemann' or 'classic' \(did you mean 'riemann'\?\)",
           overrides=["physics.scheme=riemman"])
    raises(splash_text, r"output\.fields\[1\] = 'rhoo' is not a known field.*'rho'",
           overrides=["output.fields=['x', 'rhoo']"])


def test_output_fields_always_include_x_and_id(splash_text):
    case = parse_case(splash_text, overrides=["output.fields=['rho', 'v']"])
    assert case.output.fields == ("x", "v", "rho", "id")
    raises(splash_text, r"output\.fields\[1\]: 'v' is listed twice", overrides=["output.fields=['v', 'v']"])


def test_missing_required(splash_text):
    raises(replace(splash_text, "width = 2.0\n", ""), r"missing required key tank\.width$")
    raises(replace(splash_text, "radius = 0.16\n", ""), r"missing required key droplet\[0\]\.radius$")


def test_both_h_and_ratio(splash_text):
    raises(replace(splash_text, "h = 0.026021529", "h = 0.026021529\nratio = 1.3"),
           r"smoothing: give either smoothing\.h or smoothing\.ratio, not both")


def test_droplet_overlapping_fluid(splash_text):
    message = raises(splash_text, r"droplet\[0\] overlaps fluid\[0\]",
                     overrides=["droplet.0.centre=[1.0, 1.11]"])
    assert "y = 0.95" in message and "block top y = 1" in message


def test_fluid_overlapping_fluid(splash_text):
    text = replace(splash_text, "[[droplet]]", "[[fluid]]\nlower = [1.5, 0.5]\nupper = [2.0, 1.5]\n\n[[droplet]]")
    raises(text, r"fluid\[1\] overlaps fluid\[0\] \(they share the region \[1\.5, 2\] x \[0\.5, 1\]\)")


def test_droplet_overlapping_droplet(splash_text):
    text = splash_text + "\n[[droplet]]\ncentre = [1.2, 1.7]\nradius = 0.1\n"
    raises(text, r"droplet\[1\] overlaps droplet\[0\]")


def test_spacing_larger_than_body(splash_text):
    raises(splash_text, r"droplet\[0\] is too small for the lattice: its radius 0\.01 is less than "
                        r"lattice\.spacing = 0\.02", overrides=["droplet.0.radius=0.01"])
    raises(splash_text, r"fluid\[0\] is too small for the lattice: its height 0\.03 is less than "
                        r"2 x lattice\.spacing = 0\.04", overrides=["fluid.0.upper=[2.0, 0.03]"])


def test_no_fluid(splash_text):
    text = replace(splash_text, "[[fluid]]\nlower = [0.0, 0.0]\nupper = [2.0, 1.0]\n", "")
    text = replace(text, "[[droplet]]\ncentre = [1.0, 1.84]\nradius = 0.16\n", "")
    raises(text, r"the case has no fluid: add a \[\[fluid\]\] block or a \[\[droplet\]\]")


def test_dimension_3_needs_a_depth_and_three_entries(splash_text):
    text = replace(splash_text, 'name = "splash"', 'name = "splash"\ndimension = 3')
    raises(text, r"missing required key tank\.depth: a 3-D tank")
    text = replace(replace(text, "height = 2.0", "height = 2.0\ndepth = 2.0"), 'kind = "staggered"', 'kind = "bcc"')
    raises(text, r"fluid\[0\]\.lower: expected an array of 3 numbers \[x, y, z\] in a 3-D case")
    raises(splash_text, r"tank\.depth = 1\.0: a 2-D case has no depth", overrides=["tank.depth=1.0"])


def test_3d_case_resolves_in_three_dimensions():
    case = load_case(CONFIGS / "splash3d.toml")
    assert case.dimension == 3 and case.vertical == 2
    assert case.tank.lengths == (2.0, 2.0, 2.0)
    assert case.lattice.kind.label == "bcc"
    assert case.nearest_spacing == pytest.approx(case.lattice.spacing * math.sqrt(3) / 2)
    assert case.particle_area == pytest.approx(case.lattice.spacing ** 3 / 2)
    assert case.physics.gravity == (0.0, 0.0, -9.81)  # the 2-D default, vertical last
    assert case.fluids[0].velocity == (0.0, 0.0, 0.0) and len(case.droplets[0].velocity_gradient) == 3
    assert case.tank.periodic == (False, False, False)
    assert parse_case(case.to_toml()) == case  # the round trip keeps depth and the gauges' y
    assert [g.line for g in case.gauges] == [(1.0, 1.0), (0.5, 1.0)]
    # the falling sphere's impact speed: sqrt(2 g (1.84 - 0.16 - 1.0))
    assert case.reference_speed == pytest.approx(math.sqrt(2 * 9.81 * 0.68), rel=1e-12)


@pytest.mark.parametrize("overrides,pattern", [
    (["lattice.kind=staggered"], r"lattice\.kind = 'staggered' is a 2-D lattice: a 3-D case takes 'bcc' or 'cubic'"),
    (["droplet.0.centre=[1.0, 1.9, 1.84]"], r"droplet\[0\] lies partly outside the tank: its back y = centre y "
                                            r"\+ radius = 2\.06 exceeds tank\.depth"),
    (["droplet.0.centre=[1.0, 1.0, 1.1]"], r"droplet\[0\] overlaps fluid\[0\] \(the sphere reaches down to z = 0\.94"),
    (["gauge.0.y=3.0"], r"gauge\[0\]\.y = 3\.0 lies outside the tank \(0 to 2 m\)"),
    (["probe.0.point=[1.0, 2.5, 0.5]"], r"probe\[0\]\.point = \[1\.0, 2\.5, 0\.5\] lies outside the tank"),
    (["fluid.0.velocity_field=taylor-green"], r"'taylor-green' is a 2-D field"),
    (["tank.periodic=[true, false]"], r"tank\.periodic: expected \[true\|false, true\|false, true\|false\]"),
    (["fluid.1.lower=[0.5, 0.5, 0.5]", "fluid.1.upper=[1.5, 1.5, 1.5]"],
     r"fluid\[1\] overlaps fluid\[0\] \(they share the region \[0\.5, 1\.5\] x \[0\.5, 1\.5\] x \[0\.5, 1\]\)"),
])
def test_3d_geometry_errors_name_the_axis(overrides, pattern):
    raises((CONFIGS / "splash3d.toml").read_text(), pattern, overrides=overrides)


def test_2d_case_refuses_3d_lattices_and_gauge_y(splash_text):
    raises(splash_text, r"lattice\.kind = 'bcc' is a 3-D lattice: a 2-D case takes 'staggered' or 'square'",
           overrides=["lattice.kind=bcc"])
    raises(splash_text, r"gauge\[0\]\.y = 1\.0: a 2-D gauge", overrides=["gauge.0.name=g", "gauge.0.x=1.0", "gauge.0.y=1.0"])


def test_nan_value(splash_text):
    raises(splash_text, r"physics\.gravity\[1\] = nan is not a finite number", overrides=["physics.gravity=[0, nan]"])
    raises(replace(splash_text, "end = 3.5", "end = inf"), r"time\.end = inf is not a finite number")


def test_bad_case_name(splash_text):
    raises(replace(splash_text, 'name = "splash"', 'name = "my splash"'), r"case\.name = 'my splash' is not valid")


def test_unreadable_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(CaseError, match=r"nope\.toml: cannot read case file: ") as info:
        load_case(missing)
    assert "\n" not in str(info.value)
    with pytest.raises(CaseError, match=r"cannot read case file"):
        load_case(tmp_path)


def test_case_is_frozen(splash_text):
    case = parse_case(splash_text)
    with pytest.raises(Exception):
        case.h = 1.0  # type: ignore[misc]
    assert isinstance(case, Case)


# -- the schema: defaults, ranges and choices in one place ----------------------

CASE_FILE_DOC = Path(__file__).resolve().parents[1] / "docs" / "case-file.md"
#: the schema's sections as the resolved case holds them (one entry of each array)
RESOLVED = {
    "case": lambda c: c, "tank": lambda c: c.tank, "lattice": lambda c: c.lattice,
    "fluid": lambda c: c.fluids[0], "droplet": lambda c: c.droplets[0], "physics": lambda c: c.physics,
    "time": lambda c: c.time, "output": lambda c: c.output,
}


def case_file_reference_tables():
    """The key tables of docs/case-file.md's "Sections", as {section: [row cells]}: a table
    belongs to the section named in backticks by the ### heading above it."""
    text = CASE_FILE_DOC.read_text(encoding="utf-8")
    reference = text.split("\n## Sections\n", 1)[1].split("\n## ", 1)[0]
    tables, section = {}, None
    for line in reference.splitlines():
        if line.startswith("### "):
            named = re.search(r"`\[\[?(\w+)\]\]?`", line)
            section = named[1] if named else None
        elif line.startswith("|") and section:
            cells = re.split(r"(?<!\\)\|", line)[1:-1]
            tables.setdefault(section, []).append([c.strip().replace("\\|", "|") for c in cells])
    return tables


def test_case_file_tables_match_the_schema():
    """Every case-file table of docs/case-file.md lists its section's keys, and its cells say what
    the schema says; regenerate a table with sphnb.schema.reference_table (python -m sphnb.schema)."""
    tables = case_file_reference_tables()
    assert set(tables) == set(SECTIONS)
    for section, (header, rule, *rows) in tables.items():
        assert tuple(header) == REFERENCE_COLUMNS and set("".join(rule)) == {"-"}, section
        documented = {row[0].strip("`"): row for row in rows}
        assert set(documented) == set(SCHEMA[section]), f"docs/case-file.md [{section}]: keys"
        for spec in SECTIONS[section]:
            for column, doc, schema in zip(REFERENCE_COLUMNS, documented[spec.name], reference_row(spec)):
                assert doc == schema, f"docs/case-file.md [{section}] {spec.name}, column {column}"


def test_reference_cells():
    assert default_text(schema_key("physics", "alpha")) == "0.02"
    assert default_text(schema_key("tank", "width")) == "required"
    assert default_text(schema_key("physics", "gravity")) == "[0, -9.81]"
    assert default_text(schema_key("output", "fields")) == "all"
    assert allowed_text(schema_key("time", "cfl")) == "> 0 and <= 1"
    assert allowed_text(schema_key("physics", "gamma")) == "1 to 10"
    assert allowed_text(schema_key("tank", "wall")) == '`"dummy"`, `"repulsive"`'
    assert allowed_text(schema_key("droplet", "radius")) == "> 0, >= lattice.spacing"


def test_loader_fills_the_schema_defaults(splash_text):
    case = parse_case(splash_text)
    given = tomllib.loads(splash_text)
    for section, resolve in RESOLVED.items():
        table = given.get(section, {})
        table = table[0] if isinstance(table, list) else table
        for spec in SECTIONS[section]:
            if spec.default is REQUIRED or isinstance(spec.default, Derived) or spec.name in table:
                continue
            assert getattr(resolve(case), spec.name) == spec.default, f"{section}.{spec.name}"


def _just_outside(spec):
    """A value just outside the key's range, below it where it has a lower bound."""
    bounds = spec.range
    if bounds.lo is not None:
        return bounds.lo if bounds.lo_open else bounds.lo - 1
    return bounds.hi if bounds.hi_open else bounds.hi + 1


RANGED = [(section, spec) for section, keys in SECTIONS.items() for spec in keys if spec.range is not None]


@pytest.mark.parametrize("section,spec", RANGED, ids=[f"{s}.{k.name}" for s, k in RANGED])
def test_ranges_come_from_the_schema(splash_text, section, spec):
    value = _just_outside(spec)
    path = f"{section}.0.{spec.name}" if section in ARRAY_SECTIONS else f"{section}.{spec.name}"
    written = f"[{value!r}]" if spec.kind == "numbers" else repr(value)
    shown = f"{section}[0].{spec.name}" if section in ARRAY_SECTIONS else f"{section}.{spec.name}"
    shown += "[0]" if spec.kind == "numbers" else ""
    expected = f"{shown} = {value!r} is out of range: allowed {spec.range.condition(spec.name)}"
    assert raises(splash_text, re.escape(expected), overrides=[f"{path}={written}"]).endswith(expected)


CHOICES = [(section, spec) for section, keys in SECTIONS.items() for spec in keys if spec.kind == "choice"]


@pytest.mark.parametrize("section,spec", CHOICES, ids=[f"{s}.{k.name}" for s, k in CHOICES])
def test_choices_come_from_the_schema(splash_text, section, spec):
    path = f"{section}.0.{spec.name}" if section in ARRAY_SECTIONS else f"{section}.{spec.name}"
    labels = " or ".join([", ".join(repr(label) for label in spec.labels[:-1]), repr(spec.labels[-1])])
    raises(splash_text, re.escape(f"is not a valid choice: allowed {labels}"), overrides=[f"{path}=bogus"])
    for member in spec.choices:
        if getattr(member, "dimension", 2) != 2:  # a 3-D lattice: tests for 3-D cases cover it
            continue
        case = parse_case(splash_text, overrides=[f"{path}={member.label}"])
        assert getattr(RESOLVED[section](case), spec.name) is member


# -- derived quantities at the edges of the float range --------------------------


@pytest.mark.parametrize("overrides,pattern", [
    (["lattice.spacing=1e-300"], r"lattice\.spacing = 1e-300 gives a particle area of 0 m\^2"),
    (["lattice.spacing=1e200"], r"lattice\.spacing = 1e\+200 gives a particle area of inf m\^2"),
    (["tank.layers=4611686018427387904"], r"about [\d.]+e\+\d+ wall particles .*: lower tank\.layers$"),
    (["tank.wall=repulsive", "tank.repulsive_spacing=1e-300"], r"wall particles .*tank\.repulsive_spacing"),
    (["tank.layers=100000000000000000000"], r"tank\.layers = 100000000000000000000 does not fit in a 64-bit"),
    ([f"physics.alpha={10**400}"], r"physics\.alpha = 1000.* is too large for a floating-point number"),
    (["droplet.0.velocity=[1e308, 1e308]"], r"droplet\[0\]: its reference speed .* is inf"),
    (["physics.gravity=[0, -1e308]"], r"reference speed .* is inf"),
    (["physics.c0=1e-300"], r"Tait stiffness B = .* = 0 Pa .*physics\.c0 = 1e-300"),
    (["physics.c0=1e300"], r"Tait stiffness B = .* = inf Pa"),
    (["physics.rho0=1e-305"], r"physics\.rho0 = 1e-305 and lattice\.spacing = 0\.02 give a particle mass"),
    (["physics.c0=1", "physics.rho0=1e10", "physics.gravity=[0, -1e300]"],
     r"fluid\[0\]: its hydrostatic density at the bottom is inf"),
], ids=["area-0", "area-inf", "layers", "repulsive-spacing", "int64", "huge-int", "droplet-speed", "gravity",
        "stiffness-0", "stiffness-inf", "mass", "hydrostatic"])
def test_unusable_derived_quantities_are_refused(splash_text, overrides, pattern):
    text = replace(splash_text, "h = 0.026021529", "ratio = 1.84")
    raises(text, pattern, overrides=overrides)


def test_taylor_green_pressure_below_the_stiffness():
    tg = load_case(CONFIGS / "validation" / "taylor_green.toml")
    assert tg.fluids[0].amplitude == 1.0
    for amplitude in ("10.0", "1e200"):
        with pytest.raises(CaseError, match=r"fluid\[0\]\.amplitude = .*not below the Tait stiffness"):
            load_case(CONFIGS / "validation" / "taylor_green.toml", overrides=[f"fluid.0.amplitude={amplitude}"])


def test_a_surface_tension_the_start_cannot_hold_is_refused(splash_text):
    """A droplet starts at the Tait density of its Laplace pressure (plus the pairwise cohesion):
    a sigma that needs a density beyond the run's sane bounds, or no finite one, is refused in
    one line when the scene is built (hypothesis found 1e308 building a scene with rho = inf)."""
    from sphnb.scene import build_scene

    def refused(pattern, overrides):
        case = parse_case(splash_text, source="splash.toml", overrides=overrides)
        with pytest.raises(CaseError, match=pattern) as info:
            build_scene(case)
        assert "\n" not in str(info.value) and str(info.value).startswith("splash.toml: ")

    refused(r"cohesion pressure \(from physics\.surface_tension = 1e\+308\) is inf Pa.*"
            r"outside the run's sane bounds 0\.7 to 1\.5 rho0", ["physics.surface_tension=1e308",
                                                                  "physics.surface_tension_model=pairwise"])
    refused(r"droplet\[0\]: its equilibrium start pressure .* is 6\.25e\+06 Pa, which needs rho = 1653\.49",
            ["physics.surface_tension=1e6", "physics.surface_tension_model=csf"])


def test_a_mode_two_start_is_the_linear_velocity_field():
    """droplet.mode = 2 with surface speed U starts the flow G (x - centre), G = [[U/R, 0], [0, -U/R]],
    that velocity_gradient gives; mode 3 has speed U all round the surface; mode 1 and a 3-D
    mode are refused."""
    import numpy as np

    from conftest import case_from
    from sphnb.scene import build_scene

    base = ["physics.surface_tension=10"]
    by_mode = build_scene(case_from("validation/oscillating_droplet", *base, "droplet.0.velocity_gradient=[[0,0],[0,0]]",
                                    "droplet.0.mode=2", "droplet.0.mode_speed=0.05"))
    linear = build_scene(case_from("validation/oscillating_droplet", *base,
                                   "droplet.0.velocity_gradient=[[0.5,0],[0,-0.5]]"))
    assert np.allclose(by_mode.v, linear.v, rtol=0, atol=1e-15)
    three = build_scene(case_from("validation/oscillating_droplet", *base, "droplet.0.velocity_gradient=[[0,0],[0,0]]",
                                  "droplet.0.mode=3", "droplet.0.mode_speed=0.2"))
    r = np.linalg.norm(three.x - np.array([0.3, 0.3]), axis=1)
    outer = r > 0.1 - 0.006
    assert np.allclose(np.linalg.norm(three.v[outer], axis=1), 0.2 * (r[outer] / 0.1) ** 2)
    with pytest.raises(CaseError, match=r"droplet\[0\]\.mode = 1"):
        case_from("validation/oscillating_droplet", "droplet.0.mode=1")
