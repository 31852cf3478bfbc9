"""Time integration in compiled code: the whole loop between output events.

Kick-drift-kick with one force evaluation per step (physics.md, "Time step"):

    v_1/2   = v_n + dt/2 a_n,        rho_1/2 = rho_n + dt/2 drho_n
    x_n+1   = x_n + dt (v_1/2 + dx_xsph,n)
    (v, rho)_pred = (v, rho)_1/2 + dt/2 (a, drho)_n       predicted state for the rates
    a_n+1, drho_n+1 = rates(x_n+1, v_pred, rho_pred)
    v_n+1   = v_1/2 + dt/2 a_n+1,    rho_n+1 = rho_1/2 + dt/2 drho_n+1

The step size is the minimum of the acoustic limit cfl h/(c_max + |v|_max), the
force limit 0.25 sqrt(h/|a|_max) and the constant viscous, capillary and
pair-stiffness limits computed once per run (`dt_const`). The loop stops at
`t_stop` exactly (output or checkpoint time), after `max_steps` steps, or at the
first failed health check, and reports which.
"""
import numba as nb
import numpy as np

from .grid import assign_cells, counting_sort, gather_particles
from .passes import P_C0, P_GAMMA, P_H, P_LX, P_LY, P_RHO0, disk_cached

# status codes returned by `advance`
REACHED_STOP, STEP_LIMIT = 0, 1
FAIL_NAN, FAIL_DOMAIN, FAIL_DENSITY_LOW, FAIL_DENSITY_HIGH, FAIL_WALL, FAIL_DT = 10, 11, 12, 13, 14, 15
FAILURES = {
    FAIL_NAN: "NaN or infinite value",
    FAIL_DOMAIN: "particle left the domain (over a side wall, or above twice the tank height)",
    FAIL_DENSITY_LOW: "density below the sane bound",
    FAIL_DENSITY_HIGH: "density above the sane bound",
    FAIL_WALL: "fluid particle beside or below the tank, under the top of its walls (through a wall, or spilled over one)",
    FAIL_DT: "time step collapsed",
}

# indices into the integer/float control arrays
(C_CFL, C_DT_CONST, C_DT_FIXED, C_DT_MIN, C_RHO_LOW, C_RHO_HIGH, C_WALL_X0, C_WALL_X1, C_WALL_Y0,
 C_OX, C_OY, C_UX, C_UY, C_INV_CX, C_INV_CY, C_NX, C_SHEPARD, C_CHECK_WALLS, C_WALL_Y1) = range(19)
N_CONTROL = 19
# indices of the report array
R_T, R_STEP, R_BAD, R_DT, R_VALUE = range(5)


