"""The scheme: which terms each pass runs, from the compile-time features.

Every pass of sphnb is a `PassSpec` (sphnb.terms) listed here: its particles, its
channels, where its results go, and its terms in the order their contributions are added.
A term that a feature set switches off is not listed, so it is absent from the compiled
code. sphnb.passes composes and compiles the specs (gather form, each-pair-once form).

    wall_state        dummy walls: p, rho, c from the fluid around them
    shepard_density   the Shepard-corrected density
    volume_moments    g_i, div r_i, B_i [, grad v_i] into the moments buffer
    pair_potential    each fluid particle's half of the pairwise surface energy
    momentum          dv/dt and the position-correction velocity u
    momentum_acoustic, momentum_advective
                      the same terms split by time scale, for dual-criteria stepping: the
                      pressure force (with artificial viscosity and the repulsive walls), and
                      the rest with u
    continuity        drho/dt
    rates             both in one sweep (the predictor-corrector)
    surface_normals, surface_curvature, surface_force
                      the surface-tension model's own passes, the last added to dv/dt (CSF)
"""
from .jit import inline
from .options import DUMMY_WALL, FLUID, REPULSIVE_WALL, WallModel
from .physics.balance import continuity_term, gravity_term, pressure_term
from .physics.declumping import declumping_term
from .physics.diffusion import density_diffusion_term
from .physics.moments import (
    colour_gradient_term, kernel_correction_term, position_divergence_term, velocity_gradient_term,
)
from .physics.shepard import shepard_density_term
from .physics.shifting import shifting_term
from .physics.pairwise import pair_potential_term
from .physics.viscosity import artificial_viscosity_term, laminar_viscosity_term
from .physics.walls import dummy_wall_state_term, repulsive_wall_term
from .physics.xsph import xsph_term
from .state import moment_columns, moment_layout
from .terms import FINISH_ZERO, FLAG, MATRIX, VECTOR, Channel, Output, PassSpec, is_fluid

ALL_KINDS = (FLUID, DUMMY_WALL, REPULSIVE_WALL)


@inline
def is_dummy_wall(i, S, prm):
    return S.kind[i] == DUMMY_WALL


@inline
def keep_density(i, S, prm, out):
    out[0][i] = S.rho[i]


def present_kinds(features):
    """The kinds a neighbour can have with this feature set's walls."""
    if features.wall == WallModel.DUMMY:
        return (FLUID, DUMMY_WALL)
    if features.wall == WallModel.REPULSIVE:
        return (FLUID, REPULSIVE_WALL)
    return (FLUID,)


# ------------------------------------------------------------------ passes of the geometry alone
# (their terms do not depend on the features, so one compilation serves every feature set of a
# dimension and periodicity; they see every kind of neighbour)


def wall_state_spec(dim):
    channels = (Channel("wall_w"), Channel("wall_pw"), Channel("wall_rx", VECTOR), Channel("p"), Channel("rho"),
                Channel("c"))
    return PassSpec("wall_state", is_dummy_wall, channels, (Output("p", 0), Output("rho", 1), Output("c", 2)),
                    (dummy_wall_state_term(dim),), present=ALL_KINDS, direct=True)


def shepard_spec(dim):
    channels = (Channel("shepard_mass"), Channel("shepard_volume"), Channel("rho"))
    return PassSpec("shepard_density", is_fluid, channels, (Output("rho", 0),), (shepard_density_term(),),
                    present=ALL_KINDS, rest=keep_density)


def moments_spec(dim, velocity_gradient, present=ALL_KINDS):
    """g_i, div r_i and B_i (and grad v_i for the reconstructed Riemann solver) into the moments
    buffer; a wall row gets g = 0, div r = 0, B = I [, grad v = 0]."""
    col = moment_columns(dim, velocity_gradient)
    channels = [Channel("colour_grad", VECTOR), Channel("div_r"), Channel("correction", MATRIX)]
    outputs = [Output("colour_grad", 0, col.gradient), Output("div_r", 0, col.div_r),
               Output("correction", 0, col.correction)]
    terms = [colour_gradient_term(), position_divergence_term(), kernel_correction_term(dim)]
    if velocity_gradient:
        channels.append(Channel("grad_v", MATRIX))
        outputs.append(Output("grad_v", 0, col.velocity_gradient))
        terms.insert(0, velocity_gradient_term(dim))
    return PassSpec("volume_moments", is_fluid, tuple(channels), tuple(outputs), tuple(terms), present=present,
                    rest=FINISH_ZERO)


