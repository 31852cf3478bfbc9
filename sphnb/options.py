"""The named choices of a case file, each an integer enum with the label the file uses.

The case loader parses every string option once into one of these; the rest of sphnb
compares enum members, and compiled code receives their integer values as compile-time
constants (sphnb.features). Particle kinds are here too, so that 0, 1 and 2 mean the
same thing everywhere.
"""
from enum import IntEnum


class Choice(IntEnum):
    """An option: an integer for compiled code, a label for the case file."""

    def __new__(cls, code, label):
        member = int.__new__(cls, code)
        member._value_ = code
        member.label = label
        return member

    def __str__(self):
        return self.label

    def __format__(self, spec):
        return format(self.label, spec)

    @classmethod
    def labels(cls):
        return tuple(m.label for m in cls)

    @classmethod
    def from_label(cls, label):
        for m in cls:
            if m.label == label:
                return m
        raise ValueError(f"{label!r} is not a {cls.__name__} (allowed: {', '.join(cls.labels())})")


class Scheme(Choice):
    """Pair pressure and velocity (sphnb.physics.riemann)."""

    CLASSIC = 0, "classic"
    RIEMANN = 1, "riemann"
    RIEMANN_LIMITED = 2, "riemann-limited"
    RIEMANN_RECONSTRUCTED = 3, "riemann-reconstructed"


class WallModel(Choice):
    """How the tank walls are represented (sphnb.physics.walls)."""

    DUMMY = 1, "dummy"
    REPULSIVE = 2, "repulsive"


class SurfaceTensionModel(Choice):
    """sphnb.physics.surface_tension."""

    PAIRWISE = 1, "pairwise"
    CSF = 2, "csf"


class Calibration(Choice):
    """How the pairwise strength s is derived from sigma."""

    LATTICE = 0, "lattice"
    MEAN_FIELD = 1, "mean-field"


class LatticeKind(Choice):
    """The initial particle lattice (sphnb.scene)."""

    STAGGERED = 0, "staggered"  # 2-D: two square lattices offset by half a spacing
    SQUARE = 1, "square"  # 2-D
    BCC = 2, "bcc"  # 3-D: body-centred cubic, two cubic lattices offset by half a spacing
    CUBIC = 3, "cubic"  # 3-D: simple cubic

    @property
    def dimension(self):
        """The dimension the lattice fills."""
        return 3 if self in (LatticeKind.BCC, LatticeKind.CUBIC) else 2

    @property
    def centred(self):
        """Two interleaved lattices offset by half a spacing on every axis (staggered, bcc)."""
        return self in (LatticeKind.STAGGERED, LatticeKind.BCC)


class VelocityField(Choice):
    """Initial velocity of a fluid block (sphnb.scene)."""

    UNIFORM = 0, "uniform"
    LINEAR = 1, "linear"
    TAYLOR_GREEN = 2, "taylor-green"


class Kind(IntEnum):
    """Particle kinds, as stored in every frame's `kind` dataset."""

    FLUID = 0
    DUMMY_WALL = 1
    REPULSIVE_WALL = 2
    REMOVED = 3  # a fluid particle that left the domain with `tank.outflow = "remove"`


class Integrator(Choice):
    """The time integrator (sphnb.integrate)."""

    PREDICTOR_CORRECTOR = 0, "predictor-corrector"
    VERLET = 1, "verlet"


class Stepping(Choice):
    """How the time loop splits its work between time scales (sphnb.integrate)."""

    SINGLE = 0, "single"  # every term at every (acoustic) step
    DUAL = 1, "dual"  # the acoustic terms at the acoustic step, the rest at the advective step


class Outflow(Choice):
    """What a fluid particle leaving the domain does to the run."""

    STOP = 0, "stop"
    REMOVE = 1, "remove"


# plain integers for compiled code and array comparisons
FLUID = int(Kind.FLUID)
DUMMY_WALL = int(Kind.DUMMY_WALL)
REPULSIVE_WALL = int(Kind.REPULSIVE_WALL)
REMOVED = int(Kind.REMOVED)
KINDS = len(Kind)  # kind + KINDS * material packs both into one exact number
KIND_NAMES = {FLUID: "fluid", DUMMY_WALL: "dummy wall", REPULSIVE_WALL: "repulsive boundary", REMOVED: "removed"}