def make_integrator(passes):
    """Compile `evaluate` and `advance` around one set of physics passes."""
    equation_of_state = passes.equation_of_state
    dummy_wall_state = passes.dummy_wall_state
    fluid_rates = passes.fluid_rates
    shepard_density = passes.shepard_density
    colour_gradient = passes.colour_gradient
    csf_acceleration = passes.csf_acceleration
    WALL = passes.features.wall
    SHEPARD = bool(passes.features.shepard)
    CSF = bool(passes.features.surface_tension) and passes.features.surface_tension_model == 1
    PX = bool(passes.features.periodic & 1)
    PY = bool(passes.features.periodic & 2)

    @nb.njit(cache=True)
    def sort_particles(x, vh, rhoh, acc, drho, m, kind, pid, work_cell_of, cell, order, cell_start,
                       tmp2, tmp1, tmp_kind, tmp_pid, ctl, n_cells):
        """Bin into cells and reorder every per-particle array into cell order."""
        assign_cells(x, ctl[C_OX], ctl[C_OY], ctl[C_UX], ctl[C_UY], ctl[C_INV_CX], ctl[C_INV_CY],
                     np.int64(ctl[C_NX]), work_cell_of)
        bad = counting_sort(work_cell_of, n_cells, cell_start, order, cell)
        if bad >= 0:
            return bad
        gather_particles(order, x, vh, acc, rhoh, drho, m, kind, pid, tmp2, tmp_kind, tmp_pid)
        return -1

    @nb.njit(cache=True)
    def evaluate(x, v, rho, p, c, m, kind, cell, cell_start, prm, acc, drho, xsph, nbr, colour):
        """Rates at the current (sorted) state: EOS, wall state, [CSF colour gradient],
        fused pair loop, [CSF acceleration]. `colour` is the (N, dim + 1) colour-gradient
        buffer, touched only with the CSF model."""
        equation_of_state(rho, kind, prm, p, c)
        if WALL == 1:
            dummy_wall_state(x, rho, p, c, kind, cell, cell_start, prm)
        if CSF:
            colour_gradient(x, rho, m, kind, cell, cell_start, prm, colour)
        fluid_rates(x, v, rho, p, c, m, kind, cell, cell_start, prm, acc, drho, xsph, nbr)
        if CSF:
            csf_acceleration(x, rho, m, kind, cell, cell_start, prm, colour, acc)

    @nb.njit(cache=True)
    def choose_dt(v, rho, acc, kind, prm, ctl):
        vmax2 = 0.0
        amax2 = 0.0
        rhomax = prm[P_RHO0]
        for i in range(v.shape[0]):
            if kind[i] == 0:
                v2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
                a2 = acc[i, 0] * acc[i, 0] + acc[i, 1] * acc[i, 1]
                if v2 > vmax2:
                    vmax2 = v2
                if a2 > amax2:
                    amax2 = a2
                if rho[i] > rhomax:
                    rhomax = rho[i]
        h = prm[P_H]
        cmax = prm[P_C0] * (rhomax / prm[P_RHO0]) ** (0.5 * (prm[P_GAMMA] - 1.0))
        dt = ctl[C_CFL] * h / (cmax + np.sqrt(vmax2))
        if amax2 > 0.0:
            dt = min(dt, 0.25 * np.sqrt(h / np.sqrt(amax2)))
        return min(dt, ctl[C_DT_CONST])

    @nb.njit(parallel=True, cache=True)
    def kick_drift(x, v, rho, acc, drho, xsph, kind, vh, rhoh, dt, prm):
        half = 0.5 * dt
        lx, ly = prm[P_LX], prm[P_LY]
        for i in nb.prange(x.shape[0]):
            if kind[i] == 0:
                for d in range(x.shape[1]):
                    vh[i, d] = v[i, d] + half * acc[i, d]
                    x[i, d] += dt * (vh[i, d] + xsph[i, d])
                if PX:  # back into [0, Lx) across a periodic seam
                    x[i, 0] -= lx * np.floor(x[i, 0] / lx)
                if PY:
                    x[i, 1] -= ly * np.floor(x[i, 1] / ly)
                rhoh[i] = rho[i] + half * drho[i]
            else:
                for d in range(x.shape[1]):
                    vh[i, d] = 0.0
                rhoh[i] = rho[i]

    @nb.njit(parallel=True, cache=True)
    def kick(v, rho, acc, drho, kind, vh, rhoh, dt):
        """(v, rho) = (v, rho)_1/2 + dt/2 (a, drho) for fluid particles."""
        half = 0.5 * dt
        for i in nb.prange(v.shape[0]):
            if kind[i] == 0:
                for d in range(v.shape[1]):
                    v[i, d] = vh[i, d] + half * acc[i, d]
                rho[i] = rhoh[i] + half * drho[i]
            else:
                for d in range(v.shape[1]):
                    v[i, d] = 0.0

    @nb.njit(cache=True)
    def health(x, v, rho, kind, prm, ctl, report):
        """First failed check, or 0; the offending row goes to report[R_BAD]."""
        rho0 = prm[P_RHO0]
        for i in range(x.shape[0]):
            if kind[i] != 0:
                continue
            for d in range(x.shape[1]):
                if not (np.isfinite(x[i, d]) and np.isfinite(v[i, d])):
                    report[R_BAD] = i
                    return FAIL_NAN
            if not np.isfinite(rho[i]):
                report[R_BAD] = i
                return FAIL_NAN
            if rho[i] < ctl[C_RHO_LOW] * rho0:
                report[R_BAD] = i
                report[R_VALUE] = rho[i]
                return FAIL_DENSITY_LOW
            if rho[i] > ctl[C_RHO_HIGH] * rho0:
                report[R_BAD] = i
                report[R_VALUE] = rho[i]
                return FAIL_DENSITY_HIGH
            if ctl[C_CHECK_WALLS] > 0.0:
                # the side walls end at the tank's top (C_WALL_Y1): above it a splash may pass
                beside = x[i, 1] < ctl[C_WALL_Y1] and (x[i, 0] < ctl[C_WALL_X0] or x[i, 0] > ctl[C_WALL_X1])
                if beside or x[i, 1] < ctl[C_WALL_Y0]:
                    report[R_BAD] = i
                    return FAIL_WALL
        return 0

    @nb.njit(cache=True)
    def advance(x, v, rho, m, kind, pid, acc, drho, xsph, vh, rhoh, p, c, cell_of, cell, order, cell_start,
                tmp2, tmp1, tmp_kind, tmp_pid, nbr, colour, prm, ctl, report, t_stop, max_steps):
        """Step from report[R_T] towards t_stop; returns a status code (see FAILURES)."""
        n_cells = cell_start.shape[0] - 1
        t = report[R_T]
        step = np.int64(report[R_STEP])
        interval = np.int64(ctl[C_SHEPARD])
        status = STEP_LIMIT
        for _ in range(max_steps):
            remaining = t_stop - t
            if remaining <= 1e-12 * max(1.0, abs(t_stop)):
                status = REACHED_STOP
                break
            if ctl[C_DT_FIXED] > 0.0:
                dt = ctl[C_DT_FIXED]
            else:
                dt = choose_dt(v, rho, acc, kind, prm, ctl)
            if dt < ctl[C_DT_MIN]:
                report[R_DT] = dt
                status = FAIL_DT
                break
            if dt >= remaining:
                dt = remaining
            elif dt > 0.5 * remaining:
                dt = 0.5 * remaining  # two even steps instead of a sliver at the end
            kick_drift(x, v, rho, acc, drho, xsph, kind, vh, rhoh, dt, prm)
            bad = sort_particles(x, vh, rhoh, acc, drho, m, kind, pid, cell_of, cell, order, cell_start,
                                 tmp2, tmp1, tmp_kind, tmp_pid, ctl, n_cells)
            if bad >= 0:
                report[R_BAD] = bad
                status = FAIL_DOMAIN
                break
            kick(v, rho, acc, drho, kind, vh, rhoh, dt)  # predicted state
            evaluate(x, v, rho, p, c, m, kind, cell, cell_start, prm, acc, drho, xsph, nbr, colour)
            kick(v, rho, acc, drho, kind, vh, rhoh, dt)  # corrected state
            t += dt
            step += 1
            if SHEPARD and interval > 0 and step % interval == 0:
                shepard_density(x, rho, m, kind, cell, cell_start, prm, tmp1)
                rho[:] = tmp1
            report[R_DT] = dt
            code = health(x, v, rho, kind, prm, ctl, report)
            if code != 0:
                status = code
                break
        report[R_T] = t
        report[R_STEP] = step
        return status

    @nb.njit(cache=True)
    def initialise(x, v, rho, m, kind, pid, acc, drho, xsph, vh, rhoh, p, c, cell_of, cell, order, cell_start,
                   tmp2, tmp1, tmp_kind, tmp_pid, nbr, colour, prm, ctl):
        """Sort and evaluate the rates of a fresh or resumed state; -1 or the bad row."""
        n_cells = cell_start.shape[0] - 1
        vh[:, :] = v
        rhoh[:] = rho
        bad = sort_particles(x, vh, rhoh, acc, drho, m, kind, pid, cell_of, cell, order, cell_start,
                             tmp2, tmp1, tmp_kind, tmp_pid, ctl, n_cells)
        if bad >= 0:
            return bad
        v[:, :] = vh
        rho[:] = rhoh
        return -1

    class Integrator:
        pass

    it = Integrator()
    tag = tuple(passes.features)
    for name, fn in [("sort_particles", sort_particles), ("evaluate", evaluate), ("choose_dt", choose_dt),
                     ("kick_drift", kick_drift), ("kick", kick), ("health", health), ("advance", advance),
                     ("initialise", initialise)]:
        setattr(it, name, disk_cached(fn, f"integrate.{name}:{tag}"))
    it.passes = passes
    return it
