"""Scene building: turn a validated Case into particles.

Fluid bodies are filled from a lattice (docs/method.md, "Notation", and docs/case-file.md's
"The paper's case"): `square` (2-D) and `cubic` (3-D) are one lattice of the given
spacing; `staggered` (2-D) and `bcc` (3-D, body-centred cubic) are two interleaved
lattices offset by half a spacing on every axis, so the nearest-neighbour distance is
spacing sqrt(d)/2 and each particle stands for spacing^d / 2. Pools use a lattice
anchored to the tank so that blocks tile their area (volume) exactly; droplets use a
lattice centred on the droplet, which keeps the drop mirror-symmetric about its
vertical axis (every vertical plane through its centre along a lattice axis).

Walls are either dummy particles in layers covering the kernel support below
and beside the tank (Adami, Hu & Adams 2012) or the paper's single row (sheet, in
3-D) of repulsive boundary particles. The vertical axis is the last one.
"""
import math
from dataclasses import dataclass

import numpy as np

from .case import CaseError
from .features import case_tension
from .grid import make_grid_spec, wrap_into_period
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL, VelocityField, WallModel
from .physics.eos import RHO_HIGH, RHO_LOW, hydrostatic_density, tait_density, tait_stiffness
from .physics.kernel import SUPPORT


@dataclass
class Scene:
    """Initial particle arrays (fluid first, then walls) and wall parameters."""

    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    m: np.ndarray
    kind: np.ndarray
    material: np.ndarray  # int8 material ids (physics.eos): the case's one fluid, and the walls, are 0
    wall_layers: int
    wall_spacing: float  # dummy-wall lattice spacing or repulsive-row spacing (m)
    repulsive_r0: float  # Lennard-Jones cut-off distance (m), repulsive walls only
    repulsive_strength: float  # Lennard-Jones D (m^2/s^2), repulsive walls only
    grid: object  # GridSpec

    @property
    def n(self):
        return self.x.shape[0]

    @property
    def n_fluid(self):
        return int(np.count_nonzero(self.kind == FLUID))

    @property
    def n_wall(self):
        return self.n - self.n_fluid


def lattice_points(kind, spacing, lower, upper, anchor):
    """Lattice points inside the half-open box [lower, upper) for a lattice through `anchor`,
    sorted by the vertical coordinate, then by the others (the last axis first)."""
    dim = len(lower)
    offsets = [(0.0,) * dim]
    if kind.centred:
        offsets.append((0.5 * spacing,) * dim)
    pts = []
    eps = 1e-9 * spacing
    for offset in offsets:
        axes = []
        for a in range(dim):
            origin = anchor[a] + offset[a]
            i0 = math.ceil((lower[a] - origin - eps) / spacing)
            i1 = math.ceil((upper[a] - origin - eps) / spacing)
            axes.append(origin + spacing * np.arange(i0, i1))
        grids = np.meshgrid(*axes, indexing="ij")
        pts.append(np.column_stack([g.ravel() for g in grids]))
    p = np.concatenate(pts)
    # stable, readable order: by row (layer), then along the row
    return p[np.lexsort(tuple(p[:, a] for a in range(dim)))]


def block_particles(case, block):
    """Particles of a rectangular (cuboid) fluid block on the tank-anchored lattice."""
    s = case.lattice.spacing
    quarter = 0.25 * s if case.lattice.kind.centred else 0.5 * s
    return lattice_points(case.lattice.kind, s, block.lower, block.upper, (quarter,) * case.dimension)


def droplet_particles(case, droplet):
    """Particles of a circular (spherical) droplet on a lattice centred on the droplet."""
    s = case.lattice.spacing
    c = np.asarray(droplet.centre, float)
    r = droplet.radius
    if case.lattice.kind.centred:
        anchor = c  # the two sub-lattices swap under reflection through a plane of the centre
    else:
        anchor = c + 0.5 * s  # cell-centred, symmetric about the centre
    pts = lattice_points(case.lattice.kind, s, c - r - s, c + r + s, anchor)
    d2 = np.sum((pts - c) ** 2, axis=1)
    return pts[d2 < r * r * (1.0 - 1e-12)]


def hydrostatic_block_density(case, z, top):
    """rho(z) = rho0 (1 + rho0 g (H - z)/B)^(1/gamma) (docs/method.md, "Equation of state"), z the
    vertical coordinate."""
    ph = case.physics
    b = tait_stiffness(ph.rho0, ph.c0, ph.gamma)
    return hydrostatic_density(np.maximum(top - z, 0.0), ph.rho0, b, ph.gamma, -ph.gravity[-1])


