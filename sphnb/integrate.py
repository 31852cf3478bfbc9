"""Time integration in compiled code: the whole loop between two output events.

Two integrators (`time.integrator`; docs/method.md, "Integrator"). The predictor-corrector
is kick-drift-kick with one evaluation of the rates per step:

    v_1/2   = v_n + dt/2 a_n,        rho_1/2 = rho_n + dt/2 drho_n
    x_n+1   = x_n + dt (v_1/2 + u_n)                      u: XSPH and shifting velocity
    (re-bin into cells and reorder)
    (v, rho)_pred = (v, rho)_1/2 + dt/2 (a, drho)_n       the state the rates see
    a_n+1, drho_n+1, u_n+1 = rates(x_n+1, v_pred, rho_pred)
    v_n+1   = v_1/2 + dt/2 a_n+1,    rho_n+1 = rho_1/2 + dt/2 drho_n+1

On the acoustic waves (the density-velocity coupling) this is the explicit trapezoidal
rule with a lagged rate, which amplifies a pure oscillation at every step size: the
Riemann solver's dissipation holds it, up to a CFL of about 0.4. Verlet is Stormer-Verlet
on density and velocity, symplectic and neutrally stable for the oscillation, at the
price of a second, lighter pass (the pair loop split in two halves):

    x_1/2   = x_n + dt/2 (v_n + u),  rho_1/2 = rho_n + dt/2 drho_n
    (re-bin into cells and reorder)
    a, u    = momentum(x_1/2, v_n, rho_1/2)
    v_n+1   = v_n + dt a,            x_n+1 = x_1/2 + dt/2 (v_n+1 + u)
    drho    = continuity(x_n+1, v_n+1, rho_1/2)
    rho_n+1 = rho_1/2 + dt/2 drho

The continuity pass walks the cells of the sort at x_1/2 (a particle has moved by about
0.03 h since), with the walls and kernel correction of x_1/2; its rate is the one the next
step's first half uses, so the density advances by the trapezoid of the rates at x_n and
x_n+1 and the step is second order.

The step is the smallest of the acoustic and force limits (re-evaluated every step) and
the constant limits of the run (sphnb.physics.timestep). `advance` stops at `t_stop`
exactly (an output or checkpoint time), after `max_steps` steps, or at the first failed
health check, and says which.
"""
import functools
from typing import NamedTuple

import numba as nb
import numpy as np

from .grid import SIDE, cell_index, make_sorter, wrap_into_period
from .jit import disk_cached
from .loops import parallel_jit
from .options import FLUID, KINDS, REMOVED, WallModel
from .passes import Fields
from .state import LISTS
from .physics.eos import C0, material_lookup, tait_pressure, tait_sound_speed
from .physics.timestep import acoustic_limit, advective_limit, force_limit
from .vec import add, load, norm2, take

# status codes returned by `advance`
REACHED_STOP, STEP_LIMIT = 0, 1
FAIL_NAN, FAIL_DOMAIN, FAIL_DENSITY_LOW, FAIL_DENSITY_HIGH, FAIL_WALL, FAIL_DT = 10, 11, 12, 13, 14, 15
FAILURES = {
    FAIL_NAN: "NaN or infinite value",
    FAIL_DOMAIN: "particle left the domain (over a side wall's top, or above twice the tank height)",
    FAIL_DENSITY_LOW: "density below the sane bound",
    FAIL_DENSITY_HIGH: "density above the sane bound",
    FAIL_WALL: "fluid particle through a wall (beside or below the tank, under the top of its walls)",
    FAIL_DT: "time step collapsed",
}

#: what `advance` reports back (a one-element record array, written by compiled code)
#: (advective_steps: the advective steps begun by this record's calls, every step with single stepping)
REPORT = np.dtype([("t", np.float64), ("step", np.int64), ("bad", np.int64), ("dt", np.float64),
                   ("value", np.float64), ("capacity", np.int64), ("advective_steps", np.int64)])


