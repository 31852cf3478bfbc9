"""Pictures of a run file: frame grids, movies, time series, and the probe CSV.

`sphnb render`, `sphnb movie`, `sphnb plot` and `sphnb export` call these. Every
picture reads only the HDF5 run file (frames, their attributes, and the case TOML
stored with the run), so it can be made while a run is still going or long after.
matplotlib draws them with its non-interactive Agg backend; GIF movies go through
Pillow (a matplotlib dependency), MP4 needs an ffmpeg binary on the PATH.

A 3-D run is drawn in one plane (a `View`): a slab `|x_axis - value| <= thickness / 2`
(`slice_at="y=1.0"`, default the tank's middle along y, one lattice spacing thick), or every
particle projected along one axis (`project="y"`), on the other two axes.
"""
import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .case import parse_case
from .options import FLUID
from .output import OutputError, list_frames, read_frame, read_run_attrs

FIELDS = ("speed", "p", "rho", "kind", "surface")
FIELD_LABELS = {"speed": "|v| (m/s)", "p": "p (Pa)", "rho": "rho (kg/m^3)", "kind": "particle kind",
                "surface": "free surface (1) / bulk (0)"}
# the dots of a panel: area in points^2, scaled with the particle spacing in the figure
DOT_FILL = 0.9


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_case(path):
    """The case stored with a run file."""
    return parse_case(read_run_attrs(path)["case_toml"], source=str(path))


def field_values(frame, field):
    """Per-particle values of a colour field; raises OutputError when the frame lacks it."""
    if field == "speed":
        if "v" not in frame:
            raise OutputError("the frames hold no velocity 'v' to colour by speed")
        return np.linalg.norm(frame["v"], axis=1)
    if field not in frame:
        raise OutputError(f"the frames hold no field {field!r} (stored: "
                          f"{', '.join(k for k in frame if k != 'attrs')})")
    return np.asarray(frame[field], float)


def pick_frames(path, times=None, limit=12):
    """(name, t) of the frames nearest to `times`, or the case's output times that were
    stored, or at most `limit` evenly spaced frames."""
    frames = list_frames(path)
    if not frames:
        raise OutputError(f"{path}: the run file holds no frames")
    ts = np.array([t for _, t, _ in frames])
    if times is None:
        case_times = run_case(path).output.times
        stored = [t for t in case_times if np.min(np.abs(ts - t)) <= 1e-9 * max(1.0, t)]
        if stored:
            times = stored[:limit]
        else:
            idx = np.unique(np.linspace(0, len(frames) - 1, min(limit, len(frames))).round().astype(int))
            return [(frames[i][0], frames[i][1]) for i in idx]
    picked = []
    for t in times:
        i = int(np.argmin(np.abs(ts - t)))
        picked.append((frames[i][0], frames[i][1]))
    return picked


def _colour_limits(values, field):
    """Shared colour range over the panels: 1st to 99th percentile (a few splash
    particles would otherwise wash out the rest); fixed for kind and surface."""
    if field == "kind":
        return 0.0, 2.0
    if field == "surface":
        return 0.0, 1.0
    allv = np.concatenate(values)
    lo, hi = np.percentile(allv, [1, 99]) if allv.size else (0.0, 1.0)
    if field == "speed":
        lo = 0.0
    if hi <= lo:
        hi = lo + 1.0
    return float(lo), float(hi)


AXIS_NAMES = ("x", "y", "z")


class ViewError(ValueError):
    """A --slice, --project or --thickness that does not fit the run (a ValueError, so the
    command line reports it as bad input)."""


