"""Pictures of 3-D runs (sphnb render / movie with --slice, --thickness, --project): slab and
projection PNGs and GIFs are written, the slab holds exactly the particles within thickness/2
of its plane, different planes draw different particles, and 2-D runs and bad values are
refused with one line and exit status 2."""
import numpy as np
import pytest
from PIL import Image, ImageSequence

from sphnb.output import RunFile, list_frames, read_frame
from sphnb.plots import PLANE, make_view, run_case, slab_mask

from conftest import CONFIGS
from test_cli import assert_one_line_error, invoke

TINY_3D = ["lattice.spacing=0.1", "time.end=0.2", "output.times=[]", "output.interval=0.1"]


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    """configs/splash3d.toml at 0.1 m spacing to 0.2 s: three frames, ~8,000 fluid particles."""
    out = tmp_path_factory.mktemp("splash3d")
    args = ["run", CONFIGS / "splash3d.toml", *[a for o in TINY_3D for a in ("--set", o)],
            "--out", out, "--overwrite", "--quiet"]
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    path = out / "splash3d.h5"
    return path, run_case(path)


@pytest.fixture(scope="module")
def run2d(tmp_path_factory):
    """A 2-D run file with one frame, written directly (no simulation needed to be refused)."""
    path = tmp_path_factory.mktemp("splash2d") / "splash.h5"
    g = np.linspace(0.05, 1.95, 20)
    x = np.array([(a, b) for a in g for b in g[:10]])
    n = len(x)
    with RunFile.create(path, case_toml=(CONFIGS / "splash.toml").read_text(), dim=2) as run:
        run.write_frame(t=0.0, step=0, arrays={"x": x, "v": np.zeros((n, 2)), "kind": np.zeros(n, np.int8),
                                               "p": np.zeros(n), "rho": np.full(n, 1000.0)})
    return path


def png(path):
    im = Image.open(path)
    return im, np.asarray(im.convert("L"), float)


def test_slice_and_projection_pngs(run3d, tmp_path):
    path, case = run3d
    for name, args in [("default", []), ("y", ["--slice", "y=1.0", "--field", "p"]),
                       ("z", ["--slice", "z=0.5", "--thickness", "0.2"]), ("px", ["--project", "x"]),
                       ("pz", ["--project", "z", "--field", "kind"])]:
        out = tmp_path / f"{name}.png"
        r = invoke("render", path, *args, "--dpi", "60", "--out", out)
        assert r.exit_code == 0, r.output
        im, grey = png(out)
        assert out.stat().st_size > 0 and grey.std() > 10, name  # particles drawn, not a blank canvas
    # the tank is 2 x 2 x 2 m: square panels, 3 frames in one row of 2.6 in panels (+0.8 in colour bar)
    im, _ = png(tmp_path / "y.png")
    assert im.size == (int((2.6 * 3 + 0.8) * 60), int((2.6 + 0.4) * 60))


def test_movie_of_a_slice(run3d, tmp_path):
    path, _ = run3d
    out = tmp_path / "m.gif"
    r = invoke("movie", path, "--slice", "x=1", "--out", out, "-q")
    assert r.exit_code == 0, r.output
    assert sum(1 for _ in ImageSequence.Iterator(Image.open(out))) == len(list_frames(path))
    r = invoke("movie", path, "--project", "y", "--out", tmp_path / "p.gif", "-q")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "p.gif").stat().st_size > 0


def test_slab_selection_matches_numpy(run3d):
    path, case = run3d
    x = read_frame(path, -1)["x"]
    for spec, thickness in [("y=1.0", None), ("x=0.35", 0.17), ("z=0.9", 0.05), ("z=2", 0.5)]:
        view = make_view(case, slice_at=spec, thickness=thickness)
        axis = "xyz".index(spec[0])
        value = float(spec[2:])
        t = case.nearest_spacing if thickness is None else thickness
        expected = np.abs(x[:, axis] - value) <= t / 2
        assert view.thickness == t and view.axis == axis and view.value == value
        assert np.array_equal(view.select(x), expected)
        assert np.array_equal(slab_mask(x, axis, value, t), expected)
        assert view.select(x).any()