class Control(NamedTuple):
    """The time loop's settings (flat, per axis where needed; z entries inert in 2-D)."""

    cfl: float
    advective_cfl: float  # dual-criteria stepping: the advective step's coefficient
    dt_const: float  # the smallest of the constant limits (viscous, capillary, pair stiffness)
    dt_fixed: float  # a fixed step, or 0 for adaptive
    dt_min: float  # below this the step has collapsed
    rho_low: float  # sane density bounds, as ratios to rho0
    rho_high: float
    lo_x: float  # fluid must stay above these (a wall's line minus the penetration allowed) ...
    lo_y: float
    lo_z: float
    hi_x: float  # ... and below these, on the horizontal axes
    hi_y: float
    hi_z: float
    top: float  # the side walls end here: above it a splash may pass
    shepard_interval: int  # Shepard re-initialisation every so many steps (0: never)
    remove_outflow: bool  # a fluid particle leaving the domain is removed (else the run stops)


class Stepper:
    """Compiled functions of one namespace (attributes named after them)."""

    def __init__(self, functions, tag):
        for name, fn in functions.items():
            setattr(self, name, disk_cached(fn, f"integrate.{name}:{tag}"))


@functools.lru_cache(maxsize=None)
def make_stepper(dim, periodic, materials=1, cache=True):
    """The parts of the time loop that depend only on the dimension, the periodic axes and the
    number of materials: equation of state, sort and reorder, kicks, health checks with the step
    size. One compilation serves every feature set of that geometry."""
    DIM = dim
    material = material_lookup(materials)
    ONE_MATERIAL = materials == 1
    VERTICAL = DIM - 1  # gravity's axis: y in 2-D, z in 3-D
    PERIODIC = tuple(periodic)
    counting_sort = make_sorter(DIM)
    jit = nb.njit(cache=cache, error_model="numpy")
    par = parallel_jit(cache)

    @par
    def equation_of_state(P, W, prm):
        """Tait pressure and sound speed of every fluid particle, in its material (physics.eos)."""
        rho = P.rho  # one assignment per array: numba loses prange stores to arrays unpacked as a tuple
        kind = P.kind
        ids = P.material
        p = W.p
        c = W.c
        for i in nb.prange(rho.shape[0]):
            if kind[i] == FLUID:
                mat = material(prm, W.materials, ids, i)
                p[i] = tait_pressure(rho[i], mat.rho0, mat.b, mat.gamma) + prm.p_b
                c[i] = tait_sound_speed(rho[i], mat.rho0, mat.c0, mat.gamma)

    @jit
    def fields(P, W):
        return Fields(P.x, P.v, P.rho, W.p, W.c, P.m, P.kind, P.material, W.cell, W.cell_start, W.moments,
                      W.materials)

    @par
    def reorder(P, W, V, R):
        """Permute every per-particle array the step carries into the sorted order, through the
        moments buffer (free until the next volume moments) and cell_of (free after the sort):
        two parallel loops in all. V and R are the velocity and density that travel with the
        particles: (v, rho) for Verlet, the half-step (vh, rhoh) for the predictor-corrector."""
        order = W.order  # one assignment per array (see equation_of_state)
        wide = W.moments
        tp = W.cell_of
        x = P.x
        acc = P.acc
        drho = P.drho
        m = P.m
        kind = P.kind
        ids = P.material
        pid = P.pid
        for k in nb.prange(order.shape[0]):
            o = order[k]
            for a in range(DIM):
                wide[k, a] = x[o, a]
                wide[k, DIM + a] = V[o, a]
                wide[k, 2 * DIM + a] = acc[o, a]
            wide[k, 3 * DIM] = R[o]
            wide[k, 3 * DIM + 1] = drho[o]
            wide[k, 3 * DIM + 2] = m[o]
            wide[k, 3 * DIM + 3] = kind[o] + KINDS * ids[o]  # both exact in one float
            tp[k] = pid[o]
        for k in nb.prange(order.shape[0]):
            for a in range(DIM):
                x[k, a] = wide[k, a]
                V[k, a] = wide[k, DIM + a]
                acc[k, a] = wide[k, 2 * DIM + a]
            R[k] = wide[k, 3 * DIM]
            drho[k] = wide[k, 3 * DIM + 1]
            m[k] = wide[k, 3 * DIM + 2]
            both = np.int64(wide[k, 3 * DIM + 3])
            kind[k] = np.int8(both % KINDS)
            ids[k] = np.int8(both // KINDS)
            pid[k] = tp[k]

    @jit
    def sort_particles(P, W, grid, V, R):
        """Bin into cells and reorder (V, R: see reorder); returns (first row outside the grid or
        -1, fullest cell)."""
        bad, most = counting_sort(P.x, P.kind, grid, W.cell_of, W.cell_start, W.order, W.cell)
        if bad < 0:
            reorder(P, W, V, R)
        return bad, most

    @jit
    def beside_the_tank(xi, ctl):
        """Beyond a side wall's line plus the penetration allowance, on a horizontal axis."""
        lo = take(ctl.lo_x, ctl.lo_y, ctl.lo_z, DIM)
        hi = take(ctl.hi_x, ctl.hi_y, ctl.hi_z, DIM)
        beside = False
        for a in range(VERTICAL):
            beside = beside or xi[a] < lo[a] or xi[a] > hi[a]
        return beside

    @jit
    def left_the_domain(xi, grid, ctl):
        """Outside the grid, or above a side wall's top and beside the tank: gone over the wall.
        (A drop that clears the wall's top comes down on the wall's particles or outside the
        tank, and cannot come back in.) The health check (`inspect`) uses the same rule."""
        return cell_index(xi, grid, DIM) < 0 or (xi[VERTICAL] >= ctl.top and beside_the_tank(xi, ctl))

    @jit
    def drift_particle(x, u_x, i, dt, lengths):
        """x_i += dt u_x, wrapped into the period on periodic axes."""
        for a in range(DIM):
            x[i, a] += dt * u_x[a]
            if PERIODIC[a]:
                x[i, a] = wrap_into_period(x[i, a], lengths[a])

    @jit
    def drift_fluid(x, kind, i, velocity, dt_x, lengths, grid, ctl, removing):
        """x_i += dt_x velocity (wrapped into the period); with ctl.remove_outflow and `removing` a
        fluid particle that has left the domain becomes REMOVED."""
        drift_particle(x, velocity, i, dt_x, lengths)
        if removing and ctl.remove_outflow and left_the_domain(load(x, i, DIM), grid, ctl):
            kind[i] = REMOVED

    @par
    def flag_outflow(P, W, grid, ctl, fresh):
        """Dual-criteria stepping, after each sub-step: with ctl.remove_outflow, W.cell_of (free
        from the sort's reorder to the next sort) flags each fluid particle that has left the domain
        during the advective step (`fresh`: the step's first sub-step, which clears the flags). A
        flagged particle goes on as fluid, its neighbours still see it in its cell, and it is
        removed at the step's end (remove_flagged): a REMOVED row would still be walked."""
        x = P.x  # one assignment per array (see equation_of_state)
        kind = P.kind
        left = W.cell_of
        for i in nb.prange(x.shape[0]):
            gone = kind[i] == FLUID and ctl.remove_outflow and left_the_domain(load(x, i, DIM), grid, ctl)
            left[i] = np.int64(gone) if fresh else max(left[i], np.int64(gone))

    @par
    def remove_flagged(P, W):
        """The fluid particles flag_outflow flagged become REMOVED (the next sort parks them)."""
        kind = P.kind  # one assignment per array (see equation_of_state)
        left = W.cell_of
        for i in nb.prange(kind.shape[0]):
            if kind[i] == FLUID and left[i] != 0:
                kind[i] = REMOVED

    @par
    def kick_drift(P, W, prm, grid, ctl, dt_v, dt_x, dt_rho):
        """v_h = v + dt_v a, x += dt_x (v_h + u), rho_h = rho + dt_rho drho (fluid only); with
        ctl.remove_outflow a fluid particle that has left the domain becomes REMOVED.
        The predictor-corrector's first half: (dt/2, dt, dt/2)."""
        x = P.x  # one assignment per array (see equation_of_state)
        v = P.v
        rho = P.rho
        acc = P.acc
        drho = P.drho
        u = P.drift
        kind = P.kind
        vh = W.vh
        rhoh = W.rhoh
        lengths = take(grid.lx, grid.ly, grid.lz, DIM)
        for i in nb.prange(x.shape[0]):
            if kind[i] == FLUID:
                for a in range(DIM):
                    vh[i, a] = v[i, a] + dt_v * acc[i, a]
                rhoh[i] = rho[i] + dt_rho * drho[i]
                drift_fluid(x, kind, i, add(load(vh, i, DIM), load(u, i, DIM)), dt_x, lengths, grid, ctl, True)
            else:
                for a in range(DIM):
                    vh[i, a] = 0.0
                rhoh[i] = rho[i]

    @par
    def drift_half(P, grid, ctl, half, removing):
        """x += dt/2 (v + u), rho += dt/2 drho (fluid only): the first half of a Verlet step; with
        ctl.remove_outflow and `removing` a fluid particle that has left the domain becomes
        REMOVED. Walls stay at rest."""
        x = P.x  # one assignment per array (see equation_of_state)
        v = P.v
        rho = P.rho
        drho = P.drho
        u = P.drift
        kind = P.kind
        lengths = take(grid.lx, grid.ly, grid.lz, DIM)
        for i in nb.prange(x.shape[0]):
            if kind[i] == FLUID:
                rho[i] += half * drho[i]
                drift_fluid(x, kind, i, add(load(v, i, DIM), load(u, i, DIM)), half, lengths, grid, ctl, removing)
            else:
                for a in range(DIM):
                    v[i, a] = 0.0

    @par
    def kick(P, W, prm, dt_v, dt_rho):
        """(v, rho) = (v_h + dt_v a, rho_h + dt_rho drho) for fluid particles, then their Tait
        pressure and sound speed (physics.eos) for the rates to come; walls stay at rest."""
        v = P.v  # one assignment per array (see equation_of_state)
        rho = P.rho
        acc = P.acc
        drho = P.drho
        kind = P.kind
        ids = P.material
        vh = W.vh
        rhoh = W.rhoh
        p = W.p
        c = W.c
        for i in nb.prange(v.shape[0]):
            if kind[i] == FLUID:
                for a in range(DIM):
                    v[i, a] = vh[i, a] + dt_v * acc[i, a]
                rho_i = rhoh[i] + dt_rho * drho[i]
                rho[i] = rho_i
                mat = material(prm, W.materials, ids, i)
                p[i] = tait_pressure(rho_i, mat.rho0, mat.b, mat.gamma) + prm.p_b
                c[i] = tait_sound_speed(rho_i, mat.rho0, mat.c0, mat.gamma)
            else:
                for a in range(DIM):
                    v[i, a] = 0.0

    @par
    def kick_velocity_drift(P, grid, dt):
        """v += dt a, then x += dt/2 (v + u), for fluid particles: Verlet's velocity step at the
        half-step density and its second half drift."""
        x = P.x  # one assignment per array (see equation_of_state)
        v = P.v
        acc = P.acc
        u = P.drift
        kind = P.kind
        half = 0.5 * dt
        lengths = take(grid.lx, grid.ly, grid.lz, DIM)
        for i in nb.prange(v.shape[0]):
            if kind[i] == FLUID:
                for a in range(DIM):
                    v[i, a] += dt * acc[i, a]
                drift_particle(x, add(load(v, i, DIM), load(u, i, DIM)), i, half, lengths)

    @par
    def verlet_close(P, grid, ctl, dt, removing):
        """rho += dt/2 drho for fluid particles, with the density rate of the end of the step;
        then, with ctl.remove_outflow and `removing`, a fluid particle that has left the domain
        becomes REMOVED (only now: the continuity pass before still saw it in its cell, as fluid)."""
        x = P.x  # one assignment per array (see equation_of_state)
        rho = P.rho
        drho = P.drho
        kind = P.kind
        half = 0.5 * dt
        for i in nb.prange(x.shape[0]):
            if kind[i] == FLUID:
                rho[i] += half * drho[i]
                if removing and ctl.remove_outflow and left_the_domain(load(x, i, DIM), grid, ctl):
                    kind[i] = REMOVED

    @par
    def copy_fluid_rows(dst, src, kind):
        """dst[i] = src[i] for the fluid rows."""
        for i in nb.prange(kind.shape[0]):
            if kind[i] == FLUID:
                for a in range(DIM):
                    dst[i, a] = src[i, a]

    @jit
    def inspect(P, prm, table, ctl, report, left, pending):
        """The health checks of every fluid particle and the next adaptive step, in one pass.

        Returns (0 or the first failed check, the step: the acoustic and force limits of this
        state and the constant ones, the advective step of dual-criteria stepping: the advective,
        force and constant limits); the offending row goes to report.bad. With `pending` (the
        sub-steps of dual-criteria stepping, which remove outflow only at the advective step's
        end) a particle flagged in `left` (flag_outflow) is past the domain checks."""
        lo_floor = take(ctl.lo_x, ctl.lo_y, ctl.lo_z, DIM)[VERTICAL]  # the floor line minus the allowance
        rec = report[0]
        v_max2 = 0.0
        a_max2 = 0.0
        rho_max = prm.rho0  # one material: the sound speed of the densest particle ...
        c_max = 0.0  # ... several: the largest sound speed, at least each material's c0
        for k in range(table.shape[0]):
            c_max = max(c_max, table[k, C0])
        for i in range(P.x.shape[0]):
            if P.kind[i] != FLUID:
                continue
            xi = load(P.x, i, DIM)
            rho_i = P.rho[i]
            mat = material(prm, table, P.material, i)
            ok = np.isfinite(rho_i)
            for a in range(DIM):
                ok = ok and np.isfinite(xi[a]) and np.isfinite(P.v[i, a])
            if not ok:
                rec.bad = i
                return FAIL_NAN, 0.0, 0.0
            if rho_i < ctl.rho_low * mat.rho0 or rho_i > ctl.rho_high * mat.rho0:
                rec.bad = i
                rec.value = rho_i
                return (FAIL_DENSITY_LOW if rho_i < ctl.rho_low * mat.rho0 else FAIL_DENSITY_HIGH), 0.0, 0.0
            if not (pending and left[i] != 0):
                through = xi[VERTICAL] < lo_floor
                beside = beside_the_tank(xi, ctl)
                if beside and xi[VERTICAL] >= ctl.top:  # over a side wall: it has left the tank
                    rec.bad = i
                    return FAIL_DOMAIN, 0.0, 0.0
                if through or beside:  # under the top of the side walls: through the floor or a wall
                    rec.bad = i
                    return FAIL_WALL, 0.0, 0.0
            v_max2 = max(v_max2, norm2(load(P.v, i, DIM)))
            a_max2 = max(a_max2, norm2(load(P.acc, i, DIM)))
            if ONE_MATERIAL:
                rho_max = max(rho_max, rho_i)
            else:
                c_max = max(c_max, tait_sound_speed(rho_i, mat.rho0, mat.c0, mat.gamma))
        force = force_limit(prm.h, np.sqrt(a_max2))
        dt_adv = min(advective_limit(ctl.advective_cfl, prm.h, np.sqrt(v_max2)), force, ctl.dt_const)
        if ctl.dt_fixed > 0.0:
            return 0, ctl.dt_fixed, max(dt_adv, ctl.dt_fixed)
        if ONE_MATERIAL:
            c_max = tait_sound_speed(rho_max, prm.rho0, prm.c0, prm.gamma)
        dt = min(acoustic_limit(ctl.cfl, prm.h, c_max, np.sqrt(v_max2)), force)
        return 0, min(dt, ctl.dt_const), dt_adv

    @jit
    def lists_for(nbr, most):
        """The neighbour lists, replaced by larger ones when the fullest cell needs more."""
        need = max(1, most) * SIDE ** DIM
        if need > nbr.shape[2]:
            return np.zeros((nbr.shape[0], LISTS, 2 * need), np.int64)
        return nbr

    @jit
    def permute_rows(a, order):
        """a[k] = a[order[k]] for every row k (once per run: it takes a copy)."""
        old = a.copy()
        for k in range(order.shape[0]):
            for c in range(a.shape[1]):
                a[k, c] = old[order[k], c]

    @jit
    def copy_into(dst, src):
        for i in range(src.shape[0]):
            dst[i] = src[i]

    names = ["equation_of_state", "fields", "reorder", "sort_particles", "beside_the_tank", "left_the_domain",
             "drift_particle", "drift_fluid", "flag_outflow", "remove_flagged", "copy_fluid_rows", "kick_drift", "drift_half", "kick", "kick_velocity_drift", "verlet_close", "inspect", "lists_for",
             "copy_into", "permute_rows"]
    local = locals()
    return Stepper({name: local[name] for name in names}, f"dim={dim},periodic={periodic},materials={materials}")


def make_integrator(passes, cache=True):
    """Compile the time loop around one set of physics passes."""
    features = passes.features
    DIM = features.dim
    DUMMY = features.wall == WallModel.DUMMY
    SHEPARD = bool(features.shepard)
    SURFACE_FORCE = hasattr(passes, "surface_force")
    MOMENTS = features.volume_moments
    VERLET = features.verlet
    DUAL = features.dual_stepping
    fluid_rates = passes.fluid_rates
    wall_state = passes.wall_state
    shepard_density = passes.shepard_density
    volume_moments = passes.volume_moments
    surface_force = getattr(passes, "surface_force", None)
    surface_normals = getattr(passes, "surface_normals", None)
    surface_curvature = getattr(passes, "surface_curvature", None)
    momentum_rates = passes.momentum_rates
    momentum_acoustic = getattr(passes, "momentum_acoustic", None)
    momentum_advective = getattr(passes, "momentum_advective", None)
    # Verlet's continuity pass visits each pair once (sphnb.loops.pair_once_pass): 0.72 to 0.80 of
    # the gather pass's time on the splash at 1 and 2 threads. Its moments and momentum passes stay
    # gather passes: in the each-pair-once form they took 0.93 to 1.02 of that on one thread and
    # 1.01 to 1.09 on two, over two runs (docs/performance.md, "Each pair once against gather")
    continuity_once = passes.continuity_once
    stepper = make_stepper(DIM, tuple(features.periodic), features.materials, cache)
    equation_of_state = stepper.equation_of_state
    fields = stepper.fields
    sort_particles = stepper.sort_particles
    kick_drift = stepper.kick_drift
    drift_half = stepper.drift_half
    kick = stepper.kick
    kick_velocity_drift = stepper.kick_velocity_drift
    verlet_close = stepper.verlet_close
    flag_outflow = stepper.flag_outflow
    remove_flagged = stepper.remove_flagged
    copy_fluid_rows = stepper.copy_fluid_rows
    inspect = stepper.inspect
    lists_for = stepper.lists_for
    copy_into = stepper.copy_into
    permute_rows = stepper.permute_rows
    jit = nb.njit(cache=cache, error_model="numpy")

    @jit
    def wall_pressure(P, W, prm, grid, nbr):
        """The dummy walls' p, rho and c from the fluid around them (also alone at the sub-steps
        of dual-criteria stepping, whose moments are held)."""
        wall_state(fields(P, W), prm, grid, (W.p, P.rho, W.c), nbr)

    @jit
    def prepare(P, W, prm, grid, nbr):
        """What the pair loops read besides the particles' own state: the dummy-wall state (the
        fluid's Tait pressure and sound speed are already current: the kicks and `initialise`
        compute them) and, where the surface-tension model, shifting or the kernel correction
        read them, the volume moments."""
        if DUMMY:
            wall_pressure(P, W, prm, grid, nbr)
        if MOMENTS:
            volume_moments(fields(P, W), prm, grid, (W.moments,), nbr)

    @jit
    def surface_tension_force(P, W, prm, grid, nbr, acc):
        """The surface-tension model's own passes, after the moments pass: the surface geometry,
        then the force added to `acc` (physics.csf)."""
        S = fields(P, W)
        surface_normals(S, prm, grid, (W.moments,), nbr)
        surface_curvature(S, prm, grid, (W.moments,), nbr)
        surface_force(S, prm, grid, (acc,), nbr)

    @jit
    def advective_forces(P, W, prm, grid, nbr):
        """Dual-criteria stepping, once per advective step after `prepare`: the forces off the
        acoustic time scale (held in W.vh: viscosity, surface tension, gravity) and the
        position-correction velocity u."""
        momentum_advective(fields(P, W), prm, grid, (W.vh, P.drift), nbr)
        if SURFACE_FORCE:
            surface_tension_force(P, W, prm, grid, nbr, W.vh)

    @jit
    def acoustic_forces(P, W, prm, grid, nbr):
        """Dual-criteria stepping, at every sub-step: dv/dt = the held advective forces plus the
        pressure force (with artificial viscosity and the repulsive walls) of this state."""
        copy_fluid_rows(P.acc, W.vh, P.kind)
        momentum_acoustic(fields(P, W), prm, grid, (P.acc,), nbr)

    @jit
    def momentum(P, W, prm, grid, nbr):
        """Acceleration and position-correction velocity (with the predictor-corrector also
        drho/dt), after `prepare`: Verlet's first pass."""
        if DUAL:
            advective_forces(P, W, prm, grid, nbr)
            acoustic_forces(P, W, prm, grid, nbr)
        elif VERLET:
            momentum_rates(fields(P, W), prm, grid, (P.acc, P.drift), nbr)
        else:
            fluid_rates(fields(P, W), prm, grid, (P.drho, P.acc, P.drift), nbr)
        if SURFACE_FORCE and not DUAL:  # dual stepping adds it in advective_forces
            surface_tension_force(P, W, prm, grid, nbr, P.acc)

    @jit
    def continuity(P, W, prm, grid, nbr):
        """drho/dt (Verlet's second pass), with the walls and moments of the same step."""
        continuity_once(fields(P, W), prm, grid, (P.drho,), nbr, (W.blocks, W.colour_start, W.block_owner))  # Work.schedule

    @jit
    def evaluate(P, W, prm, grid, nbr):
        """All rates at the current (sorted) state: `prepare`, then the fused pair loop and [the
        CSF acceleration], or, for Verlet, its two passes at this one state."""
        prepare(P, W, prm, grid, nbr)
        momentum(P, W, prm, grid, nbr)
        if VERLET:
            continuity(P, W, prm, grid, nbr)

    @jit
    def shepard_reset(P, W, prm, grid, nbr):
        """Replace the fluid's density by its Shepard-corrected summation."""
        rho = W.moments[:, 0]  # the moments buffer is free here (the moments come after)
        shepard_density(fields(P, W), prm, grid, (rho,), nbr)
        copy_into(P.rho, rho)

    @jit
    def within_step(dt, left):
        """The step towards an end `left` away: all of it when the step reaches it, half of it
        when the step would leave less than a step (two even steps instead of a sliver)."""
        if dt >= left:
            return left
        if dt > 0.5 * left:
            return 0.5 * left
        return dt

    @jit
    def reached(t, t_end):
        return t_end - t <= 1e-12 * max(1.0, abs(t_end))

    @jit
    def advance(P, W, prm, grid, ctl, report, t_stop, max_steps):
        """Step from report.t towards t_stop; returns a status code (see FAILURES). With
        dual-criteria stepping a call ends only at the end of an advective step (max_steps is
        checked there), so that where a run is cut into calls does not change it."""
        rec = report[0]
        t = rec.t
        step = rec.step
        nbr = W.nbr
        status = STEP_LIMIT
        taken = 0
        # dual-criteria stepping: the advective step under way, its start, length and first step
        new_cycle = True
        cycle_start = t
        cycle_length = 0.0
        cycle_first = step
        while True:
            # the health checks and the step size of the current state, from this one call
            # site only: two inlined copies of `inspect` may round the step size differently
            # (measured: one ulp), and then a run cut into calls at other places (a resume,
            # another chunk size) would not be bit-identical to an uninterrupted one
            starting = not DUAL or new_cycle  # a new advective step (every step when single)
            code, dt, dt_adv = inspect(P, prm, W.materials, ctl, report, W.cell_of, not starting)
            if code != 0:
                status = code
                break
            if starting:
                if taken >= max_steps:
                    break
                if reached(t, t_stop):
                    status = REACHED_STOP
                    break
                rec.advective_steps += 1
                if DUAL:
                    cycle_start = t
                    cycle_length = dt_adv
                    cycle_first = step
            if dt < ctl.dt_min:
                rec.dt = dt
                status = FAIL_DT
                break
            dt = within_step(dt, t_stop - t)
            half = 0.5 * dt
            shepard_due = not DUAL and SHEPARD and ctl.shepard_interval > 0 and (step + 1) % ctl.shepard_interval == 0
            if VERLET:  # x_1/2 = x + dt/2 (v + u), rho_1/2 = rho + dt/2 drho
                drift_half(P, grid, ctl, half, starting)
            else:  # v_1/2 = v + dt/2 a, x += dt (v_1/2 + u), rho_1/2 = rho + dt/2 drho
                kick_drift(P, W, prm, grid, ctl, half, dt, half)
            if starting:  # every step, or with dual stepping an advective step's first sub-step
                if VERLET:
                    bad, most = sort_particles(P, W, grid, P.v, P.rho)
                else:
                    bad, most = sort_particles(P, W, grid, W.vh, W.rhoh)
                if bad >= 0:
                    rec.bad = bad
                    status = FAIL_DOMAIN
                    break
                nbr = lists_for(nbr, most)
            if DUAL:
                # dual-criteria stepping (Zhang, Rezavand & Hu 2020): the sort, the volume moments and
                # the advective forces at an advective step's first sub-step; at every sub-step the
                # dummy walls, the acoustic forces and the continuity equation, in Verlet's halves.
                # Between sorts the neighbour walk reads the cells of the first sub-step
                equation_of_state(P, W, prm)  # the pressure of rho_1/2
                if starting:
                    prepare(P, W, prm, grid, nbr)
                    advective_forces(P, W, prm, grid, nbr)
                elif DUMMY:
                    wall_pressure(P, W, prm, grid, nbr)
                acoustic_forces(P, W, prm, grid, nbr)  # a(x_1/2, rho_1/2)
                kick_velocity_drift(P, grid, dt)  # v_n+1 = v + dt a, x_n+1 = x_1/2 + dt/2 (v_n+1 + u)
                continuity(P, W, prm, grid, nbr)  # drho(x_n+1, v_n+1)
                verlet_close(P, grid, ctl, dt, False)  # rho_n+1 = rho_1/2 + dt/2 drho
                flag_outflow(P, W, grid, ctl, starting)
                # the advective step ends at a stop, or where one more sub-step of this size would
                # take it past its length: its sub-steps are the acoustic steps of single stepping
                new_cycle = reached(t + dt, t_stop) or (t + dt - cycle_start) + dt > cycle_length
                if new_cycle:
                    if SHEPARD and ctl.shepard_interval > 0 and \
                            (step + 1) // ctl.shepard_interval > cycle_first // ctl.shepard_interval:
                        shepard_reset(P, W, prm, grid, nbr)  # at the steps Shepard falls due
                    remove_flagged(P, W)
            elif VERLET:
                equation_of_state(P, W, prm)  # the pressure of rho_1/2
                if shepard_due:
                    shepard_reset(P, W, prm, grid, nbr)
                    equation_of_state(P, W, prm)
                prepare(P, W, prm, grid, nbr)
                momentum(P, W, prm, grid, nbr)  # a(x_1/2, rho_1/2), u
                kick_velocity_drift(P, grid, dt)  # v_n+1 = v + dt a, x_n+1 = x_1/2 + dt/2 (v_n+1 + u)
                continuity(P, W, prm, grid, nbr)  # drho(x_n+1, v_n+1)
                verlet_close(P, grid, ctl, dt, True)  # rho_n+1 = rho_1/2 + dt/2 drho
            else:
                kick(P, W, prm, half, half)  # predicted state, with its pressure
                evaluate(P, W, prm, grid, nbr)
                kick(P, W, prm, half, half)  # corrected state
                if shepard_due:
                    shepard_reset(P, W, prm, grid, nbr)
            t += dt
            step += 1
            taken += 1
            rec.dt = dt
        rec.t = t
        rec.step = step
        rec.capacity = nbr.shape[2]
        return status

    @jit
    def initialise(P, W, prm, grid, report):
        """Sort a fresh or resumed state into cell order and give its fluid their pressure and
        sound speed; returns the first row outside the grid (or -1). report.capacity is set to
        the neighbour-list size the state needs."""
        bad, most = sort_particles(P, W, grid, P.v, P.rho)
        if bad >= 0:
            return bad
        # the step's sort leaves the drift velocity behind (the step computes it anew before it reads
        # it), but a resumed state's first drift reads the one it was saved with: it follows its particles
        # here, or a particle that changed cells in the last half step drifts with another's
        permute_rows(P.drift, W.order)
        equation_of_state(P, W, prm)
        report[0].capacity = lists_for(W.nbr, most).shape[2]
        return -1

    it = Stepper({"prepare": prepare, "momentum": momentum, "continuity": continuity, "evaluate": evaluate,
                  "advective_forces": advective_forces, "acoustic_forces": acoustic_forces, "wall_pressure": wall_pressure,
                  "surface_tension_force": surface_tension_force,
                  "within_step": within_step, "reached": reached,
                  "shepard_reset": shepard_reset, "advance": advance, "initialise": initialise}, features.tag())
    for name in ("equation_of_state", "fields", "reorder", "sort_particles", "kick_drift", "drift_half", "kick", "inspect",
                 "lists_for", "copy_into"):
        setattr(it, name, getattr(stepper, name))
    it.passes = passes
    it.features = features
    return it