@dataclass(frozen=True)
class View:
    """What a picture shows of a frame: `mode` "plane" (a 2-D run, drawn whole), "slice" (the
    particles of a 3-D run within `thickness` / 2 of the plane x[axis] = `value`) or "project"
    (every particle of a 3-D run, projected along `axis`), on the axes `drawn` = (horizontal,
    vertical): x and z for y, y and z for x, x and y (from above) for z."""

    mode: str = "plane"
    axis: int = -1
    value: float = 0.0
    thickness: float = 0.0
    drawn: tuple = (0, 1)

    def select(self, x):
        """Boolean mask of the positions `x` (N, dim) that the picture shows."""
        if self.mode == "slice":
            return slab_mask(x, self.axis, self.value, self.thickness)
        return np.ones(len(x), bool)

    def points(self, x, values):
        """(horizontal, vertical, values) of the selected particles in drawing order, the last
        on top: by value, highest on top, in a plane or slab; by depth in a projection, the
        particle nearest the viewer on top (seen from -y for y, from +x for x, from above for
        z, so that the drawn axes point right and up)."""
        if self.mode == "project":
            depth = x[:, self.axis] if self.axis != 1 else -x[:, self.axis]
            order = np.argsort(depth, kind="stable")
        else:
            order = np.argsort(values, kind="stable") if values.size else slice(None)  # high values on top
        h, v = self.drawn
        return x[order, h], x[order, v], values[order]

    def extent(self, case):
        """(horizontal, vertical) lengths of the tank in the drawn plane."""
        if self.mode == "plane":
            return case.tank.width, case.tank.height
        lengths = case.tank.lengths
        return lengths[self.drawn[0]], lengths[self.drawn[1]]

    def title(self, t):
        if self.mode == "slice":
            return f"t = {t:.4g} s, {AXIS_NAMES[self.axis]} = {self.value:g} \u00b1 {self.thickness / 2:.3g} m"
        if self.mode == "project":
            return f"t = {t:.4g} s, projected along {AXIS_NAMES[self.axis]}"
        return f"t = {t:.4g} s"

    def describe(self):
        """The option that gives this view, for messages."""
        if self.mode == "slice":
            return f"--slice {AXIS_NAMES[self.axis]}={self.value:g}"
        return f"--project {AXIS_NAMES[self.axis]}" if self.mode == "project" else "the plane"


PLANE = View()


def slab_mask(x, axis, value, thickness):
    """The particles of `x` (N, dim) within `thickness` / 2 of the plane x[:, axis] = value."""
    return np.abs(x[:, axis] - value) <= thickness / 2


def _axis_index(name, given, option, example):
    name = str(name).strip().lower()
    if name not in AXIS_NAMES:
        raise ViewError(f"{option} {given}: the axis must be x, y or z, e.g. {option} {example}")
    return AXIS_NAMES.index(name)


def make_view(case, slice_at=None, thickness=None, project=None):
    """The `View` of `case` that the options ask for. `slice_at` is "AXIS=VALUE" (or (axis,
    value)), `thickness` metres, `project` an axis name; a 3-D run with none of them is sliced
    at y = depth / 2. Raises ViewError, naming the option, for what does not fit."""
    if case.dimension == 2:
        given = [o for o, v in (("--slice", slice_at), ("--project", project), ("--thickness", thickness))
                 if v is not None]
        if given:
            raise ViewError(f"{case.source}: {', '.join(given)} {'apply' if len(given) > 1 else 'applies'} to "
                            "3-D runs only; this is a 2-D run, drawn whole: leave "
                            f"{'them' if len(given) > 1 else 'it'} out")
        return PLANE
    if slice_at is not None and project is not None:
        raise ViewError("--slice and --project exclude each other: give one of them")
    if project is not None:
        if thickness is not None:
            raise ViewError(f"--thickness applies to a --slice; --project {project} draws every particle")
        axis = _axis_index(project, project, "--project", "y")
        return View("project", axis, drawn=tuple(a for a in range(3) if a != axis))
    lengths = case.tank.lengths
    if slice_at is None:
        axis, value = 1, lengths[1] / 2
    else:
        if isinstance(slice_at, str):
            given = slice_at
            name, eq, raw = slice_at.partition("=")
            if not eq:
                raise ViewError(f"--slice {given}: give AXIS=VALUE, e.g. --slice y=1.0 (axis x, y or z, "
                                "value in metres)")
        else:
            name, raw = slice_at
            given = f"{name}={raw}"
        axis = _axis_index(name, given, "--slice", "y=1.0")
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise ViewError(f"--slice {given}: the value must be a number of metres, e.g. "
                            f"--slice {AXIS_NAMES[axis]}={lengths[axis] / 2:g}") from None
        if not 0.0 <= value <= lengths[axis]:
            raise ViewError(f"--slice {given}: {AXIS_NAMES[axis]} must lie in the tank, 0 to {lengths[axis]:g} m")
    if thickness is None:
        thick = case.nearest_spacing
    else:
        try:
            thick = float(thickness)
        except (TypeError, ValueError):
            thick = math.nan
        if not (thick > 0.0 and math.isfinite(thick)):
            raise ViewError(f"--thickness {thickness}: must be a positive, finite number of metres (default one "
                            f"lattice spacing, {case.nearest_spacing:.4g} m)")
    return View("slice", axis, value, thick, tuple(a for a in range(3) if a != axis))


