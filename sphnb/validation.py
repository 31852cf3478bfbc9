"""Validation cases with their references and error metrics.

Each case (the validation cases shipped in sphnb.configs.validation, plus the paper's
splash) names its case file, its resolutions, the schemes it is run with and the function
that computes its error metrics from a run's own HDF5 frames. sphnb.validation_runs runs
them and writes the report; the references and what each metric means are in
docs/validation.md.
"""
import importlib.resources
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import references as ref
from .diagnostics import nearest_distance
from .features import case_tension
from .options import FLUID
from .output import list_frames, read_frame
from .physics.eos import hydrostatic_density, tait_pressure, tait_stiffness

G = ref.G


def shipped_case(relative):
    """Path of a case file shipped with sphnb (package data sphnb.configs), e.g.
    "validation/hydrostatic.toml"; it works from any directory after an install, and
    from a source checkout imported without installing."""
    try:
        root = importlib.resources.files("sphnb.configs")
    except ModuleNotFoundError:
        # imported straight from a source checkout (sphnb/ on sys.path, not installed):
        # the cases are the checkout's top-level configs/
        root = Path(__file__).resolve().parent.parent / "configs"
    path = root.joinpath(relative)
    if not path.is_file():
        raise FileNotFoundError(f"{relative}: no such case shipped with sphnb (in {path.parent})")
    return Path(str(path))

SCHEME_VARIANTS = {
    "riemann-reconstructed": ["physics.scheme=riemann-reconstructed"],  # the default
    "riemann-limited": ["physics.scheme=riemann-limited"],
    "riemann": ["physics.scheme=riemann"],
    "classic": ["physics.scheme=classic", "physics.alpha=0.1"],
}
# the default scheme alone, for the 3-D cases
DEFAULT_SCHEME = {"riemann-reconstructed": SCHEME_VARIANTS["riemann-reconstructed"]}
# the two surface-tension models, for the capillary cases
SURFACE_TENSION_MODELS = {"pairwise": ["physics.surface_tension_model=pairwise"],
                          "csf": ["physics.surface_tension_model=csf"]}
# what the free-surface options cost and buy, on top of the limited scheme: without free-slip
# walls and the kernel correction, with the one-evaluation integrator at its own stable step,
# and with shifting and density diffusion
FREE_SURFACE_VARIANTS = {
    "limited, no slip, uncorrected": ["physics.scheme=riemann-limited", "tank.free_slip=false",
                                      "physics.kernel_correction=false"],
    "limited, predictor-corrector at CFL 0.3": ["physics.scheme=riemann-limited",
                                                "time.integrator=predictor-corrector", "time.cfl=0.3"],
    "limited + shifting + diffusion": ["physics.scheme=riemann-limited", "physics.shifting=4",
                                       "physics.density_diffusion=0.1"],
}


def frames(path):
    """Yield (t, frame dict) for every frame of a run file."""
    for name, t, _ in list_frames(path):
        yield t, read_frame(path, name)


def _fluid(f):
    return f["kind"] == FLUID


# ------------------------------------------------------------------ metrics, one per case


def hydrostatic_metrics(path, case):
    """Interior pressure error against rho0 g (H - z), H from the fluid area (volume in 3-D),
    z the vertical coordinate."""
    t, f = list(frames(path))[-1]
    fl = _fluid(f)
    x, p = f["x"][fl], f["p"][fl]
    up = case.vertical
    lengths = case.tank.lengths
    depth = float(np.sum(f["m"][fl] / f["rho"][fl])) / math.prod(lengths[:-1])
    scale = case.physics.rho0 * G * depth
    h = case.h
    interior = (x[:, up] < depth - 2 * h) & case.tank.inside(x, 2 * h)
    diff = (p[interior] - case.physics.rho0 * G * (depth - x[interior, up])) / scale
    err = np.abs(diff)
    # rho0 g (H - y) is the pressure of an incompressible pool; the Tait fluid is denser below,
    # so its own equilibrium pressure is larger by up to g H / (2 c0^2) of rho0 g H (0.5 % at the
    # bottom of this tank at c0 = 31 m/s): the error against that profile is what converges
    ph = case.physics
    b = tait_stiffness(ph.rho0, ph.c0, ph.gamma)
    exact = tait_pressure(hydrostatic_density(depth - x[interior, up], ph.rho0, b, ph.gamma, G), ph.rho0, b, ph.gamma)
    diff_exact = (p[interior] - ph.background_pressure - exact) / scale
    outside = np.count_nonzero(~case.tank.inside(x, 0.0) | (x[:, up] < 0))
    # the noise: the spread of p - rho0 g (H - y) over the interior, apart from its mean offset
    return {"pressure_error_mean": float(np.mean(err)), "pressure_error_max": float(np.max(err)),
            "pressure_bias": float(np.mean(diff)), "pressure_noise": float(np.std(diff)),
            "pressure_error_mean_tait": float(np.mean(np.abs(diff_exact))),
            "pressure_noise_tait": float(np.std(diff_exact)),
            "max_speed_end": float(np.max(np.linalg.norm(f["v"][fl], axis=1))), "penetrations": int(outside), "t": t}


