"""Stress and fault handling: an energy-growth monitor stops unstable runs,
file-system failures give one line and keep what was written, and no case file,
however mangled, gets past the loader with anything but a clean error."""
import errno
import tomllib
import traceback

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sphnb.case import CaseError, _dump_toml, parse_case
from sphnb.output import list_frames, load_checkpoint
from sphnb.scene import build_scene
from sphnb.schema import ARRAY_SECTIONS, SECTIONS

from conftest import CONFIGS
from test_cli import COARSE, SPLASH, assert_one_line_error, invoke

DAM_BREAK = str(CONFIGS / "validation" / "dam_break.toml")


def test_energy_growth_stops_the_run(tmp_path):
    """The classic scheme with the predictor-corrector at CFL 0.5 gains 9 % of its energy in
    the a/dx = 20 dam break without tripping any other check (benchmarks/stability.py); the
    monitor stops it, names the fastest particle and keeps the frames written before."""
    out = tmp_path / "run"
    r = invoke("run", DAM_BREAK, "--out", out, "-q", "--set", "lattice.spacing=0.0125", "--set",
               "physics.scheme=classic", "--set", "physics.alpha=0.1", "--set", "time.cfl=0.5",
               "--set", "time.integrator=predictor-corrector")
    line = assert_one_line_error(r, 3, "total energy grew by", "particle id", "frames kept")
    assert "step" in line and "t = " in line
    assert len(list_frames(out / "v_dam_break.h5")) > 1


def test_output_directory_that_is_a_file(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    r = invoke("run", SPLASH, *COARSE, "--out", blocker / "run", "--end-time", "0.01", "-q")
    assert_one_line_error(r, 2, str(blocker))


def test_full_disk_while_writing_a_frame_keeps_earlier_output(tmp_path, monkeypatch):
    """A frame write that fails with ENOSPC (a stubbed h5py) ends the run with one line;
    the frames before it and the last checkpoint still load, and the half-written
    frame is rolled back."""
    out = tmp_path / "run"
    real = h5py.Group.create_dataset
    calls = {"n": 0}

    def full_disk(self, name, *args, **kwargs):
        if self.name.startswith("/frames/") and self.name.endswith("000004"):
            calls["n"] += 1
            if calls["n"] == 3:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", full_disk)
    r = invoke("run", SPLASH, *COARSE, "--out", out, "--end-time", "0.05", "-q", "--set", "output.times=[]",
               "--set", "output.interval=0.01", "--set", "output.checkpoint_interval=0.02")
    assert_one_line_error(r, 2, "No space left on device")
    frames = list_frames(out / "splash.h5")
    assert [round(t, 6) for _, t, _ in frames] == [0.0, 0.01, 0.02, 0.03]  # frame 4 rolled back
    state, attrs = load_checkpoint(out / "checkpoint.h5")
    assert attrs["t"] == pytest.approx(0.02)


# ------------------------------------------------------------------ fuzzing the loader

CONFIG_FILES = sorted(p for p in CONFIGS.rglob("*.toml") if "sweeps" not in p.parts)  # case files, not sweeps
#: the edges of the float range, and integers beyond what a float or a 64-bit integer holds
EDGE_FLOATS = (1e308, -1e308, 5e-324, -5e-324, 1e-300, 2.2e-308, -0.0, 1e-320, 1e154, 1e-154)
EDGE_INTS = (2**63 - 1, -(2**63), 10**20, 10**400)
EDGES = st.sampled_from(EDGE_FLOATS + EDGE_INTS)
#: factors that make a tank, spacing or radius huge or tiny
EDGE_SCALES = st.sampled_from((1e308, 1e300, 1e154, 1e103, 1e-103, 1e-154, 1e-300, 1e-320))
VALUES = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=12), st.lists(st.floats(-5, 5, allow_nan=False), max_size=4),
    st.lists(st.lists(st.floats(-2, 2, allow_nan=False), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=2),
    EDGES, st.lists(EDGES, min_size=2, max_size=2), st.lists(st.lists(EDGES, min_size=2, max_size=2), max_size=2),
)
#: sphnb.schema kinds that hold numbers, with how an edge value is written for one
EDGE_TEXT = {
    "number": "{0}", "integer": "{0}", "speed": "{0}", "numbers": "[{0}]",
    "vector": "[{0}, {1}]", "matrix": "[[{0}, 0], [0, {1}]]",
}
NUMERIC_KEYS = [(section, k) for section, keys in SECTIONS.items() for k in keys if k.kind in EDGE_TEXT]
#: keys holding lengths: scaled together, they keep a case's geometry valid
LENGTH_KEYS = {"tank": ("width", "height", "repulsive_spacing"), "lattice": ("spacing",), "smoothing": ("h",),
               "fluid": ("lower", "upper"), "droplet": ("centre", "radius"), "probe": ("point",), "gauge": ("x",)}