def _check_not_empty(view, counts, what, frames="the frames drawn"):
    """A slab that holds no particle in any of the frames drawn is a mistake, not a picture."""
    if view.mode == "slice" and not any(counts):
        lo, hi = view.value - view.thickness / 2, view.value + view.thickness / 2
        raise ViewError(f"{view.describe()}: the slab {lo:.4g} to {hi:.4g} m holds no {what} in {frames}: "
                        f"move it or give a larger --thickness (now {view.thickness:.4g} m)")


def _draw_panel(ax, frame, values, case, norm, cmap, t, dot, view=PLANE):
    across, up, shown = view.points(frame["x"], values)
    sc = ax.scatter(across, up, c=shown, s=dot, cmap=cmap, norm=norm, linewidths=0, rasterized=True)
    w, h = view.extent(case)
    if view.mode == "plane" or view.drawn[1] == case.vertical:
        ax.plot([0, 0, w, w], [h, 0, 0, h], color="k", lw=0.8)  # the open tank
        top = max(h, float(np.max(up)) if len(up) else h)
    else:  # seen from above: the walls all round
        ax.plot([0, 0, w, w, 0], [0, h, h, 0, 0], color="k", lw=0.8)
        top = h
    ax.set_xlim(-0.02 * w, 1.02 * w)
    ax.set_ylim(-0.02 * h, top + 0.02 * h)
    ax.set_aspect("equal")
    ax.set_title(view.title(t), fontsize=8)
    ax.tick_params(labelsize=6)
    if view.mode != "plane":
        ax.set_xlabel(f"{AXIS_NAMES[view.drawn[0]]} (m)", fontsize=7)
        ax.set_ylabel(f"{AXIS_NAMES[view.drawn[1]]} (m)", fontsize=7)
    return sc