def dam_break_metrics(path, case):
    """Front x/a against T = t sqrt(2g/a) and column height h/(2a) against t sqrt(g/a)."""
    block = case.fluids[0]
    a = block.upper[0] - block.lower[0]
    dx = case.nearest_spacing
    up = case.vertical
    ts, fronts, heights, gap = [], [], [], math.inf
    for t, f in frames(path):
        x = f["x"][_fluid(f)]
        gap = min(gap, nearest_distance(x))
        bottom = x[:, up] < max(2 * dx, 0.05 * a)  # the surge tongue along the floor
        fronts.append(x[bottom, 0].max() if np.any(bottom) else 0.0)
        wall = x[:, 0] < max(2 * dx, 0.05 * a)
        heights.append(x[wall, up].max() + 0.5 * dx if np.any(wall) else 0.0)
        ts.append(t)
    ts, fronts, heights = map(np.asarray, (ts, fronts, heights))
    T = ts * math.sqrt(2 * G / a)
    Z = (fronts + 0.5 * dx) / a
    sel = ref.MARTIN_MOYCE_FRONT_T <= min(3.0, T[-1])
    z_sim = np.interp(ref.MARTIN_MOYCE_FRONT_T[sel], T, Z)
    z_ref = ref.MARTIN_MOYCE_FRONT_Z[sel]
    rms = float(np.sqrt(np.mean((z_sim - z_ref) ** 2)))
    span = float(z_ref.max() - z_ref.min())
    tau = ts * math.sqrt(G / a)
    selh = ref.MARTIN_MOYCE_HEIGHT_TAU <= tau[-1]
    h_sim = np.interp(ref.MARTIN_MOYCE_HEIGHT_TAU[selh], tau, heights / (2 * a))
    rms_h = float(np.sqrt(np.mean((h_sim - ref.MARTIN_MOYCE_HEIGHT_H[selh]) ** 2)))
    # the gate: the experiment's front lags an instantly released column; the delay of the
    # simulated front that fits the data best (0 to 0.8 in T) measures how much of the
    # difference a late start explains
    delays = np.linspace(0.0, 0.8, 161)
    fits = [np.sqrt(np.mean((np.interp(ref.MARTIN_MOYCE_FRONT_T[sel] - s, T, Z) - z_ref) ** 2)) for s in delays]
    best = int(np.argmin(fits))
    return {"front_rms_relative": rms / span, "front_rms": rms, "front_mean_bias": float(np.mean(z_sim - z_ref)),
            "height_rms": rms_h, "front_best_delay_T": float(delays[best]),
            "front_rms_relative_delayed": float(fits[best]) / span, "min_gap_over_dx": gap / dx,
            "front_T": T.tolist(), "front_Z": Z.tolist()}


def front_difference(a, b):
    """(RMS, largest difference) of two dam-break fronts (dam_break_metrics records): b's front
    x/a minus a's at the experiment's times up to T = 3 (both interpolated), the RMS relative to
    the data's range as dam_break_metrics measures against the data, the largest in x/a."""
    times = ref.MARTIN_MOYCE_FRONT_T[ref.MARTIN_MOYCE_FRONT_T <= min(3.0, a["front_T"][-1], b["front_T"][-1])]
    za = np.interp(times, a["front_T"], a["front_Z"])
    zb = np.interp(times, b["front_T"], b["front_Z"])
    span = float(ref.MARTIN_MOYCE_FRONT_Z.max() - ref.MARTIN_MOYCE_FRONT_Z.min())
    return float(np.sqrt(np.mean((zb - za) ** 2))) / span, float(np.max(np.abs(zb - za)))