def _wall_axis(length, spacing, layers, periodic):
    """One horizontal axis of the dummy walls: the coordinates of the columns (the corner
    columns below 0, the tank's, the corner columns beyond length), their widths, and each
    column's layer (-1 inside the tank, k for the k-th layer outside)."""
    n = max(1, round(length / spacing))
    inside = length / n
    corner = 0 if periodic else layers  # no corner columns where the side walls are periodic
    coords = np.concatenate([-(np.arange(corner)[::-1] + 0.5) * spacing, (np.arange(n) + 0.5) * inside,
                             length + (np.arange(corner) + 0.5) * spacing])
    widths = np.concatenate([np.full(corner, spacing), np.full(n, inside), np.full(corner, spacing)])
    layer = np.concatenate([np.arange(corner)[::-1], np.full(n, -1), np.arange(corner)])
    return coords, widths, layer


def _horizontal_columns(axes):
    """The columns of the walls' horizontal grid, x fastest: positions, areas (widths in 2-D)
    and ring (the outermost layer a column lies in, -1 inside the tank)."""
    grids, widths, layers = ([g.ravel() for g in np.meshgrid(*[a[k] for a in axes], indexing="xy")]
                             for k in range(3))
    return np.column_stack(grids), np.prod(widths, axis=0), np.max(layers, axis=0)


def dummy_wall_particles(case):
    """Layers of dummy particles below and beside the tank, covering the support 2h.

    Spacing dw = (particle area or volume)^(1/d) so wall and fluid number densities match;
    the tangential spacing is adjusted so that the rows tile each wall exactly. The floor's
    layers reach under the corner (edge) columns; the side walls stand on every column of
    the horizontal grid outside the tank, up to the tank's height.
    Returns positions, per-particle area (volume), layer count and spacing.
    """
    dim = case.dimension
    dw = case.particle_area ** (1.0 / dim)
    layers = case.tank.layers or math.ceil(SUPPORT * case.h / dw)
    lengths = case.tank.lengths
    periodic = case.tank.periodic
    H = lengths[-1]
    axes = [_wall_axis(lengths[a], dw, layers, periodic[a]) for a in range(dim - 1)]
    columns, column_area, ring = _horizontal_columns(axes)
    nz = max(1, round(H / dw))
    sz = H / nz
    pts, volume = [np.zeros((0, dim))], [np.zeros(0)]
    if not periodic[-1]:
        for k in range(layers):  # the floor, corner columns included
            pts.append(np.column_stack([columns, np.full(len(columns), -(k + 0.5) * dw)]))
            volume.append(column_area * dw)
    zs = (np.arange(nz) + 0.5) * sz
    for k in range(layers):  # the side walls, ring by ring, each column up to the tank height
        for c in np.flatnonzero(ring == k):
            pts.append(np.column_stack([np.tile(columns[c], (nz, 1)), zs]))
            volume.append(np.full(nz, column_area[c] * sz))
    return np.concatenate(pts), np.concatenate(volume), layers, dw


def repulsive_wall_particles(case):
    """The paper's single row of boundary particles along the bottom and the sides (in 3-D, a
    sheet of them on the floor and on the four side walls)."""
    dim = case.dimension
    lengths = case.tank.lengths
    periodic = case.tank.periodic
    H = lengths[-1]
    ds = case.tank.repulsive_spacing or 0.5 * case.lattice.spacing
    nodes, edge = [], []
    for a in range(dim - 1):
        n = max(1, round(lengths[a] / ds))
        x = np.linspace(0.0, lengths[a], n + 1)[: n if periodic[a] else n + 1]
        nodes.append(x)
        on_wall = np.zeros(len(x), bool) if periodic[a] else (np.isclose(x, 0.0) | np.isclose(x, lengths[a]))
        edge.append(on_wall)
    columns = np.column_stack([g.ravel() for g in np.meshgrid(*nodes, indexing="xy")])
    on_side = np.logical_or.reduce([w.ravel() for w in np.meshgrid(*edge, indexing="xy")])
    ny = max(1, round(H / ds))
    parts = [np.zeros((0, dim))]
    if not periodic[-1]:
        parts.append(np.column_stack([columns, np.zeros(len(columns))]))
    zs = np.linspace(0.0, H, ny + 1)[1:]
    for c in np.flatnonzero(on_side):
        parts.append(np.column_stack([np.tile(columns[c], (ny, 1)), zs]))
    return np.concatenate(parts), lengths[0] / max(1, round(lengths[0] / ds))


def linear_velocity(v0, gradient, centre, p):
    """v = v0 + G (x - centre)."""
    g = np.asarray(gradient, float)
    return np.asarray(v0, float) + (p - np.asarray(centre, float)) @ g.T