def render(path, times=None, field="speed", out=None, columns=3, fluid_only=True, panel_inches=2.6, dpi=150,
           slice_at=None, thickness=None, project=None):
    """A grid of frames coloured by `field`, one colour bar; returns the PNG path. A 3-D run is
    drawn as `make_view(case, slice_at, thickness, project)` says (default: sliced at y = depth / 2)."""
    import matplotlib.colors as mcolors

    plt = _pyplot()
    if field not in FIELDS:
        raise OutputError(f"unknown field {field!r}: choose one of {', '.join(FIELDS)}")
    path = Path(path)
    case = run_case(path)
    view = make_view(case, slice_at, thickness, project)
    picked = pick_frames(path, times)
    frames = [read_frame(path, name) for name, _ in picked]
    shown = []
    for f in frames:
        keep = f["kind"] == FLUID if fluid_only and field != "kind" else np.ones(len(f["kind"]), bool)
        if view.mode == "slice":
            keep &= view.select(f["x"])
        shown.append(({k: v[keep] for k, v in f.items() if k != "attrs"}, field_values(f, field)[keep]))
    _check_not_empty(view, [len(v) for _, v in shown],
                     "fluid particle" if fluid_only and field != "kind" else "particle")
    lo, hi = _colour_limits([v for _, v in shown], field)
    norm = mcolors.Normalize(lo, hi)
    cmap = "viridis" if field not in ("kind", "surface") else "coolwarm"
    n = len(frames)
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    across, up = view.extent(case)
    aspect = up / across
    fig, axes = plt.subplots(rows, cols, figsize=(panel_inches * cols + 0.8, panel_inches * aspect * rows + 0.4),
                             dpi=dpi, squeeze=False, constrained_layout=True)
    # dot area so that neighbouring particles about touch: spacing in points, squared
    spacing_pts = case.nearest_spacing / across * panel_inches * 72 * 0.85
    dot = max(DOT_FILL * spacing_pts ** 2, 0.2)
    sc = None
    for k, ((name, t), (f, values)) in enumerate(zip(picked, shown)):
        ax = axes[k // cols][k % cols]
        sc = _draw_panel(ax, f, values, case, norm, cmap, t, dot, view)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    fig.colorbar(sc, ax=axes, shrink=0.8, label=FIELD_LABELS[field])
    fig.suptitle(f"{case.name}: {FIELD_LABELS[field]}", fontsize=9)
    out = Path(out) if out else path.with_name(f"{path.stem}_{field}.png")
    fig.savefig(out)
    plt.close(fig)
    return out


def movie(path, field="speed", fps=20, out=None, progress=None, dpi=100, slice_at=None, thickness=None,
          project=None):
    """An animation of every frame (GIF through Pillow, MP4 through ffmpeg); returns its path. A 3-D
    run is drawn as in `render`; a slab must hold a fluid particle in one of the sampled frames."""
    import matplotlib.colors as mcolors
    from matplotlib import animation

    plt = _pyplot()
    path = Path(path)
    out = Path(out) if out else path.with_suffix(".gif")
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise OutputError(f"{out}: a movie is written as .gif or .mp4")
    if out.suffix.lower() == ".mp4" and not animation.FFMpegWriter.isAvailable():
        raise OutputError(f"{out}: MP4 needs the ffmpeg program, which is not on the PATH; write a .gif instead")
    case = run_case(path)
    view = make_view(case, slice_at, thickness, project)
    frames = list_frames(path)
    if not frames:
        raise OutputError(f"{path}: the run file holds no frames")
    # colour range from a sample of frames, so the colours mean the same all through
    sample = [read_frame(path, frames[i][0]) for i in np.linspace(0, len(frames) - 1, min(8, len(frames))).astype(int)]
    sampled = [field_values(f, field)[(f["kind"] == FLUID) & view.select(f["x"])] for f in sample]
    _check_not_empty(view, [len(v) for v in sampled], "fluid particle", f"the {len(sample)} frames sampled")
    lo, hi = _colour_limits(sampled, field)
    norm = mcolors.Normalize(lo, hi)
    across, up = view.extent(case)
    aspect = up / across
    fig, ax = plt.subplots(figsize=(5.0, 5.0 * aspect + 0.3), dpi=dpi, constrained_layout=True)
    spacing_pts = case.nearest_spacing / across * 5.0 * 72 * 0.85
    dot = max(DOT_FILL * spacing_pts ** 2, 0.2)
    first = read_frame(path, frames[0][0])
    fl = (first["kind"] == FLUID) & view.select(first["x"])
    sc = _draw_panel(ax, {"x": first["x"][fl]}, field_values(first, field)[fl], case, norm, "viridis",
                     frames[0][1], dot, view)
    fig.colorbar(sc, ax=ax, shrink=0.8, label=FIELD_LABELS[field])

    def update(k):
        f = read_frame(path, frames[k][0])
        keep = f["kind"] == FLUID
        if view.mode == "plane":  # a 2-D run: the positions as stored
            sc.set_offsets(f["x"][keep])
            sc.set_array(field_values(f, field)[keep])
        else:
            keep &= view.select(f["x"])
            across, up, values = view.points(f["x"][keep], field_values(f, field)[keep])
            sc.set_offsets(np.column_stack([across, up]))
            sc.set_array(values)
        ax.set_title(view.title(frames[k][1]), fontsize=8)
        if progress is not None:
            progress(k + 1, len(frames))
        return (sc,)

    anim = animation.FuncAnimation(fig, update, frames=len(frames), blit=False)
    writer = animation.PillowWriter(fps=fps) if out.suffix.lower() == ".gif" else animation.FFMpegWriter(fps=fps)
    anim.save(out, writer=writer)
    plt.close(fig)
    return out


def time_series(path):
    """Frame attributes over time: {name: array}, with t and step; probes included."""
    frames = list_frames(path)
    rows = [read_frame(path, name)["attrs"] for name, _, _ in frames]
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    return {k: np.array([float(r.get(k, np.nan)) for r in rows]) for k in keys}


def plot(path, out=None):
    """Energies, fluid area, density deviation, time step and any probes against time."""
    plt = _pyplot()
    path = Path(path)
    s = time_series(path)
    if "kinetic_energy" not in s:
        raise OutputError(f"{path}: the frames hold no diagnostics (the run was made with output.energy = false)")
    t = s["t"]
    probe_keys = [k for k in s if k.startswith("probe.") and k.endswith(".p")]
    gauge_keys = [k for k in s if k.startswith("gauge.")]
    vel_keys = [k for k in s if k.startswith("probe.") and k[-2:] in (".u", ".v", ".w")]
    panels = 4 + bool(probe_keys) + bool(gauge_keys) + bool(vel_keys)
    fig, axes = plt.subplots(panels, 1, figsize=(6.5, 2.0 * panels), dpi=120, sharex=True, constrained_layout=True)
    ax = axes[0]
    pot = s["potential_energy"] - s["potential_energy"][0]
    for key, values, label in [("kinetic_energy", s["kinetic_energy"], "kinetic"),
                               ("potential", pot, "potential - initial"),
                               ("elastic_energy", s["elastic_energy"], "elastic"),
                               ("total", s["total_energy"] - s["total_energy"][0], "total - initial")]:
        ax.plot(t, values, label=label, lw=1)
    ax.set_ylabel("energy (J/m)")
    ax.legend(fontsize=7, ncol=2)
    axes[1].plot(t, 100 * (s["fluid_area"] / s["fluid_area"][0] - 1), lw=1)
    axes[1].set_ylabel("fluid area drift (%)")
    axes[2].plot(t, 100 * (s["max_density_ratio"] - 1), lw=1, label="max")
    axes[2].plot(t, 100 * (s["min_density_ratio"] - 1), lw=1, label="min")
    axes[2].set_ylabel("rho/rho0 - 1 (%)")
    axes[2].legend(fontsize=7)
    stepped = s["dt"] > 0  # the first frame comes before any step
    axes[3].semilogy(t[stepped], s["dt"][stepped], lw=1)
    axes[3].set_ylabel("dt (s)")
    k = 4
    for keys, label in [(probe_keys, "probe pressure (Pa)"), (vel_keys, "probe velocity (m/s)"),
                        (gauge_keys, "surface height (m)")]:
        if keys:
            for key in keys:
                axes[k].plot(t, s[key], lw=1, label=key.split(".", 1)[1])
            axes[k].set_ylabel(label)
            axes[k].legend(fontsize=7)
            k += 1
    axes[-1].set_xlabel("t (s)")
    case = run_case(path)
    fig.suptitle(f"{case.name}: diagnostics", fontsize=9)
    out = Path(out) if out else path.with_name(f"{path.stem}_diagnostics.png")
    fig.savefig(out)
    plt.close(fig)
    return out


def export_probes(path, out):
    """CSV of t, step and every probe and gauge value, one row per frame."""
    s = time_series(path)
    keys = [k for k in s if k.startswith(("probe.", "gauge."))]
    if not keys:
        raise OutputError(f"{path}: the run has no probes or gauges ([[probe]] / [[gauge]] in the case file)")
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "step"] + keys)
        for i in range(len(s["t"])):
            w.writerow([repr(float(s["t"][i])), int(s["step"][i])] + [repr(float(s[k][i])) for k in keys])
    return Path(out)