def taylor_green_metrics(path, case):
    """Decay of max|u| and the L1 velocity error against the analytic vortex at t = 1 and 2."""
    block = case.fluids[0]
    amplitude = block.amplitude
    length = block.upper[0] - block.lower[0]
    nu = case.physics.viscosity / case.physics.rho0
    reynolds = amplitude * length / nu
    out = {}
    series_t, series_u = [], []
    for t, f in frames(path):
        v = f["v"][_fluid(f)]
        speed = float(np.max(np.linalg.norm(v, axis=1)))
        series_t.append(t)
        series_u.append(speed)
        for target in (1.0, 2.0):
            if abs(t - target) < 1e-9:
                exact = ref.taylor_green_velocity(f["x"][_fluid(f)], t, amplitude, reynolds, length)
                scale = amplitude * float(ref.taylor_green_decay(t, reynolds))
                out[f"decay_error_t{target:g}"] = abs(speed / scale - 1.0)
                out[f"l1_error_t{target:g}"] = float(np.mean(np.linalg.norm(v - exact, axis=1))) / scale
    out["max_speed_t"] = series_t
    out["max_speed"] = series_u
    out["reynolds"] = reynolds
    return out


def _droplet_centroid(f, mask):
    m = f["m"][mask]
    return (m @ f["x"][mask]) / m.sum()


def laplace_metrics(path, case):
    """sigma recovered from the pressure jump dp = (d - 1) sigma / R (sigma / R in 2-D, 2 sigma / R
    in 3-D) and the spurious speed.

    dp is the droplet's core pressure less that of the flat slab (the case's fluid block, if it
    has one; else 0), both averaged over the frames of the second half of the run: the Laplace
    law is the difference between a curved and a flat interface of the same model, and a single
    frame carries a few per cent of acoustic ringing. A second estimate, the droplet's core
    equation-of-state pressure plus the model's virial share at the last frame, is
    `sigma_virial` (for CSF it is the core pressure alone)."""
    from .output import read_run_attrs

    drop = case.droplets[0]
    radius = drop.radius
    up = case.vertical
    curvature = (case.dimension - 1) / radius  # of the sphere (circle): dp = sigma curvature
    slab = case.fluids[0] if case.fluids else None
    split = 0.5 * (slab.upper[up] + drop.centre[up] - radius) if slab is not None else -math.inf

    def cores(f):
        """The droplet's core (within R/2 of its centroid) and the slab's middle half."""
        fl = _fluid(f)
        in_drop = fl & (f["x"][:, up] > split)
        c = _droplet_centroid(f, in_drop)
        core = in_drop & (np.linalg.norm(f["x"] - c, axis=1) < 0.5 * radius)
        if slab is None:
            return core, None
        mid, half = 0.5 * (slab.lower[up] + slab.upper[up]), 0.25 * (slab.upper[up] - slab.lower[up])
        return core, fl & (f["x"][:, up] < split) & (np.abs(f["x"][:, up] - mid) < half)

    def mean_p(f, mask):
        return float(np.mean(f["p"][mask])) if np.any(mask) else math.nan

    all_frames = list(frames(path))
    t_end = all_frames[-1][0]
    drop_p, slab_p = [], []
    for t, f in all_frames:
        if t >= 0.5 * t_end:
            core, flat = cores(f)
            drop_p.append(mean_p(f, core))
            slab_p.append(0.0 if flat is None else mean_p(f, flat))
    # a frame whose droplet core is empty (a droplet that broke up or drifted through a periodic
    # side) has no core pressure: it is left out, and `core_frames` says how many frames counted
    dps = [a - b for a, b in zip(drop_p, slab_p) if math.isfinite(a - b)]
    t, f = all_frames[-1]
    fl = _fluid(f)
    core, _ = cores(f)
    p_eos = mean_p(f, core)
    dp_virial = p_eos
    strength = float(read_run_attrs(path).get("pair_strength", 0.0))
    if strength > 0 and np.any(core):  # the pairwise model's share of the mechanical pressure
        virial = case_tension(case).virial_pressure(f["x"][fl], f["rho"][fl], f["m"][fl], core[fl], case, strength)
        dp_virial = p_eos + float(np.mean(virial))
    sigma = case.physics.surface_tension
    dp = float(np.mean(dps)) if dps else math.nan
    finite = [p for p in drop_p if math.isfinite(p)]
    return {"sigma_recovered": dp / curvature, "sigma_error": abs(dp / curvature / sigma - 1.0),
            "sigma_virial": dp_virial / curvature, "eos_pressure": p_eos,
            "core_pressure_mean": float(np.mean(finite)) if finite else math.nan,
            "core_frames": len(dps), "frames_averaged": len(drop_p),
            "flat_pressure_mean": float(np.mean(slab_p)) if slab_p else math.nan,
            "spurious_speed": float(np.max(np.linalg.norm(f["v"][fl], axis=1))),
            "capillary_speed": math.sqrt(sigma / (case.physics.rho0 * radius)),
            "core_particles": int(np.count_nonzero(core)), "t": t}


