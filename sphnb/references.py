"""Experimental and analytic reference data used by the validation cases.

Martin, J. C. & Moyce, W. J. (1952), "Part IV. An experimental study of the
collapse of liquid columns on a rigid horizontal plane", Phil. Trans. R. Soc.
Lond. A 244, 312-324: water column of width a and height 2a. The values are
the experiment's surge-front and residual-height points.

Monaghan, J. J. (1994), "Simulating free surface flows with SPH", J. Comput. Phys.
110, 399-406: the elliptical drop, an inviscid patch with a linear velocity field
whose exact evolution follows an ordinary differential equation.
"""
import math

import numpy as np

G = 9.81

# surge front Z = x/a against T = t sqrt(2 g / a)
MARTIN_MOYCE_FRONT_T = np.array([0.41, 0.84, 1.19, 1.43, 1.63, 1.83, 1.98, 2.20, 2.32, 2.51, 2.65, 2.83, 2.98,
                                 3.11, 3.33])
MARTIN_MOYCE_FRONT_Z = np.array([1.11, 1.22, 1.44, 1.67, 1.89, 2.11, 2.33, 2.56, 2.78, 3.00, 3.22, 3.44, 3.67,
                                 3.89, 4.11])
# residual column height H = h/(2a) against tau = t sqrt(g / a)
MARTIN_MOYCE_HEIGHT_TAU = np.array([0.56, 0.77, 0.93, 1.08, 1.28, 1.46, 1.66, 1.84, 2.00, 2.21, 2.45, 2.70, 3.06,
                                    3.44, 4.20, 5.25, 7.40])
MARTIN_MOYCE_HEIGHT_H = np.array([0.94, 0.89, 0.83, 0.78, 0.72, 0.67, 0.61, 0.56, 0.50, 0.44, 0.39, 0.33, 0.28,
                                  0.22, 0.17, 0.11, 0.06])


def taylor_green_decay(t, reynolds):
    """Amplitude factor e^(bt), b = -8 pi^2 / Re, of the 2-D Taylor-Green vortex."""
    return np.exp(-8.0 * math.pi ** 2 / reynolds * np.asarray(t))


def taylor_green_velocity(x, t, amplitude, reynolds, length=1.0):
    k = 2.0 * math.pi / length
    f = amplitude * taylor_green_decay(t, reynolds)
    return f * np.column_stack([-np.cos(k * x[:, 0]) * np.sin(k * x[:, 1]), np.sin(k * x[:, 0]) * np.cos(k * x[:, 1])])


def droplet_mode_period(n, sigma, rho, radius, dim=2):
    """Period of mode n of an inviscid droplet: omega^2 = n (n^2 - 1) sigma / (rho R^3) in 2-D,
    n (n - 1) (n + 2) sigma / (rho R^3) for a sphere (Rayleigh 1879, Lamb's Hydrodynamics)."""
    factor = n * (n - 1) * (n + 2) if dim == 3 else n * (n * n - 1)
    return 2.0 * math.pi / math.sqrt(factor * sigma / (rho * radius ** 3))


def droplet_viscous_decay(n, nu, radius, dim=2):
    """Amplitude decay rate of mode n of a droplet of small kinematic viscosity nu (1/s):
    2 n (n - 1) nu / R^2 in 2-D (4 nu / R^2 for mode 2), (n - 1) (2n + 1) nu / R^2 for a sphere
    (Lamb's Hydrodynamics, art. 355)."""
    factor = (n - 1) * (2 * n + 1) if dim == 3 else 2 * n * (n - 1)
    return factor * nu / radius ** 2


def splash_contact_time(gap=0.68, g=G, speed=0.0):
    """When a drop falling at `speed` (m/s, downwards) across `gap` (m) under g touches the
    pool: gap = speed t + g t^2 / 2."""
    if g == 0.0:
        return gap / speed
    return (math.sqrt(speed * speed + 2.0 * g * gap) - speed) / g


def splash_impact_speed(gap=0.68, g=G, speed=0.0):
    """The drop's speed at contact (m/s)."""
    return math.sqrt(speed * speed + 2.0 * g * gap)


def elliptical_drop(times, radius, rate, rho=1000.0, steps_per_unit=20000):
    """Exact elliptical drop (Monaghan 1994), started as a circle of radius R with
    u = -A x, v = A y about its centre. The velocity stays linear, u = alpha x, v = -alpha y,
    and the drop an ellipse x^2/a^2 + y^2/b^2 <= 1 with a b = R^2. The momentum equation
    with p = P0 (1 - x^2/a^2 - y^2/b^2), zero on the surface, gives
        alpha' + alpha^2 = 2 P0 / (rho a^2),   -alpha' + alpha^2 = 2 P0 / (rho b^2),
    so alpha' = alpha^2 (b^2 - a^2) / (a^2 + b^2), a' = alpha a, b' = -alpha b.
    Integrated with classical Runge-Kutta; returns a(t), b(t) and the centre pressure P0(t)
    at the given (sorted, non-negative) times."""
    def rates(y):
        alpha, a, b = y
        return np.array([alpha * alpha * (b * b - a * a) / (a * a + b * b), alpha * a, -alpha * b])

    times = np.asarray(times, dtype=float)
    y = np.array([-float(rate), float(radius), float(radius)])
    dt = 1.0 / (steps_per_unit * abs(rate))
    t = 0.0
    out = np.empty((times.size, 3))
    for k, target in enumerate(times):
        while t < target:
            h = min(dt, target - t)
            k1 = rates(y)
            k2 = rates(y + 0.5 * h * k1)
            k3 = rates(y + 0.5 * h * k2)
            k4 = rates(y + h * k3)
            y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            t += h
        out[k] = y
    alpha, a, b = out.T
    alpha_rate = alpha * alpha * (b * b - a * a) / (a * a + b * b)
    return a, b, 0.5 * rho * a * a * (alpha_rate + alpha * alpha)