def test_default_view_and_titles(run3d):
    _, case = run3d
    view = make_view(case)
    assert (view.mode, view.axis, view.value, view.thickness) == ("slice", 1, case.tank.depth / 2,
                                                                   case.nearest_spacing)
    assert view.drawn == (0, 2) and view.extent(case) == (case.tank.width, case.tank.height)
    assert make_view(case, slice_at="x=1").drawn == (1, 2)
    top = make_view(case, slice_at="z=1")
    assert top.drawn == (0, 1) and top.extent(case) == (case.tank.width, case.tank.depth)
    assert make_view(case, slice_at="y=1", thickness=0.05).title(0.37) == "t = 0.37 s, y = 1 \u00b1 0.025 m"
    assert make_view(case, project="y").title(0.5) == "t = 0.5 s, projected along y"


def test_y_slice_and_z_slice_draw_different_particles(run3d, tmp_path):
    path, case = run3d
    x = read_frame(path, -1)["x"]
    y_sel = make_view(case, slice_at="y=1.0").select(x)
    z_sel = make_view(case, slice_at="z=0.5").select(x)
    assert y_sel.any() and z_sel.any() and not np.array_equal(y_sel, z_sel)
    for spec in ("y=1.0", "z=0.5"):
        r = invoke("render", path, "--slice", spec, "--times", "0.2", "--dpi", "50", "--out", tmp_path / f"{spec}.png")
        assert r.exit_code == 0, r.output
    assert not np.array_equal(png(tmp_path / "y=1.0.png")[1], png(tmp_path / "z=0.5.png")[1])


def test_projection_puts_the_nearest_particle_on_top(run3d):
    _, case = run3d
    x = np.array([[0.5, 1.5, 0.2], [0.5, 0.5, 0.2], [0.5, 1.0, 0.2]])
    values = np.arange(3.0)
    across, up, shown = make_view(case, project="y").points(x, values)  # seen from -y: smallest y last
    assert list(shown) == [0.0, 2.0, 1.0] and list(across) == [0.5] * 3 and list(up) == [0.2] * 3
    _, _, shown = make_view(case, project="x").points(x[:, [1, 0, 2]], values)  # seen from +x: largest x last
    assert list(shown) == [1.0, 2.0, 0.0]


def test_2d_run_refuses_the_3d_options(run2d, tmp_path):
    assert make_view(run_case(run2d)) is PLANE
    for command in ("render", "movie"):
        for args in (["--slice", "y=1"], ["--project", "y"], ["--thickness", "0.1"]):
            r = invoke(command, run2d, *args, "--out", tmp_path / ("o.png" if command == "render" else "o.gif"))
            assert_one_line_error(r, 2, "2-D run", args[0])


@pytest.mark.parametrize("args,words", [
    (["--slice", "q=1"], ["--slice q=1", "x, y or z"]),
    (["--slice", "y1.0"], ["--slice y1.0", "AXIS=VALUE"]),
    (["--slice", "y=abc"], ["--slice y=abc", "number"]),
    (["--slice", "y=3"], ["--slice y=3", "in the tank", "0 to 2 m"]),
    (["--slice", "z=-0.1"], ["--slice z=-0.1", "in the tank"]),
    (["--thickness", "0"], ["--thickness 0", "positive"]),
    (["--thickness", "-0.1"], ["--thickness -0.1", "positive"]),
    (["--slice", "y=1", "--thickness", "abc"], ["--thickness abc", "positive"]),
    (["--slice", "y=1", "--project", "x"], ["--slice", "--project", "one"]),
    (["--project", "w"], ["--project w", "x, y or z"]),
    (["--project", "y", "--thickness", "0.1"], ["--thickness", "--project"]),
    (["--slice", "z=1.99"], ["--slice z=1.99", "holds no", "--thickness"]),
])
def test_bad_view_values(run3d, tmp_path, args, words):
    path, _ = run3d
    assert_one_line_error(invoke("render", path, *args, "--out", tmp_path / "bad.png"), 2, *words)
    assert not (tmp_path / "bad.png").exists()


def test_bad_view_values_in_a_movie(run3d, tmp_path):
    path, _ = run3d
    assert_one_line_error(invoke("movie", path, "--slice", "z=1.99", "--out", tmp_path / "m.gif", "-q"), 2,
                          "holds no")
    assert_one_line_error(invoke("movie", path, "--project", "q", "--out", tmp_path / "m.gif", "-q"), 2,
                          "--project q")