def slab_surface_stress(f, case, strength):
    """The mechanical surface tension of a flat slab normal to the vertical axis, split into
    the pair force's share and the SPH pressure force's (Kirkwood & Buff 1949, the virial route):

        sigma = (1 / 2A) sum over pairs i < j of (r_n F_n - <r_t F_t>),

    r = x_i - x_j (nearest periodic image), F the force on i from j, n the slab's normal, <.>
    the mean over the tangential axes, A the slab's cross-section (its width in 2-D), and two
    surfaces. The pair force is F(r) e_ij of the pairwise model; the pressure force is
    -2 V_i V_j p*_ij grad_i W_ij (docs/method.md, "Balance equations") with p* = (p_i + p_j) / 2,
    the interface pressure of a pair at rest (docs/method.md, "Surface tension", surface stress). A lattice in equilibrium has the normal stress of
    its bulk zero, so what remains is the surface's stress. Fluid particles only."""
    from .physics.kernel import wendland_dw_over_r_values
    from .physics.pairwise import pair_force_values, pair_range

    fl = _fluid(f)
    x, p, vol = f["x"][fl], f["p"][fl], f["m"][fl] / f["rho"][fl]
    dim, up, h = case.dimension, case.vertical, case.h
    lengths = np.asarray(case.tank.lengths, dtype=float)
    periodic = np.asarray(case.tank.periodic, dtype=bool)
    tangential = [a for a in range(dim) if a != up]
    r_range = pair_range(case)
    shares = np.zeros(2)  # pair, pressure: sum over i and j (each pair twice)
    for i in range(len(x)):
        d = x[i] - x
        d -= np.where(periodic, lengths * np.round(d / lengths), 0.0)
        r = np.sqrt(np.sum(d * d, axis=1))
        near = (r > 0.0) & (r < max(2.0 * h, r_range))
        d, r = d[near], r[near]
        lever = d[:, up] ** 2 - np.mean(d[:, tangential] ** 2, axis=1)  # r_n^2 - <r_t^2>
        pair = pair_force_values(r, r_range, strength) / r  # F_ij = pair * d (repulsive > 0)
        dw_over_r = wendland_dw_over_r_values(r, h, dim)  # grad_i W_ij = dw_over_r d
        pressure = -2.0 * vol[i] * vol[near] * 0.5 * (p[i] + p[near]) * dw_over_r
        shares += (np.sum(lever * pair), np.sum(lever * pressure))
    area = float(np.prod(lengths[tangential]))
    return shares / (2.0 * 2.0 * area)


def slab_tension_metrics(path, case):
    """The flat slab's surface tension and its two shares (slab_surface_stress) over sigma: at
    the start, and averaged over the frames of the second half of the run."""
    from .output import read_run_attrs

    strength = float(read_run_attrs(path).get("pair_strength", 0.0))
    sigma = case.physics.surface_tension
    all_frames = list(frames(path))
    t_end = all_frames[-1][0]
    start = slab_surface_stress(all_frames[0][1], case, strength) / sigma
    late = np.mean([slab_surface_stress(f, case, strength) for t, f in all_frames if t >= 0.5 * t_end],
                   axis=0) / sigma
    total = float(np.sum(late))
    return {"tension_error": abs(total - 1.0), "tension": total, "pair_share": float(late[0]),
            "pressure_share": float(late[1]), "tension_start": float(np.sum(start)),
            "pair_share_start": float(start[0]), "pressure_share_start": float(start[1]), "t": t_end}