def _paths(doc, prefix=()):
    for k, v in doc.items():
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for i, e in enumerate(v):
                yield from _paths(e, prefix + (k, i))
        else:
            yield prefix + (k,)


def _scale(value, factor):
    """A number, or each number of a list, times factor; anything else unchanged."""
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return value * factor
        except OverflowError:  # a huge integer drawn earlier, times 1e308: the largest float
            return float("inf") if (value > 0) == (factor > 0) else float("-inf")
    return value


def _scaled(doc, factor):
    """The document with every length (LENGTH_KEYS) times factor."""
    for section, names in LENGTH_KEYS.items():
        tables = doc.get(section, [])
        for table in tables if isinstance(tables, list) else [tables]:
            for name in set(names) & set(table):
                table[name] = _scale(table[name], factor)
    return doc


def _loads_cleanly(text, overrides=()):
    """parse_case gives a Case whose scene builds with finite values, or one of the two (the
    loader, or the scene's equilibrium start) gives a CaseError of one line."""
    try:
        case = parse_case(text, source="fuzz.toml", overrides=overrides)
        scene = build_scene(case)  # a case that validates must also build, or refuse its start
    except CaseError as err:
        msg = str(err)
        assert msg and "\n" not in msg and "Traceback" not in msg
        return False
    for name in ("x", "v", "rho", "m"):
        assert np.all(np.isfinite(getattr(scene, name))), name
    return True


def _dumped(doc):
    """The document as TOML, or None where TOML cannot hold it (a NaN key, a nested dict in a list...)."""
    try:
        return _dump_toml(doc)
    except (TypeError, ValueError):
        return None


def _checks_cleanly(path, overrides):
    """`sphnb check` succeeds, or exits with 2 and one line "sphnb: error: ...", never a traceback."""
    r = invoke("check", path, *[a for o in overrides for a in ("--set", o)])
    crash = "".join(traceback.format_exception(*r.exc_info)) if r.exit_code not in (0, 2) else ""
    assert r.exit_code in (0, 2), f"{overrides}: {r.output}{crash}"
    if r.exit_code == 0:
        assert "sphnb: error:" not in r.output and "Traceback" not in r.output, r.output
    else:
        assert_one_line_error(r, 2)


@st.composite
def edge_overrides(draw):
    """1 to 3 `--set` assignments giving a numeric key (sphnb.schema) an edge value."""
    assignments = []
    for _ in range(draw(st.integers(1, 3))):
        section, k = draw(st.sampled_from(NUMERIC_KEYS))
        value = EDGE_TEXT[k.kind].format(draw(EDGES), draw(EDGES))
        path = f"{section}.0" if section in ARRAY_SECTIONS else section
        assignments.append(f"{path}.{k.name}={value}")
    return assignments


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_shipped_configs_load_or_fail_cleanly(data):
    """Random mutations of every shipped config: a value replaced by a random or edge one of
    any type, scaled by a huge or tiny factor, a key removed, or a stray key added."""
    path = data.draw(st.sampled_from(CONFIG_FILES))
    doc = tomllib.loads(path.read_text())
    keys = list(_paths(doc))
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(keys))
        parent = doc
        for k in key[:-1]:
            parent = parent[k]
        action = data.draw(st.sampled_from(["replace", "scale", "delete", "add"]))
        if action == "replace":
            parent[key[-1]] = data.draw(VALUES)
        elif action == "scale" and key[-1] in parent:
            parent[key[-1]] = _scale(parent[key[-1]], data.draw(EDGE_SCALES))
        elif action == "delete":
            parent.pop(key[-1], None)
        else:
            parent[data.draw(st.text(min_size=1, max_size=8))] = data.draw(VALUES)
    text = _dumped(doc)
    if text is not None:  # else: nothing for the loader to see
        _loads_cleanly(text)


