"""Stress and fault handling (issue 5): an energy-growth monitor stops unstable runs,
file-system failures give one line and keep what was written, and no case file,
however mangled, gets past the loader with anything but a clean error."""
import errno
import math
import tomllib

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sphnb.case import CaseError, parse_case
from sphnb.output import list_frames, load_checkpoint
from sphnb.scene import build_scene

from conftest import CONFIGS
from test_cli import COARSE, SPLASH, assert_one_line_error, invoke

DAM_BREAK = str(CONFIGS / "validation" / "dam_break.toml")


def test_energy_growth_stops_the_run(tmp_path):
    """The classic scheme at CFL 0.5 gains 9 % of its energy in the a/dx = 20 dam break
    without tripping any other check (benchmarks/stability.py); the monitor stops it,
    names the fastest particle and keeps the frames written before."""
    out = tmp_path / "run"
    r = invoke("run", DAM_BREAK, "--out", out, "-q", "--set", "lattice.spacing=0.0125", "--set",
               "physics.scheme=classic", "--set", "physics.alpha=0.1", "--set", "time.cfl=0.5")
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

CONFIG_FILES = sorted(CONFIGS.rglob("*.toml"))
VALUES = st.one_of(
    st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=12), st.lists(st.floats(-5, 5, allow_nan=False), max_size=4),
    st.lists(st.lists(st.floats(-2, 2, allow_nan=False), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=2),
)


def _paths(doc, prefix=()):
    for k, v in doc.items():
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for i, e in enumerate(v):
                yield from _paths(e, prefix + (k, i))
        else:
            yield prefix + (k,)


def _toml(doc):
    from sphnb.case import _dump_toml

    return _dump_toml(doc)


def _loads_cleanly(text):
    """parse_case gives a Case whose scene builds, or a CaseError of one line."""
    try:
        case = parse_case(text, source="fuzz.toml")
    except CaseError as err:
        msg = str(err)
        assert msg and "\n" not in msg and "Traceback" not in msg
        return False
    build_scene(case)  # a case that validates must also build
    return True


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_shipped_configs_load_or_fail_cleanly(data):
    """Random mutations of every shipped config: a value replaced by a random one of any
    type, a key removed, or a stray key added."""
    path = data.draw(st.sampled_from(CONFIG_FILES))
    doc = tomllib.loads(path.read_text())
    keys = list(_paths(doc))
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(keys))
        parent = doc
        for k in key[:-1]:
            parent = parent[k]
        action = data.draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[key[-1]] = data.draw(VALUES)
        elif action == "delete":
            parent.pop(key[-1], None)
        else:
            parent[data.draw(st.text(min_size=1, max_size=8))] = data.draw(VALUES)
    try:
        text = _toml(doc)
    except (TypeError, ValueError):
        return  # not representable in TOML: nothing for the loader to see
    _loads_cleanly(text)


@settings(max_examples=150, deadline=None)
@given(text=st.one_of(
    st.text(max_size=200),
    st.lists(st.tuples(st.sampled_from(["[tank]", "[lattice]", "[physics]", "[[fluid]]", "[time]", "[case]",
                                        "[output]", "[[droplet]]", "[smoothing]"]),
                       st.lists(st.tuples(st.sampled_from(["width", "height", "spacing", "end", "lower", "upper",
                                                           "name", "kind", "c0", "ratio", "centre", "radius"]),
                                          st.sampled_from(["1", "0", "-1", "2.0", "1e300", "nan", "inf", '"x"',
                                                           "[0.0, 0.0]", "[1.0, 1.0]", "[0.5]", "true", "{}"])),
                                max_size=5)),
             max_size=8).map(lambda secs: "\n".join(h + "\n" + "\n".join(f"{k} = {v}" for k, v in kv)
                                                     for h, kv in secs)),
))
def test_random_documents_load_or_fail_cleanly(text):
    _loads_cleanly(text)
