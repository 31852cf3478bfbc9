"""Probes: Shepard-corrected point samples and free-surface gauges, evaluated on a frame.

A point probe at X reports (docs/method.md, "XSPH and Shepard"; the paper's (9))
    f(X) = sum_j V_j f_j W(|X - x_j|) / sum_j V_j W(|X - x_j|)
over fluid particles j, for f = p, u, v; NaN where no fluid particle is within the
kernel support (the probe is dry); in 3-D it also reports w, the velocity along z. A
gauge on the vertical line x = X (2-D) or (x, y) = (X, Y) (3-D) reports the height of the
highest free-surface particle within h of the line (NaN if none). Both are written with
every frame as frame attributes `probe.<name>.<p|u|v|w>` and `gauge.<name>.height`, and
`sphnb export --probes` turns them into CSV.
"""
import numpy as np

from .options import FLUID
from .physics.kernel import SUPPORT, wendland_values


VELOCITY_NAMES = "uvw"


def sample_point(point, x, v, p, rho, m, kind, h):
    """Shepard-corrected (p, u, v[, w]) at `point` from the fluid particles; NaNs if dry."""
    dim = x.shape[1]
    dry = (np.nan,) * (1 + dim)
    fluid = kind == FLUID
    d = x[fluid] - np.asarray(point, float)
    r = np.linalg.norm(d, axis=1)
    near = r < SUPPORT * h
    if not np.any(near):
        return dry
    w = (m[fluid][near] / rho[fluid][near]) * wendland_values(r[near], h, dim)
    total = w.sum()
    if total <= 0.0:
        return dry
    return (float(w @ p[fluid][near] / total),) + tuple(float(w @ v[fluid][near, a] / total) for a in range(dim))


def gauge_height(line, x, kind, surface, h):
    """Height of the highest free-surface particle within h of the vertical line at the
    horizontal coordinates `line` (x in 2-D, (x, y) in 3-D); NaN if none."""
    line = np.atleast_1d(np.asarray(line, float))
    across = np.linalg.norm(x[:, : len(line)] - line, axis=1) if len(line) > 1 else np.abs(x[:, 0] - line[0])
    sel = (kind == FLUID) & (surface == 1) & (across < h)
    return float(x[sel, -1].max()) if np.any(sel) else float("nan")


def frame_probe_values(case, x, v, p, rho, m, kind, surface):
    """The probe and gauge attributes of one frame, keyed as they are stored."""
    out = {}
    for probe in case.probes:
        values = sample_point(probe.point, x, v, p, rho, m, kind, case.h)
        out[f"probe.{probe.name}.p"] = values[0]
        for name, value in zip(VELOCITY_NAMES, values[1:]):
            out[f"probe.{probe.name}.{name}"] = value
    for gauge in case.gauges:
        out[f"gauge.{gauge.name}.height"] = gauge_height(gauge.line, x, kind, surface, case.h)
    return out