def oscillation_metrics(path, case):
    """Period and decay of the mode-n deformation s(t) = <r^n cos(n theta)> about the centroid
    (n = the droplet's `mode`, 2 when it has none: s = <(x-xc)^2 - (y-yc)^2>)."""
    drop = case.droplets[0]
    n = drop.mode or 2
    ts, ss, total, kinetic = [], [], [], []
    for t, f in frames(path):
        fl = _fluid(f)
        d = f["x"][fl] - _droplet_centroid(f, fl)
        m = f["m"][fl]
        ts.append(t)
        r_n_cos = np.real((d[:, 0] + 1j * d[:, 1]) ** n)  # r^n cos(n theta)
        ss.append(float(m @ r_n_cos / m.sum()))
        total.append(f["attrs"]["total_energy"])
        kinetic.append(f["attrs"]["kinetic_energy"])
    ts, ss = np.asarray(ts), np.asarray(ss)
    ss = ss - ss[0]  # the lattice's own anisotropy is not deformation
    theory = ref.droplet_mode_period(n, case.physics.surface_tension, case.physics.rho0, drop.radius,
                                     case.dimension)
    out = {"mode": n, "period_theory": theory, "deformation_t": ts.tolist(), "deformation": ss.tolist(),
           # the largest rise of kinetic + elastic + surface energy, against the initial kinetic energy
           "energy_growth": (max(total) - total[0]) / kinetic[0] if kinetic[0] > 0 else math.nan,
           "viscous_decay_theory": ref.droplet_viscous_decay(n, case.physics.viscosity / case.physics.rho0, drop.radius,
                                                             case.dimension)}
    fit = fit_damped_oscillation(ts, ss, 2.0 * math.pi / theory)
    out.update(fit)
    # s = <r^n cos n theta> of a disc whose surface is R (1 + e cos n theta) is e R^n: e, the relative amplitude
    out["amplitude_over_radius"] = fit["amplitude"] / drop.radius ** n if case.dimension == 2 else math.nan
    out["periods_recorded"] = periods_recorded(fit, ts[-1] - ts[0])
    if is_oscillation(fit, ts[-1] - ts[0]):
        out["period_error"] = abs(fit["period"] / theory - 1.0)
    else:  # noise or a drift, not a mode-2 oscillation: no period to compare
        out["period_error"] = math.inf
    return out