def pair_potential_spec(dim):
    return PassSpec("pair_potential", is_fluid, (Channel("energy"),), (Output("energy", 0),),
                    (pair_potential_term(),), present=ALL_KINDS, rest=FINISH_ZERO)


def geometry_specs(dim):
    return {s.name: s for s in (wall_state_spec(dim), shepard_spec(dim), moments_spec(dim, False),
                                pair_potential_spec(dim))}


# ------------------------------------------------------------------ the balance equations

RATE_CHANNELS = (Channel("drho"), Channel("accel", VECTOR), Channel("pair_force", VECTOR),
                 Channel("xsph_sum", VECTOR), Channel("near_surface", FLAG), Channel("shift_sum", VECTOR),
                 Channel("declump_sum", VECTOR), Channel("drift", VECTOR))


def continuity_terms(features):
    terms = [continuity_term()]
    if features.density_diffusion:
        terms.append(density_diffusion_term(features.dim))
    return terms


def momentum_terms(features):
    """The forces on a fluid particle and its position-correction velocity, in the order their
    sums are added: the pressure force with artificial viscosity on the kernel gradient, laminar
    viscosity, the repulsive boundary, XSPH, shifting and declumping, then gravity and the
    surface-tension model's terms (the pairwise force)."""
    dim = features.dim
    terms = [pressure_term(bool(features.kernel_correction))]
    if features.artificial_viscosity:
        terms.append(artificial_viscosity_term())
    if features.laminar_viscosity:
        terms.append(laminar_viscosity_term(bool(features.free_slip)))
    if features.wall == WallModel.REPULSIVE:
        terms.append(repulsive_wall_term())
    if features.xsph:
        terms.append(xsph_term())
    if features.shifting:
        terms.append(shifting_term(dim))
    if features.declumping:
        terms.append(declumping_term())
    terms.append(gravity_term(dim))
    return terms + features.tension.momentum_terms(dim)


def dual_specs(features):
    """The momentum pass split for dual-criteria stepping by each term's record (Term.acoustic):
    the acoustic part (the pressure force, artificial viscosity, proportional to the sound speed,
    and the stiff repulsive walls) adds to dv/dt, which holds the advective part (laminar
    viscosity, surface tension, gravity), written with u by the advective pass."""
    present = present_kinds(features)
    terms = momentum_terms(features)
    acoustic = PassSpec("momentum_acoustic", is_fluid, RATE_CHANNELS[1:2], (Output("accel", 0, add=True),),
                        tuple(t for t in terms if t.acoustic), present=present)
    advective = PassSpec("momentum_advective", is_fluid, RATE_CHANNELS, (Output("accel", 0), Output("drift", 1)),
                         tuple(t for t in terms if not t.acoustic), present=present)
    return {s.name: s for s in (acoustic, advective)}


def rate_specs(features):
    """The momentum and continuity passes of Verlet, and the two in one sweep for the
    predictor-corrector."""
    present = present_kinds(features)
    momentum = PassSpec("momentum", is_fluid, RATE_CHANNELS, (Output("accel", 0), Output("drift", 1)),
                        tuple(momentum_terms(features)), present=present)
    continuity = PassSpec("continuity", is_fluid, RATE_CHANNELS[:1], (Output("drho", 0),),
                          tuple(continuity_terms(features)), present=present)
    rates = PassSpec("rates", is_fluid, RATE_CHANNELS, (Output("drho", 0), Output("accel", 1), Output("drift", 2)),
                     tuple(continuity_terms(features) + momentum_terms(features)), present=present)
    return {s.name: s for s in (momentum, continuity, rates)}


def feature_specs(features):
    """The passes whose terms depend on the feature set."""
    specs = rate_specs(features)
    if features.dual_stepping:
        specs.update(dual_specs(features))
    for spec in features.tension.force_passes(features, present_kinds(features), moment_layout(features)):
        specs[spec.name] = spec
    if features.velocity_gradient:  # replaces the geometry's moments pass
        specs["volume_moments"] = moments_spec(features.dim, True)
    return specs