@settings(max_examples=150, deadline=None)
@given(path=st.sampled_from(CONFIG_FILES), exponent=st.integers(-323, 308))
def test_fuzz_scaled_shipped_configs_load_or_fail_cleanly(path, exponent):
    """Every length of a shipped config times 10^exponent: huge or tiny tanks, spacings and radii
    with a valid geometry."""
    text = _dumped(_scaled(tomllib.loads(path.read_text()), 10.0**exponent))
    if text is not None:
        _loads_cleanly(text)


@settings(max_examples=400, deadline=None)
@given(path=st.sampled_from(CONFIG_FILES), overrides=edge_overrides())
def test_fuzz_edge_overrides_of_shipped_configs_load_or_fail_cleanly(path, overrides):
    _loads_cleanly(path.read_text(), overrides)


@settings(max_examples=300, deadline=None)
@given(path=st.sampled_from(CONFIG_FILES), overrides=edge_overrides())
def test_fuzz_edge_overrides_through_sphnb_check_fail_cleanly(path, overrides):
    _checks_cleanly(path, overrides)


@pytest.mark.parametrize("overrides,words", [
    (["lattice.spacing=1e-300"], ["lattice.spacing", "particle area"]),
    (["physics.surface_tension=1e308"], ["cohesion pressure", "physics.surface_tension"]),
    (["time.cfl=1e-320"], ["steps", "time.cfl"]),
], ids=["spacing", "surface-tension", "cfl"])
def test_fuzz_found_edge_values_give_one_line(overrides, words):
    r = invoke("check", SPLASH, *[a for o in overrides for a in ("--set", o)])
    assert_one_line_error(r, 2, *words)


@pytest.mark.parametrize("factor,overrides", [
    (1e150, []),
    (1e100, ["physics.surface_tension_calibration=mean-field"]),
], ids=["capillary-limit", "mean-field-strength"])
def test_fuzz_found_scaled_splash_gives_one_line(tmp_path, factor, overrides):
    """The splash with every length times factor, through `sphnb check`: the fuzzing found
    OverflowError tracebacks from float powers in the capillary limit (h ** 3 beyond h = 5.6e102 m)
    and in the mean-field pair strength (n ** 2 R ** 4)."""
    case = tmp_path / "scaled.toml"
    case.write_text(_dump_toml(_scaled(tomllib.loads((CONFIGS / "splash.toml").read_text()), factor)))
    r = invoke("check", case, *[a for o in overrides for a in ("--set", o)])
    assert not isinstance(r.exception, OverflowError), r.exception
    _checks_cleanly(case, overrides)


@settings(max_examples=150, deadline=None)
@given(text=st.one_of(
    st.text(max_size=200),
    st.lists(st.tuples(st.sampled_from(["[tank]", "[lattice]", "[physics]", "[[fluid]]", "[time]", "[case]",
                                        "[output]", "[[droplet]]", "[smoothing]"]),
                       st.lists(st.tuples(st.sampled_from(["width", "height", "spacing", "end", "lower", "upper",
                                                           "name", "kind", "c0", "ratio", "centre", "radius"]),
                                          st.sampled_from(["1", "0", "-1", "2.0", "1e300", "nan", "inf", '"x"',
                                                           "[0.0, 0.0]", "[1.0, 1.0]", "[0.5]", "true", "{}",
                                                           "1e308", "5e-324", "1e-300", "-0.0",
                                                           "100000000000000000000"])),
                                max_size=5)),
             max_size=8).map(lambda secs: "\n".join(h + "\n" + "\n".join(f"{k} = {v}" for k, v in kv)
                                                     for h, kv in secs)),
))
def test_random_documents_load_or_fail_cleanly(text):
    _loads_cleanly(text)
