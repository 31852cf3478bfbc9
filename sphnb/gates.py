"""Static gates of a surface-tension model: its compiled force on a droplet held still, without a run.

Each gate builds a still droplet of radius R in a periodic box, sets every density to rho0
(so the pressure is zero and the acceleration is the model's force alone), evaluates the
rates once with the run's own compiled passes, and reads:

    balance pressure  P = (rho / 2) sum_i a_i . g_i / sum_i |g_i|^2: the uniform pressure that
                      balances the force best (least squares), since a body at the uniform
                      pressure P feels -2 P g_i / rho_i (physics.csf). For CSF, P = sigma
                      kappa_bar weighted by |g_i|^2; sigma_recovered = P R / (d - 1).
    mode-2 stiffness  with the droplet stretched by x -> x + eps phi(x), phi = (x, -y) (area
                      preserving, the mode's displacement field), the modal force
                      Q = sum_i m_i a_i . phi_i against eps M, M = sum_i m_i |phi_i|^2, gives
                      omega^2 = -dQ/deps / M (a central difference), with the droplet held at
                      the still droplet's balance pressure (as a run holds it); the surface energy sigma L(eps) of the continuum
                      gives omega^2 = 6 sigma / (rho R^3) (2-D).

Arrangements: `ring_droplet` (concentric rings of near-uniform spacing, the smooth surface a
relaxed droplet approaches), with `jitter` a random displacement of every particle, and
`lattice_droplet` (the square lattice cut by the circle, as a run starts).
"""
import math

import numpy as np

from .case import parse_case
from .options import FLUID
from .solver import Simulation
from .state import Particles, State, moment_layout


def gate_case(radius, spacing, sigma=1.0, model="csf", ratio=1.5, rho0=1000.0, viscosity=0.2, end=1.0):
    """A 2-D droplet in a periodic box four radii wide, no gravity (the viscosity, which acts on
    no particle at rest, and Shepard's steps, which a single evaluation does not take, make it
    the feature set of the Laplace and mode-2 validation cases: one compilation)."""
    width = 4.0 * radius + 8.0 * ratio * spacing
    return parse_case(f"""
[case]
name = "gate"
[tank]
width = {width}
height = {width}
periodic = [true, true]
[lattice]
kind = "square"
spacing = {spacing}
[smoothing]
ratio = {ratio}
[[droplet]]
centre = [{0.5 * width}, {0.5 * width}]
radius = {radius}
[physics]
rho0 = {rho0}
c0 = 16.0
gravity = [0.0, 0.0]
alpha = 0.0
xsph = 0.0
viscosity = {viscosity}
surface_tension = {sigma}
surface_tension_model = "{model}"
[time]
end = {end}
[output]
interval = {end}
""", source="static gate")


def ring_droplet(radius, spacing, jitter=0.0, seed=0):
    """Positions (relative to the centre) of concentric rings k = 0, 1, ... at radius
    (k + 1/2) spacing, each with round(2 pi r / spacing) particles (alternate rings offset by
    half a step), and every particle's volume (the disc's area shared equally)."""
    points = []
    for k in range(int(round(radius / spacing))):
        r = (k + 0.5) * spacing
        count = max(1, int(round(2.0 * math.pi * r / spacing)))
        theta = (np.arange(count) + 0.5 * (k % 2)) * 2.0 * math.pi / count
        points.append(np.column_stack([r * np.cos(theta), r * np.sin(theta)]))
    x = np.vstack(points)
    if jitter > 0.0:
        x = x + jitter * spacing * np.random.default_rng(seed).uniform(-1.0, 1.0, x.shape)
    return x, np.full(len(x), math.pi * radius * radius / len(x))


def lattice_droplet(radius, spacing):
    """The square lattice through the centre, cut by the circle, each particle spacing^2."""
    k = np.arange(-int(radius / spacing) - 1, int(radius / spacing) + 2) * spacing
    x = np.stack(np.meshgrid(k, k), axis=-1).reshape(-1, 2)
    x = x[np.hypot(x[:, 0], x[:, 1]) < radius]
    return x, np.full(len(x), spacing * spacing)