def mode_velocity(mode, speed, radius, centre, p):
    """The potential flow of surface mode n about a 2-D droplet's centre: the gradient of
    r^n cos(n theta), scaled to the speed U at r = R: U (r/R)^(n-1) (cos (n-1) theta, -sin (n-1) theta)."""
    d = p - np.asarray(centre, float)
    r = np.hypot(d[:, 0], d[:, 1])
    theta = np.arctan2(d[:, 1], d[:, 0])
    scale = speed * (r / radius) ** (mode - 1)
    return np.column_stack([scale * np.cos((mode - 1) * theta), -scale * np.sin((mode - 1) * theta)])


def taylor_green_velocity(amplitude, lower, width, p):
    """u = -A cos(kx) sin(ky), v = A sin(kx) cos(ky) with k = 2 pi / width (docs/validation.md),
    x and y measured from the block's lower corner."""
    k = 2.0 * math.pi / width
    x = p[:, 0] - lower[0]
    y = p[:, 1] - lower[1]
    return amplitude * np.column_stack([-np.cos(k * x) * np.sin(k * y), np.sin(k * x) * np.cos(k * y)])


def taylor_green_pressure(amplitude, rho0, lower, width, p):
    """p = -rho0 A^2/4 (cos 2kx + cos 2ky): the pressure that holds the vortex array in
    balance (u . grad u = -grad p / rho). Without it the particles start out of
    equilibrium and the vortices shed their energy into sound waves."""
    k = 2.0 * math.pi / width
    x = p[:, 0] - lower[0]
    y = p[:, 1] - lower[1]
    return -0.25 * rho0 * amplitude**2 * (np.cos(2.0 * k * x) + np.cos(2.0 * k * y))


def block_density(case, block, p):
    """Initial density of a fluid block: hydrostatic under gravity, the Tait density of
    the Taylor-Green pressure for that field, otherwise that of the cohesion pressure (rho0
    without pairwise surface tension). A hydrostatic block does not add the cohesion pressure
    (18 Pa in the paper's pool, against 9.8 kPa at its floor)."""
    ph = case.physics
    if block.hydrostatic and ph.gravity[-1] < 0.0:
        return hydrostatic_block_density(case, p[:, -1], block.upper[-1])
    if block.velocity_field == VelocityField.TAYLOR_GREEN:
        width = block.upper[0] - block.lower[0]
        return density_at_pressure(case, taylor_green_pressure(block.amplitude, ph.rho0, block.lower, width, p))
    return np.full(len(p), float(density_at_pressure(case, cohesion_pressure(case))))


def block_velocity(block, p):
    if block.velocity_field == VelocityField.TAYLOR_GREEN:
        width = block.upper[0] - block.lower[0]
        return np.asarray(block.velocity, float) + taylor_green_velocity(block.amplitude, block.lower, width, p)
    if block.velocity_field == VelocityField.LINEAR:
        centre = 0.5 * (np.asarray(block.lower) + np.asarray(block.upper))
        return linear_velocity(block.velocity, block.velocity_gradient, centre, p)
    return np.tile(np.asarray(block.velocity, float), (len(p), 1))


def density_at_pressure(case, p):
    """The Tait density of pressure p (sphnb.physics.eos)."""
    ph = case.physics
    return tait_density(p, ph.rho0, tait_stiffness(ph.rho0, ph.c0, ph.gamma), ph.gamma)


def case_pair_strength(case):
    """The pairwise strength s of the case's sigma (0 for the other models and without surface
    tension)."""
    return case_tension(case).strength(case)


def cohesion_pressure(case):
    """The equation-of-state pressure that holds off the surface-tension model's cohesion in a
    body at rest (the pairwise model's; 0 for the others)."""
    return case_tension(case).cohesion_pressure(case)


def droplet_pressure(case, droplet):
    """The equation-of-state pressure of a droplet at rest in mechanical equilibrium: its
    Laplace pressure sigma (d - 1) / R plus the cohesion pressure (0 without surface tension)."""
    return case_tension(case).start_pressure(case, droplet.radius)


def droplet_density(case, droplet):
    """The Tait density of droplet_pressure; rho0 without surface tension."""
    if case.physics.surface_tension <= 0.0:
        return case.physics.rho0
    return float(density_at_pressure(case, droplet_pressure(case, droplet)))


def _g(x):
    return f"{x:.6g}"


