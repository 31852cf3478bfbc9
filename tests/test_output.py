"""Tests for sphnb.output: run files, XDMF index and atomic, verified checkpoints."""
import errno
import os
import random
import signal
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from sphnb import output
from sphnb.output import (
    CheckpointError,
    OutputError,
    RunFile,
    list_frames,
    load_checkpoint,
    read_frame,
    read_run_attrs,
    save_checkpoint,
    stale_temporaries,
    write_xdmf,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
CASE_TOML = '[case]\nname = "dam"\n[time]\nend = 1.0\n'


def assert_one_line_from(exc_info, path):
    message = str(exc_info.value)
    assert message.startswith(str(path)), message
    assert "\n" not in message, message
    return message


def particle_arrays(n, dim, seed=0, with_v=True):
    rng = np.random.default_rng(seed)
    arrays = {
        "x": rng.random((n, dim)),
        "rho": 1000.0 + rng.random(n),
        "p": rng.standard_normal(n),
        "m": np.full(n, 0.01),
        "kind": rng.integers(0, 3, n).astype(np.int8),
        "id": np.arange(n, dtype=np.int64) * 2 + 5,
    }
    if with_v:
        arrays["v"] = rng.standard_normal((n, dim))
    return arrays


def write_run(path, times, dim=2, n=7):
    with RunFile.create(path, case_toml=CASE_TOML, dim=dim,
                        attrs={"sphnb_version": "0.1.0", "threads": 4}) as run:
        for i, t in enumerate(times):
            run.write_frame(t=t, step=10 * i, arrays=particle_arrays(n, dim, seed=i),
                            attrs={"kinetic_energy": 0.5 * i, "mass": 1.0})
    return path


# ----------------------------------------------------------------------------- run file


def test_run_file_round_trip(tmp_path):
    path = tmp_path / "run.h5"
    times = [0.0, 0.1, 0.25]
    with RunFile.create(path, case_toml=CASE_TOML, dim=2,
                        attrs={"sphnb_version": "0.1.0", "numpy_version": np.__version__,
                               "threads": 4, "debug": False}) as run:
        assert run.n_frames == 0 and run.path == path
        names = [run.write_frame(t=t, step=3 * i, arrays=particle_arrays(5, 2, seed=i),
                                 attrs={"kinetic_energy": 1.5 * i, "fluid_area": np.float32(2.0)})
                 for i, t in enumerate(times)]
        assert run.n_frames == 3
    assert run.closed
    assert names == ["000000", "000001", "000002"]

    attrs = read_run_attrs(path)
    assert attrs["format"] == "sphnb-run" and attrs["format_version"] == 1
    assert attrs["case_toml"] == CASE_TOML
    assert attrs["dimension"] == 2 and attrs["threads"] == 4 and attrs["debug"] is False
    assert attrs["sphnb_version"] == "0.1.0"

    assert list_frames(path) == [("000000", 0.0, 0), ("000001", 0.1, 3), ("000002", 0.25, 6)]
    for i in range(3):
        expected = particle_arrays(5, 2, seed=i)
        for frame in (read_frame(path, i), read_frame(path, f"{i:06d}")):
            assert frame["attrs"] == {"t": times[i], "step": 3 * i,
                                      "kinetic_energy": 1.5 * i, "fluid_area": 2.0}
            assert set(frame) == set(expected) | {"attrs"}
            for key, arr in expected.items():
                assert frame[key].dtype == output.FRAME_FIELDS[key]
                np.testing.assert_array_equal(frame[key], arr)
    assert read_frame(path, -1)["attrs"]["t"] == 0.25


def test_write_frame_casts_stored_dtypes(tmp_path):
    path = tmp_path / "run.h5"
    with RunFile.create(path, case_toml="", dim=2, attrs={}) as run:
        run.write_frame(t=0, step=0, arrays={"x": np.zeros((3, 2), np.float32),
                                             "kind": np.array([0, 1, 2]), "id": np.array([1, 2, 3], np.int32)})
    frame = read_frame(path, 0)
    assert frame["x"].dtype == np.float64 and frame["kind"].dtype == np.int8
    assert frame["id"].dtype == np.int64


@pytest.mark.parametrize("arrays, fragment", [
    ({"rho": np.ones(3)}, "'x' are required"),
    ({"x": np.zeros((3, 2)), "vel": np.zeros((3, 2))}, "unknown arrays"),
    ({"x": np.zeros((3, 3))}, "shape"),
    ({"x": np.zeros((3, 2)), "rho": np.ones(4)}, "shape"),
    ({"x": np.zeros((3, 2)), "id": np.array([0, 2, 1])}, "increasing 'id'"),
    ({"x": np.zeros((3, 2)), "kind": np.array([0.5, 1.0, 2.0])}, "cannot be stored"),
])
def test_write_frame_rejects_bad_arrays(tmp_path, arrays, fragment):
    path = tmp_path / "run.h5"
    with RunFile.create(path, case_toml="", dim=2, attrs={}) as run:
        with pytest.raises(OutputError) as exc_info:
            run.write_frame(t=0.0, step=0, arrays=arrays)
        assert fragment in assert_one_line_from(exc_info, path)
        assert run.n_frames == 0
        assert run.write_frame(t=0.0, step=0, arrays={"x": np.zeros((3, 2))}) == "000000"


def test_write_frame_rejects_time_going_backwards_and_closed_file(tmp_path):
    path = tmp_path / "run.h5"
    run = RunFile.create(path, case_toml="", dim=2, attrs={})
    run.write_frame(t=1.0, step=1, arrays={"x": np.zeros((1, 2))})
    with pytest.raises(OutputError):
        run.write_frame(t=0.5, step=2, arrays={"x": np.zeros((1, 2))})
    run.close()
    with pytest.raises(OutputError) as exc_info:
        run.write_frame(t=2.0, step=3, arrays={"x": np.zeros((1, 2))})
    assert "closed" in assert_one_line_from(exc_info, path)


def test_create_refusals(tmp_path):
    path = tmp_path / "missing_dir" / "run.h5"
    with pytest.raises(OutputError) as exc_info:
        RunFile.create(path, case_toml="", dim=2, attrs={})
    assert "cannot create run file" in assert_one_line_from(exc_info, path)
    with pytest.raises(OutputError):
        RunFile.create(tmp_path / "run.h5", case_toml="", dim=2, attrs={"format": "x"})
    with pytest.raises(OutputError):
        RunFile.create(tmp_path / "run.h5", case_toml="", dim=2, attrs={"dimension": 3})


def test_create_truncates_existing_run(tmp_path):
    path = write_run(tmp_path / "run.h5", [0.0, 0.1])
    RunFile.create(path, case_toml="", dim=2, attrs={}).close()
    assert list_frames(path) == []


def test_open_append_drops_later_frames(tmp_path):
    path = write_run(tmp_path / "run.h5", [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    with RunFile.open_append(path, after_time=0.2) as run:
        assert run.n_frames == 3 and run.dim == 2
        assert run.write_frame(t=0.25, step=99, arrays=particle_arrays(7, 2, seed=42)) == "000003"
        assert run.write_frame(t=0.35, step=100, arrays=particle_arrays(7, 2, seed=43)) == "000004"
    assert list_frames(path) == [("000000", 0.0, 0), ("000001", 0.1, 10), ("000002", 0.2, 20),
                                 ("000003", 0.25, 99), ("000004", 0.35, 100)]
    np.testing.assert_array_equal(read_frame(path, 3)["x"], particle_arrays(7, 2, seed=42)["x"])
    assert read_run_attrs(path)["case_toml"] == CASE_TOML
    grids = parse_xdmf(path.with_suffix(".xdmf"))
    assert [float(g.find("Time").get("Value")) for g in grids] == [0.0, 0.1, 0.2, 0.25, 0.35]


def test_open_append_keeps_everything_up_to_after_time(tmp_path):
    path = write_run(tmp_path / "run.h5", [0.0, 0.1, 0.2])
    with RunFile.open_append(path, after_time=0.2 - 1e-13) as run:
        assert run.n_frames == 3
    with RunFile.open_append(path, after_time=-1.0) as run:
        assert run.n_frames == 0
        assert run.write_frame(t=0.0, step=0, arrays={"x": np.zeros((2, 2))}) == "000000"
    assert [name for name, _, _ in list_frames(path)] == ["000000"]


def test_open_append_and_readers_refuse_bad_files(tmp_path):
    missing = tmp_path / "missing.h5"
    not_hdf5 = tmp_path / "notes.h5"
    not_hdf5.write_text("hello")
    checkpoint = tmp_path / "state.h5"
    save_checkpoint(checkpoint, {"x": np.zeros(3)}, {"t": 0.0})
    for path in (missing, not_hdf5, checkpoint):
        with pytest.raises(OutputError) as exc_info:
            RunFile.open_append(path, after_time=0.0)
        assert_one_line_from(exc_info, path)
        for reader in (list_frames, read_run_attrs, write_xdmf):
            with pytest.raises(OutputError):
                reader(path)
    run = write_run(tmp_path / "run.h5", [0.0])
    with pytest.raises(OutputError):
        read_frame(run, 5)
    with pytest.raises(OutputError):
        read_frame(run, "000007")


def test_frame_that_fails_half_way_is_rolled_back(tmp_path, monkeypatch):
    """ENOSPC part-way through a frame: one line, the frame is gone from the file and the
    index, the earlier frames are intact and the next frame takes the free name."""
    path = write_run(tmp_path / "run.h5", [0.0, 0.1])
    real_create_dataset = h5py.Group.create_dataset
    calls = []

    def full_disk(self, name, *args, **kwargs):
        if self.name == "/frames/000002":
            calls.append(name)
            if len(calls) == 3:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_create_dataset(self, name, *args, **kwargs)

    with RunFile.open_append(path, after_time=1.0) as run:
        monkeypatch.setattr(h5py.Group, "create_dataset", full_disk)
        with pytest.raises(OutputError) as exc_info:
            run.write_frame(t=0.2, step=20, arrays=particle_arrays(7, 2, seed=2))
        monkeypatch.undo()
        message = assert_one_line_from(exc_info, path)
        assert "cannot write frame 000002" in message and "No space left on device" in message
        assert run.n_frames == 2
        assert [name for name, _, _ in list_frames(path)] == ["000000", "000001"]
        assert len(parse_xdmf(path.with_suffix(".xdmf"))) == 2
        with h5py.File(path, "r") as h5file:
            assert list(h5file["frames"]) == ["000000", "000001"]
        np.testing.assert_array_equal(read_frame(path, 1)["x"], particle_arrays(7, 2, seed=1)["x"])
        assert run.write_frame(t=0.2, step=20, arrays=particle_arrays(7, 2, seed=3)) == "000002"
    np.testing.assert_array_equal(read_frame(path, 2)["x"], particle_arrays(7, 2, seed=3)["x"])
    assert [t for _, t, _ in list_frames(path)] == [0.0, 0.1, 0.2]
    assert len(parse_xdmf(path.with_suffix(".xdmf"))) == 3
    assert not stale_temporaries(tmp_path)


# ----------------------------------------------------------------------------- XDMF


def parse_xdmf(xdmf_path):
    root = ET.parse(xdmf_path).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "2.0"
    collection = root.find("Domain/Grid")
    assert collection.get("GridType") == "Collection"
    assert collection.get("CollectionType") == "Temporal"
    grids = collection.findall("Grid")
    assert all(g.get("GridType") == "Uniform" for g in grids)
    return grids


def check_hdf_items(grid, xdmf_path, h5_path):
    """Every HDF DataItem references an existing dataset with matching shape and type."""
    items = [item for item in grid.iter("DataItem") if item.get("Format") == "HDF"]
    with h5py.File(h5_path, "r") as h5file:
        for item in items:
            file_name, dataset_path = item.text.strip().split(":", 1)
            assert not Path(file_name).is_absolute()
            assert (xdmf_path.parent / file_name).resolve() == h5_path.resolve()
            assert dataset_path in h5file, dataset_path
            dataset = h5file[dataset_path]
            assert tuple(int(s) for s in item.get("Dimensions").split()) == dataset.shape
            expected = {"f8": ("Float", "8"), "i1": ("Char", "1"), "i8": ("Int", "8")}
            assert (item.get("NumberType"), item.get("Precision")) == expected[dataset.dtype.str[1:]]
    return items


def test_xdmf_2d_references_every_frame(tmp_path):
    path = tmp_path / "run.h5"
    times = [0.0, 0.125, 0.3]
    sizes = [4, 6, 9]
    with RunFile.create(path, case_toml="", dim=2, attrs={}) as run:
        for i, (t, n) in enumerate(zip(times, sizes)):
            run.write_frame(t=t, step=i, arrays=particle_arrays(n, 2, seed=i))
            # the index is current after every frame, not only at close
            assert len(parse_xdmf(path.with_suffix(".xdmf"))) == i + 1
    xdmf_path = path.with_suffix(".xdmf")
    grids = parse_xdmf(xdmf_path)
    assert len(grids) == 3
    for grid, t, n, name in zip(grids, times, sizes, ["000000", "000001", "000002"]):
        assert float(grid.find("Time").get("Value")) == t
        topology = grid.find("Topology")
        assert topology.get("TopologyType") == "Polyvertex"
        assert topology.get("NumberOfElements") == str(n)
        geometry = grid.find("Geometry")
        assert geometry.get("GeometryType") == "XY"
        assert geometry.find("DataItem").text.strip() == f"run.h5:/frames/{name}/x"
        attributes = {a.get("Name"): a for a in grid.findall("Attribute")}
        assert set(attributes) == {"vx", "vy", "rho", "p", "m", "kind", "id"}
        assert all(a.get("Center") == "Node" and a.get("AttributeType") == "Scalar"
                   for a in attributes.values())
        for column, label in enumerate(("vx", "vy")):
            slab = attributes[label].find("DataItem")
            assert slab.get("ItemType") == "HyperSlab"
            assert slab.get("Dimensions") == f"{n} 1"
            selection, source = slab.findall("DataItem")
            assert [int(s) for s in selection.text.split()] == [0, column, 1, 1, n, 1]
            assert source.text.strip() == f"run.h5:/frames/{name}/v"
        items = check_hdf_items(grid, xdmf_path, path)
        assert len(items) == 1 + 2 + 5
    assert not stale_temporaries(tmp_path)


def test_xdmf_3d_uses_vector_velocity(tmp_path):
    path = write_run(tmp_path / "run3.h5", [0.0, 0.5], dim=3, n=4)
    xdmf_path = path.with_suffix(".xdmf")
    for grid in parse_xdmf(xdmf_path):
        assert grid.find("Geometry").get("GeometryType") == "XYZ"
        velocity = [a for a in grid.findall("Attribute") if a.get("Name") == "v"]
        assert len(velocity) == 1 and velocity[0].get("AttributeType") == "Vector"
        assert velocity[0].find("DataItem").get("Dimensions") == "4 3"
        check_hdf_items(grid, xdmf_path, path)


def test_write_xdmf_elsewhere_uses_relative_path(tmp_path):
    path = write_run(tmp_path / "run.h5", [0.0, 0.1])
    path.with_suffix(".xdmf").unlink()
    (tmp_path / "views").mkdir()
    xdmf_path = write_xdmf(path, tmp_path / "views" / "run.xdmf")
    grids = parse_xdmf(xdmf_path)
    assert len(grids) == 2
    assert grids[0].find("Geometry/DataItem").text.strip() == "../run.h5:/frames/000000/x"
    for grid in grids:
        check_hdf_items(grid, xdmf_path, path)
    assert write_xdmf(path) == path.with_suffix(".xdmf")
    assert len(parse_xdmf(path.with_suffix(".xdmf"))) == 2


# ----------------------------------------------------------------------------- checkpoints


def checkpoint_content(seed=0):
    rng = np.random.default_rng(seed)
    arrays = {
        "x": rng.random((50, 2)),
        "v": rng.standard_normal((50, 2)).astype(np.float32),
        "kind": rng.integers(0, 3, 50).astype(np.int8),
        "id": np.arange(50, dtype=np.int64),
        "active": rng.random(50) > 0.5,
        "counts": rng.integers(0, 1000, 7).astype(np.uint16),
        "empty": np.zeros((0, 3)),
        "scalar": np.array(3.25),
        "big_endian": np.arange(4, dtype=">i4"),
    }
    attrs = {"t": 0.1 + 0.2, "step": 1234, "case_toml": CASE_TOML, "converged": True,
             "dt_history": np.array([1e-4, 1.1e-4, 1.3e-4]), "seed": np.int64(seed)}
    return arrays, attrs


def test_checkpoint_round_trip_is_bit_exact(tmp_path):
    path = tmp_path / "state.h5"
    arrays, attrs = checkpoint_content()
    save_checkpoint(path, arrays, attrs)
    loaded_arrays, loaded_attrs = load_checkpoint(path, required=("x", "v", "t", "step"))
    assert set(loaded_arrays) == set(arrays)
    for name, arr in arrays.items():
        loaded = loaded_arrays[name]
        assert isinstance(loaded, np.ndarray)
        assert loaded.dtype == arr.dtype.newbyteorder("=")
        assert loaded.shape == arr.shape
        assert np.array_equal(loaded, arr)
    assert loaded_arrays["x"].tobytes() == arrays["x"].tobytes()
    assert set(loaded_attrs) == set(attrs)
    assert loaded_attrs["t"] == 0.1 + 0.2 and type(loaded_attrs["t"]) is float
    assert loaded_attrs["step"] == 1234 and type(loaded_attrs["step"]) is int
    assert loaded_attrs["seed"] == 0 and type(loaded_attrs["seed"]) is int
    assert loaded_attrs["converged"] is True
    assert loaded_attrs["case_toml"] == CASE_TOML
    assert np.array_equal(loaded_attrs["dt_history"], attrs["dt_history"])
    assert not stale_temporaries(tmp_path)
    with h5py.File(path, "r") as h5file:
        assert h5file.attrs["format"] == "sphnb-checkpoint"
        assert h5file.attrs["format_version"] == 1
        assert len(h5file.attrs["sha256"]) == 64


def test_checkpoint_overwrite_replaces_content(tmp_path):
    path = tmp_path / "state.h5"
    save_checkpoint(path, {"x": np.zeros(3)}, {"step": 1})
    save_checkpoint(path, {"x": np.ones(4)}, {"step": 2})
    arrays, attrs = load_checkpoint(path)
    assert attrs == {"step": 2} and np.array_equal(arrays["x"], np.ones(4))


def refusal(path, **options):
    """The one-line message with which load_checkpoint refuses `path`."""
    with pytest.raises(CheckpointError) as exc_info:
        load_checkpoint(path, **options)
    return assert_one_line_from(exc_info, path)


def saved_checkpoint(tmp_path, change=None):
    """A checkpoint written by save_checkpoint, then changed by `change(path)`."""
    path = tmp_path / "state.h5"
    save_checkpoint(path, *checkpoint_content())
    if change is not None:
        change(path)
    return path


def set_attribute(name, value):
    def change(path):
        with h5py.File(path, "r+") as h5file:
            h5file.attrs[name] = value
    return change


def truncate_to_half(path):
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(size // 2)


def flip_a_data_bit(path):
    with h5py.File(path, "r") as h5file:
        offset = h5file["x"].id.get_offset()
    assert offset is not None
    with open(path, "r+b") as fh:
        fh.seek(offset + 123)
        byte = fh.read(1)[0]
        fh.seek(offset + 123)
        fh.write(bytes([byte ^ 0x01]))


def test_load_refuses_missing_file(tmp_path):
    assert "no such" in refusal(tmp_path / "nothing.h5")


def test_load_refuses_truncated_file(tmp_path):
    refusal(saved_checkpoint(tmp_path, truncate_to_half))


def test_load_refuses_non_hdf5_file(tmp_path):
    path = tmp_path / "state.h5"
    path.write_bytes(b"not an hdf5 file at all" * 10)
    assert "HDF5" in refusal(path)


def test_load_detects_flipped_data_byte(tmp_path):
    assert "checksum mismatch: the file is corrupt" in refusal(saved_checkpoint(tmp_path, flip_a_data_bit))


def test_load_detects_changed_attribute(tmp_path):
    assert "checksum mismatch" in refusal(saved_checkpoint(tmp_path, set_attribute("step", 1235)))


def test_load_refuses_run_file(tmp_path):
    assert "is a run file, not a checkpoint" in refusal(write_run(tmp_path / "run.h5", [0.0]))


def test_load_refuses_other_format(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as h5file:
        h5file.create_dataset("x", data=np.zeros(3))
    assert "not a sphnb checkpoint" in refusal(path)


def test_load_refuses_future_format_version(tmp_path):
    assert "newer" in refusal(saved_checkpoint(tmp_path, set_attribute("format_version", 2)))


def test_load_refuses_missing_required(tmp_path):
    path = saved_checkpoint(tmp_path)
    load_checkpoint(path, required=["x", "t"])
    message = refusal(path, required=["x", "rho", "t", "dt"])
    assert "rho" in message and "dt" in message


# ----------------------------------------------------------------------------- atomicity


def test_failed_write_of_object_array_keeps_previous(tmp_path):
    path = tmp_path / "state.h5"
    arrays, attrs = checkpoint_content()
    save_checkpoint(path, arrays, attrs)
    bad = dict(arrays, extra=np.array([{"a": 1}, None], dtype=object))
    with pytest.raises(OutputError) as exc_info:
        save_checkpoint(path, bad, attrs)
    assert_one_line_from(exc_info, path)
    with pytest.raises(OutputError):
        save_checkpoint(path, arrays, dict(attrs, note=None))
    loaded, loaded_attrs = load_checkpoint(path)
    assert np.array_equal(loaded["x"], arrays["x"]) and loaded_attrs["step"] == attrs["step"]
    assert stale_temporaries(tmp_path) == []


def test_failure_mid_write_keeps_previous_and_removes_temporary(tmp_path, monkeypatch):
    path = tmp_path / "state.h5"
    arrays, attrs = checkpoint_content()
    save_checkpoint(path, arrays, attrs)
    real_create_dataset = h5py.Group.create_dataset
    calls = []

    def failing_create_dataset(self, name, *args, **kwargs):
        calls.append(name)
        if len(calls) == 3:
            # the temp file exists and is half written at this point
            assert stale_temporaries(tmp_path)
            raise OSError("disk full (simulated)")
        return real_create_dataset(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing_create_dataset)
    new_arrays, _ = checkpoint_content(seed=1)
    with pytest.raises(OutputError) as exc_info:
        save_checkpoint(path, new_arrays, dict(attrs, step=9999))
    assert "disk full" in assert_one_line_from(exc_info, path)
    monkeypatch.undo()
    loaded, loaded_attrs = load_checkpoint(path)
    assert np.array_equal(loaded["x"], arrays["x"]) and loaded_attrs["step"] == attrs["step"]
    assert stale_temporaries(tmp_path) == []


def test_failure_in_replace_keeps_previous(tmp_path, monkeypatch):
    path = tmp_path / "state.h5"
    save_checkpoint(path, {"x": np.zeros(3)}, {"step": 1})

    def failing_replace(src, dst):
        raise OSError("replace failed (simulated)")

    monkeypatch.setattr(output.os, "replace", failing_replace)
    with pytest.raises(OutputError):
        save_checkpoint(path, {"x": np.ones(3)}, {"step": 2})
    monkeypatch.undo()
    assert load_checkpoint(path)[1] == {"step": 1}
    assert stale_temporaries(tmp_path) == []


WRITER_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from sphnb.output import save_checkpoint

    path = sys.argv[1]
    x = np.random.default_rng(int(sys.argv[2])).random(6_250_000)  # 50 MB
    print("started", flush=True)
    iteration = 0
    while True:
        iteration += 1
        x[0] = iteration
        print("writing", iteration, flush=True)
        save_checkpoint(path, {"x": x, "id": np.arange(1000, dtype=np.int64)},
                        {"iteration": iteration, "note": "killed at random"})
""")


def test_checkpoint_survives_sigkill_at_random_moments(tmp_path):
    path = tmp_path / "state.h5"
    save_checkpoint(path, {"x": np.zeros(10), "id": np.arange(1000, dtype=np.int64)},
                    {"iteration": 0, "note": "initial"})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO_ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    rng = random.Random(20240531)
    last_iteration = 0
    for kill_number in range(5):
        proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path), str(kill_number)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        try:
            assert proc.stdout.readline().strip() == "started", proc.stderr.read()
            for _ in range(rng.randint(1, 3)):  # let a few writes begin
                line = proc.stdout.readline()
                assert line.startswith("writing"), proc.stderr.read()
            time_to_kill = rng.uniform(0.0, 0.25)
            try:
                proc.wait(timeout=time_to_kill)
            except subprocess.TimeoutExpired:
                pass
            assert proc.poll() is None, proc.stderr.read()
            os.kill(proc.pid, signal.SIGKILL)
        finally:
            proc.kill()
            proc.wait()
            proc.stdout.close()
            proc.stderr.close()
        assert proc.returncode == -signal.SIGKILL
        arrays, attrs = load_checkpoint(path, required=("x", "id", "iteration"))
        if attrs["iteration"] == 0:
            assert attrs["note"] == "initial" and np.array_equal(arrays["x"], np.zeros(10))
        else:
            assert arrays["x"].shape == (6_250_000,) and arrays["x"][0] == attrs["iteration"]
        assert np.array_equal(arrays["id"], np.arange(1000))
        last_iteration = max(last_iteration, attrs["iteration"])
        for leftover in stale_temporaries(tmp_path):
            leftover.unlink()
    assert last_iteration > 0, "no checkpoint write ever completed before a kill"


def test_stale_temporaries_lists_only_leftovers(tmp_path):
    (tmp_path / "state.h5").write_bytes(b"")
    (tmp_path / "state.h5.tmp-1234").write_bytes(b"")
    (tmp_path / "run.xdmf.tmp-99").write_bytes(b"")
    (tmp_path / "notes.tmp-x").write_bytes(b"")
    assert [p.name for p in stale_temporaries(tmp_path)] == ["run.xdmf.tmp-99", "state.h5.tmp-1234"]