def evaluate_force(case, x, volume):
    """(acceleration, colour gradient, masses, positions) of the still particles at x (relative
    to the droplet's centre) with volumes `volume`, in the sorted order the passes use."""
    rho0 = case.physics.rho0
    n, dim = x.shape
    centre = np.asarray(case.droplets[0].centre, dtype=float)
    state = State(Particles(x=np.ascontiguousarray(x + centre), v=np.zeros((n, dim)), rho=np.full(n, rho0),
                            m=np.ascontiguousarray(volume * rho0), kind=np.full(n, FLUID, np.int8),
                            material=np.zeros(n, np.int8), pid=np.arange(n, dtype=np.int64), acc=np.zeros((n, dim)),
                            drho=np.zeros(n), drift=np.zeros((n, dim))))
    sim = Simulation(case, state, out_dir=".", resumed=False)
    sim.initialise()  # sorts the particles and evaluates the rates once
    col = moment_layout(sim.features)
    g = np.array(state.work.moments[:, col.gradient:col.gradient + dim])
    return np.array(state.particles.acc), g, np.array(state.particles.m), np.array(state.particles.x) - centre


def balance_pressure(acc, g, rho):
    """The uniform pressure P that best balances the force: (rho / 2) sum a.g / sum |g|^2."""
    return 0.5 * rho * float(np.sum(acc * g)) / float(np.sum(g * g))


def recovered_sigma(case, x, volume):
    """sigma from the balance pressure, P R / (d - 1), with R from the droplet's area."""
    acc, g, _, _ = evaluate_force(case, x, volume)
    radius = math.sqrt(float(np.sum(volume)) / math.pi)
    return balance_pressure(acc, g, case.physics.rho0) * radius / (case.dimension - 1)


def modal_force(case, x, volume, eps, pressure):
    """(sum_i m_i a_i . phi_i, sum_i m_i |phi_i|^2) of the droplet stretched by x -> x + eps phi
    and held at the uniform pressure `pressure` (its force -2 P g_i / rho_i added)."""
    stretch = np.array([1.0, -1.0])
    acc, g, m, xs = evaluate_force(case, x + eps * x * stretch, volume)
    acc = acc - 2.0 * pressure * g / case.physics.rho0
    phi = xs * stretch / (1.0 + eps * stretch)  # phi of each particle, in the sorted order
    return float(np.sum(m[:, None] * acc * phi)), float(np.sum(m * np.sum(phi ** 2, axis=1)))


def sigma_from_slope(radii, spacing, jitter=0.0, **case_options):
    """sigma from the least-squares slope of the balance pressure against (d - 1) / R over
    ring droplets of the given radii at one spacing (an offset common to all radii drops out)."""
    curvature, pressure = [], []
    for radius in radii:
        case = gate_case(radius, spacing, **case_options)
        x, volume = ring_droplet(radius, spacing, jitter)
        acc, g, _, _ = evaluate_force(case, x, volume)
        pressure.append(balance_pressure(acc, g, case.physics.rho0))
        curvature.append((case.dimension - 1) / math.sqrt(float(np.sum(volume)) / math.pi))
    return float(np.polyfit(curvature, pressure, 1)[0])


def mode2_stiffness(case, x, volume, eps=0.02):
    """omega^2 of mode 2 from the modal force's central difference in the stretch eps (the
    stretch keeps the area and the volumes), and the theory's 6 sigma / (rho R^3)."""
    acc, g, _, _ = evaluate_force(case, x, volume)
    pressure = balance_pressure(acc, g, case.physics.rho0)  # the still droplet's Laplace pressure
    q_plus, modal_mass = modal_force(case, x, volume, eps, pressure)
    q_minus, _ = modal_force(case, x, volume, -eps, pressure)
    radius = math.sqrt(float(np.sum(volume)) / math.pi)
    theory = 6.0 * case.physics.surface_tension / (case.physics.rho0 * radius ** 3)
    return -(q_plus - q_minus) / (2.0 * eps * modal_mass), theory