def check_start_pressures(case):
    """Refuse, in one line, a body whose equilibrium start (a droplet's Laplace pressure, and the
    pairwise model's cohesion pressure in droplets and blocks that are not hydrostatic) needs a
    density outside the run's sane bounds: the first step would stop."""
    rho0 = case.physics.rho0

    def sane(rho):
        return math.isfinite(rho) and RHO_LOW * rho0 <= rho <= RHO_HIGH * rho0

    bounds = f"outside the run's sane bounds {RHO_LOW:g} to {RHO_HIGH:g} rho0: lower the surface tension or raise physics.c0"
    cohesion = cohesion_pressure(case)
    rho = float(density_at_pressure(case, cohesion))
    if cohesion != 0.0 and not sane(rho):
        raise CaseError(f"{case.source}: the pairwise surface tension's cohesion pressure (from "
                        f"physics.surface_tension = {case.physics.surface_tension!r}) is {_g(cohesion)} Pa, which "
                        f"needs rho = {_g(rho)} kg/m^3 at rest, {bounds}")
    for i, drop in enumerate(case.droplets):
        rho = droplet_density(case, drop)
        if not sane(rho):
            raise CaseError(f"{case.source}: droplet[{i}]: its equilibrium start pressure (sigma / R from "
                            f"physics.surface_tension = {case.physics.surface_tension!r} and radius "
                            f"{drop.radius!r}, plus any pairwise cohesion) is {_g(droplet_pressure(case, drop))} "
                            f"Pa, which needs rho = {_g(rho)} kg/m^3, {bounds}")


def build_scene(case):
    """All particles of a case: fluid blocks, droplets, then walls (refused in one line where the
    start cannot be held: check_start_pressures)."""
    check_start_pressures(case)
    ph = case.physics
    xs, vs, rhos = [], [], []
    for block in case.fluids:
        p = block_particles(case, block)
        xs.append(p)
        vs.append(block_velocity(block, p))
        rhos.append(block_density(case, block, p))
    for drop in case.droplets:
        p = droplet_particles(case, drop)
        xs.append(p)
        v = linear_velocity(drop.velocity, drop.velocity_gradient, drop.centre, p)
        if drop.mode:
            v = v + mode_velocity(drop.mode, drop.mode_speed, drop.radius, drop.centre, p)
        vs.append(v)
        rhos.append(np.full(len(p), droplet_density(case, drop)))
    x = np.concatenate(xs)
    if case.lattice.perturbation > 0.0:  # a disordered start (stress tests), reproducible by seed
        rng = np.random.default_rng(case.lattice.seed)
        x = x + rng.uniform(-1.0, 1.0, x.shape) * case.lattice.perturbation * case.nearest_spacing
        for axis, length in enumerate(case.tank.lengths):
            if case.tank.periodic[axis]:
                x[:, axis] = wrap_into_period(x[:, axis], length)
            else:  # never through a wall
                x[:, axis] = np.clip(x[:, axis], 1e-9 * length, (1.0 - 1e-9) * length)
    v = np.concatenate(vs)
    rho = np.concatenate(rhos)
    # each particle carries its lattice area at its initial density, so the
    # volume sum m/rho equals the geometric area of the bodies exactly
    m = rho * case.particle_area
    kind = np.full(len(x), FLUID, np.int8)

    h = case.h
    r0 = 0.0
    strength = 0.0
    if case.tank.wall == WallModel.DUMMY:
        xw, aw, layers, dw = dummy_wall_particles(case)
        mw = ph.rho0 * aw
        kw = DUMMY_WALL
        margin = layers * dw
    else:
        xw, dw = repulsive_wall_particles(case)
        layers = 1
        mw = np.full(len(xw), ph.rho0 * case.particle_area)
        kw = REPULSIVE_WALL
        margin = 0.0
        # the cut-off is the initial gap between the fluid and the wall row, so the
        # starting lattice feels no wall force (docs/method.md, "Walls")
        r0 = 0.5 * case.nearest_spacing
        depth = max([b.upper[-1] - b.lower[-1] for b in case.fluids] + [0.0])
        strength = case.tank.repulsive_strength or 5.0 * case.gravity_magnitude * max(depth, case.tank.height / 2)
    x = np.concatenate([x, xw])
    v = np.concatenate([v, np.zeros_like(xw)])
    rho = np.concatenate([rho, np.full(len(xw), ph.rho0)])
    m = np.concatenate([m, mw])
    kind = np.concatenate([kind, np.full(len(xw), kw, np.int8)])

    support = SUPPORT * h
    lower, upper = case.tank.domain(margin, support)  # open at the top, up to TOP_REACH heights
    grid = make_grid_spec(lower, upper, support, periodic=tuple(case.tank.periodic))
    material = np.zeros(len(x), np.int8)
    return Scene(x, v, rho, m, kind, material, layers, dw, r0, strength, grid)