def fit_circle(x):
    """(centre, radius) of the least-squares circle through the points x (N, 2) (Kasa's fit)."""
    a = np.column_stack([2.0 * x[:, 0], 2.0 * x[:, 1], np.ones(len(x))])
    b = np.sum(x * x, axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    return np.array([cx, cy]), float(math.sqrt(c + cx * cx + cy * cy))


def contact_angle_metrics(path, case):
    """The static contact angle of a drop on the floor: the circle fitted to the flagged
    free-surface particles more than 2h above the floor, its radius taken half a spacing
    beyond them (the surface lies there), gives cos(theta) = -y_c / rho (theta through the
    liquid), from the last frame; with the prescribed floor angle and the largest speed."""
    t, f = list(frames(path))[-1]
    up = case.vertical
    surface = _fluid(f) & (f["surface"] > 0) & (f["x"][:, up] > 2.0 * case.h)
    centre, radius = fit_circle(f["x"][surface][:, [0, up]])
    radius += 0.5 * case.lattice.spacing
    angle = math.degrees(math.acos(max(-1.0, min(1.0, -centre[1] / radius))))
    prescribed = case.tank.contact_angle_floor
    fl = _fluid(f)
    return {"contact_angle": angle, "prescribed_angle": prescribed, "angle_error_deg": abs(angle - prescribed),
            "cap_radius": radius, "surface_particles": int(np.count_nonzero(surface)),
            "max_speed_end": float(np.max(np.linalg.norm(f["v"][fl], axis=1))), "t": t}


def elliptical_drop_metrics(path, case):
    """Semi-axes from the second moments (a uniform ellipse has <x^2> = a^2 / 4) against
    Monaghan's exact drop, the centre pressure fitted to P0 (1 - x^2/a^2 - y^2/b^2), and the
    kinetic energy, which the exact (inviscid, incompressible) drop keeps."""
    drop = case.droplets[0]
    rate = -drop.velocity_gradient[0][0]
    ts = [t for _, t, _ in list_frames(path)]
    a, b, p0 = ref.elliptical_drop(ts, drop.radius, rate, case.physics.rho0)  # one integration, every frame
    a_sph, b_sph, p0_fit, first, gap, kinetic = [], [], [], None, math.inf, []
    for k, (t, f) in enumerate(frames(path)):
        fl = _fluid(f)
        m = f["m"][fl]
        kinetic.append(0.5 * float(m @ np.sum(f["v"][fl] ** 2, axis=1)))
        gap = min(gap, nearest_distance(f["x"][fl]))
        d = f["x"][fl] - _droplet_centroid(f, fl)
        second = (m @ (d * d)) / m.sum()
        if first is None:  # the lattice disc's own moments stand for the circle of radius R
            first = second
        shape = 1.0 - d[:, 0] ** 2 / a[k] ** 2 - d[:, 1] ** 2 / b[k] ** 2
        p = f["p"][fl] - case.physics.background_pressure
        a_sph.append(drop.radius * math.sqrt(second[0] / first[0]))
        b_sph.append(drop.radius * math.sqrt(second[1] / first[1]))
        p0_fit.append(float(shape @ p / (shape @ shape)))
    b_err = np.abs(np.asarray(b_sph) / b - 1.0)
    late = np.asarray(ts) >= 0.5 * ts[-1]  # after the start-up, when the pressure has built up
    return {"semi_major_error_end": float(b_err[-1]), "kinetic_energy_loss": 1.0 - kinetic[-1] / kinetic[0],
            "area_error_end": float(a_sph[-1] * b_sph[-1] / drop.radius ** 2 - 1.0),
            # the drop starts at p = 0, not at the exact P0 = rho R^2 A^2 / 2, so its pressure rings
            # acoustically about the exact one: the error of the mean and the size of the ringing
            "centre_pressure_error": float(abs(np.mean(np.asarray(p0_fit)[late]) / np.mean(p0[late]) - 1.0)),
            "centre_pressure_ringing": float(np.std(np.asarray(p0_fit)[late] - p0[late]) / np.mean(p0[late])),
            "min_gap_over_dx": gap / case.nearest_spacing,
            "t": ts, "a": a_sph, "b": b_sph, "a_exact": a.tolist(), "b_exact": b.tolist(),
            "centre_pressure": p0_fit, "centre_pressure_exact": p0.tolist()}

# a deformation history counts as a mode-2 oscillation when the damped cosine explains
# this share of its variance
OSCILLATION_MIN_R2 = 0.9
# ... and when the record holds at least this many fitted periods (a slow drift fits too)
OSCILLATION_MIN_PERIODS = 1.5


def periods_recorded(fit, duration):
    return float(duration / fit["period"]) if fit["period"] > 0 else 0.0


def is_oscillation(fit, duration):
    """Whether a fit_damped_oscillation result over a record of `duration` is an oscillation:
    it explains the signal and the record holds enough of its periods."""
    return fit["fit_r2"] >= OSCILLATION_MIN_R2 and periods_recorded(fit, duration) >= OSCILLATION_MIN_PERIODS


def fit_damped_oscillation(t, s, omega_guess):
    """Least-squares fit s(t) = e^(-lambda t) (a cos wt + b sin wt) + c.

    For each (w, lambda) on a grid (w from 0.3 to 3 times the guess, lambda from -2 to
    10 times the guess's inviscid scale) the amplitudes are linear; the best pair is
    refined on a finer grid around it. Returns period, decay_rate, amplitude and
    fit_r2 (share of the variance of s explained). Zero crossings alone were misled by
    high-frequency lattice noise (docs/validation.md)."""
    var = float(np.sum((s - s.mean()) ** 2))
    if var == 0.0 or len(t) < 8:
        return {"period": math.nan, "decay_rate": math.nan, "amplitude": 0.0, "fit_r2": 0.0}

    def residual(w, lam):
        e = np.exp(-lam * t)
        basis = np.column_stack([e * np.cos(w * t), e * np.sin(w * t), np.ones_like(t)])
        coef, *_ = np.linalg.lstsq(basis, s, rcond=None)
        return float(np.sum((basis @ coef - s) ** 2)), coef

    best = None
    ws = np.linspace(0.3, 3.0, 271) * omega_guess
    lams = np.linspace(-0.2, 1.0, 61) * omega_guess
    for _ in range(3):
        for w in ws:
            for lam in lams:
                r, coef = residual(w, lam)
                if best is None or r < best[0]:
                    best = (r, w, lam, coef)
        dw, dl = ws[1] - ws[0], lams[1] - lams[0]
        ws = np.linspace(best[1] - dw, best[1] + dw, 41)
        lams = np.linspace(best[2] - dl, best[2] + dl, 41)
    r, w, lam, coef = best
    return {"period": float(2.0 * math.pi / w), "decay_rate": float(lam),
            "amplitude": float(math.hypot(coef[0], coef[1])), "fit_r2": 1.0 - r / var}


def splash_metrics(path, case):
    """Free fall before contact, early crater penetration speed, mass, area and energy."""
    all_frames = list(frames(path))
    f0 = all_frames[0][1]
    up = case.vertical
    drop = (f0["kind"] == FLUID) & (f0["x"][:, up] > case.fluids[0].upper[up] + 0.5 * case.nearest_spacing)
    y0 = case.droplets[0].centre[up]
    v0 = -case.droplets[0].velocity[up]  # downwards
    g = case.gravity_magnitude
    gap = y0 - case.droplets[0].radius - case.fluids[0].upper[up]
    t_contact = ref.splash_contact_time(gap, g, v0)
    impact = ref.splash_impact_speed(gap, g, v0)
    fall_err, pen_t, pen_y = 0.0, [], []
    a0 = all_frames[0][1]["attrs"]
    mass_drift, area_drift, gap = 0.0, 0.0, math.inf
    for t, f in all_frames:
        gap = min(gap, nearest_distance(f["x"][_fluid(f)]))
        if t < t_contact - 0.02:
            yc = _droplet_centroid(f, drop)[up]
            fall_err = max(fall_err, abs(yc - (y0 - v0 * t - 0.5 * g * t * t)))
        if t_contact + 0.01 <= t <= t_contact + 0.08:
            pen_t.append(t)
            pen_y.append(float(np.min(f["x"][drop, up])))
        a = f["attrs"]
        mass_drift = max(mass_drift, abs(a["mass"] / a0["mass"] - 1.0))
        area_drift = max(area_drift, abs(a["fluid_area"] / a0["fluid_area"] - 1.0))
    speed = -float(np.polyfit(pen_t, pen_y, 1)[0]) if len(pen_t) >= 3 else math.nan
    last = all_frames[-1][1]["attrs"]
    e0 = a0["total_energy"]
    return {"free_fall_error": fall_err, "free_fall_error_per_spacing": fall_err / case.nearest_spacing,
            "penetration_speed": speed, "penetration_over_half_impact": speed / (0.5 * impact),
            "penetration_error": abs(speed / (0.5 * impact) - 1.0), "mass_drift": mass_drift,
            "area_drift_max": area_drift, "energy_dissipated": e0 - last["total_energy"],
            "droplet_kinetic_at_impact": 0.5 * float(np.sum(f0["m"][drop])) * impact ** 2,
            "min_gap_over_dx": gap / case.nearest_spacing, "t_end": all_frames[-1][0]}


# ------------------------------------------------------------------ the registry


@dataclass
class ValidationCase:
    name: str
    config: str
    metric: object
    primary: str  # the error metric plotted against wall time
    target: float  # the target the primary metric should meet (same units)
    resolutions: list  # (label, nearest spacing dx, overrides)
    schemes: dict = field(default_factory=lambda: dict(SCHEME_VARIANTS))
    description: str = ""
    extra: tuple = ()  # further metrics shown in the table


def _res(spacings):
    """(label, dx, overrides) for each lattice spacing."""
    return [(f"dx={s:g}", s, [f"lattice.spacing={s}"]) for s in spacings]


CASES = {
    "hydrostatic": ValidationCase(
        "hydrostatic", "validation/hydrostatic.toml", hydrostatic_metrics, "pressure_error_mean", 0.005,
        _res([0.04, 0.02, 0.01]), schemes={**SCHEME_VARIANTS, **FREE_SURFACE_VARIANTS},
        description="interior |p - rho0 g (H-y)| / (rho0 g H), mean",
        extra=("pressure_noise", "pressure_error_mean_tait", "max_speed_end")),
    "dam_break": ValidationCase(
        "dam_break", "validation/dam_break.toml", dam_break_metrics, "front_rms_relative", 0.04,
        _res([0.0125, 0.00625, 0.003125]), schemes={**SCHEME_VARIANTS, **FREE_SURFACE_VARIANTS},
        description="RMS of x/a against Martin & Moyce up to T = 3, / data range",
        extra=("front_best_delay_T", "front_rms_relative_delayed", "height_rms", "min_gap_over_dx")),
    "taylor_green": ValidationCase(
        "taylor_green", "validation/taylor_green.toml", taylor_green_metrics, "decay_error_t2", 0.05,
        _res([0.04, 0.02, 0.01]),
        schemes={"riemann-reconstructed": ["physics.scheme=riemann-reconstructed"],
                 "riemann-limited": ["physics.scheme=riemann-limited"], "riemann": ["physics.scheme=riemann"],
                 "classic": ["physics.scheme=classic"]},
        description="|max|u| / (U e^(bt)) - 1| at t = 2 (classic without artificial viscosity)"),
    "laplace": ValidationCase(
        "laplace", "validation/laplace.toml", laplace_metrics, "sigma_error", 0.02,
        _res([0.01, 0.005, 0.0025]),  # R/dx = 15, 30, 60
        schemes={"pairwise": ["physics.surface_tension_model=pairwise"],
                 "pairwise mean-field": ["physics.surface_tension_model=pairwise",
                                         "physics.surface_tension_calibration=mean-field"],
                 "pairwise, range 2h": ["physics.surface_tension_model=pairwise", "physics.surface_tension_range=2.0"],
                 "csf": ["physics.surface_tension_model=csf"]},
        description="|sigma from (dp_droplet - dp_flat) R / sigma - 1|",
        extra=("spurious_speed", "sigma_virial")),
    "flat_slab": ValidationCase(
        "flat_slab", "validation/flat_slab.toml", slab_tension_metrics, "tension_error", 0.02,
        _res([0.01, 0.005]),  # a slab 20 and 40 spacings thick
        schemes={f"pairwise, range {r:g}h": [f"physics.surface_tension_range={r}"] for r in (1.0, 1.5, 2.0)},
        description="|mechanical surface tension of a flat slab (pair and pressure shares) / sigma - 1|",
        extra=("pair_share", "pressure_share", "tension_start")),
    "oscillating_droplet": ValidationCase(
        "oscillating_droplet", "validation/oscillating_droplet.toml", oscillation_metrics, "period_error", 0.05,
        _res([0.01, 0.0075, 0.005]),
        schemes=SURFACE_TENSION_MODELS,
        description="|T / T_theory - 1| for mode 2"),
    "sessile_drop": ValidationCase(
        "sessile_drop", "validation/sessile_drop.toml", contact_angle_metrics, "angle_error_deg", 3.0,
        _res([0.01, 0.004]),  # the cap's radius over dx: 11 to 17, and 22 to 43
        schemes={f"{angle} deg": [f"tank.contact_angle={angle}"] for angle in (60, 90, 120)},
        description="|theta - theta_wall| in degrees, the circle fitted to the free surface away from the floor",
        extra=("contact_angle", "max_speed_end")),
    "elliptical_drop": ValidationCase(
        "elliptical_drop", "validation/elliptical_drop.toml", elliptical_drop_metrics, "semi_major_error_end",
        0.02, _res([0.01, 0.005, 0.0025]),  # R/dx = 10, 20, 40
        description="|b / b_exact - 1| at A t = 0.8, b the semi-major axis (Monaghan 1994)",
        extra=("kinetic_energy_loss", "area_error_end", "centre_pressure_error", "centre_pressure_ringing",
               "min_gap_over_dx")),
    "hydrostatic_3d": ValidationCase(
        "hydrostatic_3d", "validation/hydrostatic3d.toml", hydrostatic_metrics, "pressure_error_mean", 0.01,
        _res([0.05, 0.025]), schemes=DEFAULT_SCHEME,
        description="3-D cube tank: interior |p - rho0 g (H-z)| / (rho0 g H), mean",
        extra=("pressure_noise", "pressure_error_mean_tait", "max_speed_end")),
    "dam_break_slab_3d": ValidationCase(
        "dam_break_slab_3d", "validation/dam_break_slab3d.toml", dam_break_metrics, "front_rms_relative", 0.04,
        _res([0.025, 0.0125]), schemes=DEFAULT_SCHEME,
        description="3-D slab, periodic across: RMS of x/a against Martin & Moyce up to T = 3, / data range",
        extra=("front_best_delay_T", "height_rms", "min_gap_over_dx")),
    "dam_break_column_3d": ValidationCase(
        "dam_break_column_3d", "validation/dam_break_column3d.toml", dam_break_metrics, "front_rms_relative",
        math.nan, _res([0.025, 0.0125]), schemes=DEFAULT_SCHEME,
        description="3-D square column spreading in x and y: its x front against Martin & Moyce's 2-D column",
        extra=("height_rms", "min_gap_over_dx")),
    "laplace_3d": ValidationCase(
        "laplace_3d", "validation/laplace3d.toml", laplace_metrics, "sigma_error", 0.03,
        _res([0.03, 0.02]),  # R/dx = 5, 7.5
        schemes=SURFACE_TENSION_MODELS,
        description="3-D: |sigma from (dp_droplet - dp_flat) R / (2 sigma) - 1|",
        extra=("spurious_speed", "sigma_virial")),
    "oscillating_droplet_3d": ValidationCase(
        "oscillating_droplet_3d", "validation/oscillating_droplet3d.toml", oscillation_metrics, "period_error", 0.05,
        _res([0.0125, 0.01]),  # R/dx = 8, 10
        schemes=SURFACE_TENSION_MODELS,
        description="3-D: |T / T_theory - 1| for mode 2, omega^2 = 8 sigma / (rho R^3)"),
    "splash": ValidationCase(
        "splash", "splash.toml", splash_metrics, "penetration_error", math.nan,
        [(f"dx={s:g}", s, [f"lattice.spacing={s}", "smoothing.ratio=1.84", "output.times=[]",
                            "output.interval=0.01", "time.end=0.6"])
         for s in (0.04, 0.028, 0.02)],
        description="|crater penetration speed / (U/2) - 1| (Berberovic et al. 2009: about U/2)"),
}
