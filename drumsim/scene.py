"""The scene: what is simulated, as frozen, validated data that knows nothing of backends.

A :class:`Scene` says which chamber (drum, segmented barrel, or open walls), how it moves, which
balls fill it, which materials touch, which effects act, and how the balls start; change one with
``dataclasses.replace``. Conventions: SI units, radians, y up, the chamber centre at the body-frame
origin. Values the user gave in other units (rpm, a diameter, a fill percentage, a media mass)
are stored in SI, with what was stated beside them (``stated``, see :mod:`drumsim.units`), so
that :mod:`drumsim.scene_io`, which reads and writes TOML, saves them back as given.

Balls are spheres whose centres move in the plane (the paper's model): mass ``4/3 pi r^3 rho``,
moment of inertia ``2/5 m r^2`` about the axis normal to the plane.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import units
from .errors import SceneError, check_field_types
from .fields import Drag, Electrostatics, Fluid, Magnetics
from .fields import check_scene as check_fields
from .materials import PRESETS, Material, PairOverride, PairProperties, pair_properties
from .motion import STANDARD_GRAVITY, Motion
from .ranges import check_range
from .units import Stated

#: Solid fraction of a randomly packed bed of equal disks (Berryman, Phys. Rev. A 27, 1053 (1983):
#: random close packing in 2D, 0.82). Turns a bed fill fraction into a ball count.
RANDOM_CLOSE_PACKING_2D = 0.82

#: Largest bed fill fraction accepted: a bed at random close packing filling more than this
#: leaves no room for the balls to move, and the seeded placement (a loose lattice) needs room.
MAX_FILL = 0.85


def bed_fill_fraction(area: float, radii: np.ndarray) -> float:
    """Bed fill fraction J of balls of ``radii`` (N,) [m] in a free chamber area ``area`` [m^2]:
    their disks' area at random close packing over the chamber's (nan for an open chamber)."""
    if not area > 0:
        return math.nan
    return float(np.sum(math.pi * np.asarray(radii, dtype=float) ** 2) / RANDOM_CLOSE_PACKING_2D / area)


def _err(message: str) -> SceneError:
    return SceneError(message)


def _finite(value: float, where: str, unit: str = "") -> float:
    # a string ("0.1") or a TOML true/false is a typo for a number, not a number
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _err(f"{where}: {value!r} must be a number{(' in ' + unit) if unit else ''}")
    v = float(value)
    if not math.isfinite(v):
        raise _err(f"{where}: {v} must be finite")
    return v


def _vec2(value: Any, where: str) -> tuple[float, float]:
    try:
        x, y = value
    except (TypeError, ValueError):
        raise _err(f"{where}: {value!r} must be a pair [x, y]") from None
    return (_finite(x, where), _finite(y, where))


# ---------------------------------------------------------------------------------------------
# Balls


@dataclass(frozen=True)
class RadiusDistribution:
    """Ball radii of one species [m].

    ``fixed``: every ball has ``mean``. ``uniform``: U(low, high). ``normal``: N(mean, std)
    truncated to mean +- 3 std. Build one with :meth:`fixed`, :meth:`uniform` or :meth:`normal`.
    """

    kind: str = "fixed"
    mean: float = 0.0  # fixed, normal
    std: float = 0.0  # normal
    low: float = 0.0  # uniform
    high: float = 0.0  # uniform

    @classmethod
    def fixed(cls, radius: float) -> "RadiusDistribution":
        return cls("fixed", mean=radius)

    @classmethod
    def uniform(cls, low: float, high: float) -> "RadiusDistribution":
        return cls("uniform", low=low, high=high)

    @classmethod
    def normal(cls, mean: float, std: float) -> "RadiusDistribution":
        return cls("normal", mean=mean, std=std)

    def __post_init__(self) -> None:
        check_field_types(self, "radius")
        if self.kind not in ("fixed", "uniform", "normal"):
            raise _err(f"radius: distribution '{self.kind}' is unknown (allowed: fixed, uniform, normal)")
        if self.kind == "uniform" and not self.high > self.low:
            raise _err(f"radius: uniform [{self.low}, {self.high}] m needs low < high")
        if self.kind == "normal" and not self.std >= 0:
            raise _err(f"radius: std {self.std} m must be >= 0")
        if not self.minimum > 0:
            raise _err(f"radius: smallest radius {self.minimum:.6g} m must be > 0 ({self.kind} distribution)")
        check_range(self.minimum, "ball radius", "radius", f"smallest radius ({self.kind} distribution)")
        check_range(self.maximum, "ball radius", "radius", f"largest radius ({self.kind} distribution)")

    @property
    def minimum(self) -> float:
        return {"fixed": self.mean, "uniform": self.low, "normal": self.mean - 3 * self.std}[self.kind]

    @property
    def maximum(self) -> float:
        return {"fixed": self.mean, "uniform": self.high, "normal": self.mean + 3 * self.std}[self.kind]

    @property
    def average(self) -> float:
        """E[r] [m]."""
        return 0.5 * (self.low + self.high) if self.kind == "uniform" else self.mean

    @property
    def mean_square(self) -> float:
        """E[r^2] [m^2], for turning an area into a count."""
        if self.kind == "uniform":
            return (self.low ** 2 + self.low * self.high + self.high ** 2) / 3.0
        return self.mean ** 2 + self.std ** 2

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) radii [m]."""
        if self.kind == "fixed":
            return np.full(n, self.mean)
        if self.kind == "uniform":
            return rng.uniform(self.low, self.high, n)
        return np.clip(rng.normal(self.mean, self.std, n), self.minimum, self.maximum)


@dataclass(frozen=True)
class Species:
    """One kind of ball: media, or parts modelled as balls. Give ``count`` or ``fill``.

    ``fill`` is the bed fill fraction J: the share of the free chamber area that the bed (balls and
    the voids between them, at random close packing) takes, the drum-milling convention.
    """

    name: str
    radius: RadiusDistribution
    material: str
    count: int | None = None
    fill: float | None = None
    #: as given: radius as "diameter", fill as "fill_percent" or "mass" (kg), material as "media"
    stated: Stated = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        where = f"species '{self.name}'"
        check_field_types(self, where)
        object.__setattr__(self, "stated", units.check_stated(
            self.stated, where, {"radius": ("diameter",), "fill": ("fill_percent", "mass"), "material": ("media",)}))
        if (self.count is None) == (self.fill is None):
            raise _err(f"{where}: give exactly one of count (balls) or fill (bed fraction of the chamber)")
        if self.count is not None and (int(self.count) != self.count or self.count < 0):
            raise _err(f"{where}: count {self.count} must be a whole number >= 0")
        check_range(self.count, "count", where)
        if self.fill is not None and not (0.0 < self.fill <= MAX_FILL):
            raise _err(f"{where}: fill {self.fill} must be in (0, {MAX_FILL}]")


@dataclass(frozen=True)
class Ball:
    """One ball placed by hand (validation scenes: impacts, a ball on an incline)."""

    species: str
    position: tuple[float, float]  # m, lab frame at t = 0
    velocity: tuple[float, float] = (0.0, 0.0)  # m/s
    spin: float = 0.0  # rad/s, counter-clockwise positive
    radius: float | None = None  # m; None = the species' mean radius
    charge: float | None = None  # C; None = the species' (electrostatic.charges)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec2(self.position, "ball position"))
        object.__setattr__(self, "velocity", _vec2(self.velocity, "ball velocity"))
        where = f"ball of '{self.species}'"
        check_field_types(self, where)
        if self.radius is not None and not self.radius > 0:
            raise _err(f"{where}: radius {self.radius} m must be > 0")
        check_range(self.radius, "ball radius", where, "radius")
        for x in self.position:
            check_range(x, "position", where, "position")
        check_range(math.hypot(*self.velocity), "speed", where, "speed |velocity|")
        check_range(self.spin, "spin", where)


@dataclass(frozen=True)
class InitialState:
    """How the balls start. With no ``balls``, species counts are placed at random (seeded)
    without overlap on a loose lattice, then settle under gravity for ``settle_time`` [s] with the
    chamber at rest, before t = 0. With ``balls``, exactly those balls start as given."""

    balls: tuple[Ball, ...] = ()
    settle_time: float | None = None  # s; None = 0.5 s for random placement, 0 for explicit balls

    def __post_init__(self) -> None:
        object.__setattr__(self, "balls", tuple(self.balls))
        check_field_types(self, "initial")
        if self.settle_time is not None and not self.settle_time >= 0:
            raise _err(f"initial.settle_time {self.settle_time} s must be >= 0")
        check_range(self.settle_time, "time", "initial", "settle_time")

    @property
    def settle_duration(self) -> float:
        if self.settle_time is not None:
            return self.settle_time
        return 0.0 if self.balls else 0.5


# ---------------------------------------------------------------------------------------------
# Chamber


@dataclass(frozen=True)
class Lifter:
    """Flat bar(s) standing on the chamber wall, pointing at the centre.

    ``angle`` [rad] is where the first one stands (body frame, from +x); ``count`` of them are
    spaced evenly round the wall. ``width`` 0 is a thin plate (one segment), > 0 a rectangular bar.
    """

    height: float  # m
    angle: float = 0.0  # rad
    count: int = 1
    width: float = 0.0  # m

    def __post_init__(self) -> None:
        check_field_types(self, "chamber.lifters")
        if not self.height > 0:
            raise _err(f"chamber.lifters: height {self.height} m must be > 0")
        if int(self.count) != self.count or self.count < 1:
            raise _err(f"chamber.lifters: count {self.count} must be a whole number >= 1")
        if not self.width >= 0:
            raise _err(f"chamber.lifters: width {self.width} m must be >= 0")
        check_range(self.count, "lifter count", "chamber.lifters", "count")
        check_range(self.height, "size", "chamber.lifters", "height")
        if self.width:
            check_range(self.width, "size", "chamber.lifters", "width")
        check_range(self.angle, "angle", "chamber.lifters", "angle")


@dataclass(frozen=True)
class Obstacle:
    """A round convex body fixed to the chamber: a shaft, or a part being finished."""

    center: tuple[float, float]  # m, body frame
    radius: float  # m
    material: str | None = None  # None = the chamber's material
    name: str = "part"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec2(self.center, f"obstacle '{self.name}' center"))
        check_field_types(self, f"obstacle '{self.name}'")
        if not self.radius > 0:
            raise _err(f"obstacle '{self.name}': radius {self.radius} m must be > 0")
        for x in self.center:
            check_range(x, "position", f"obstacle '{self.name}'", "center")
        check_range(self.radius, "size", f"obstacle '{self.name}'", "radius")


@dataclass(frozen=True)
class FlatWall:
    """An explicit flat wall (a plane seen edge-on): a segment fixed to the chamber."""

    start: tuple[float, float]  # m, body frame
    end: tuple[float, float]  # m, body frame
    material: str | None = None  # None = the chamber's material

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _vec2(self.start, "wall start"))
        object.__setattr__(self, "end", _vec2(self.end, "wall end"))
        check_field_types(self, "chamber.walls")
        if self.start == self.end:
            raise _err(f"chamber.walls: wall from {self.start} to {self.end} has zero length")
        for x in (*self.start, *self.end):
            check_range(x, "position", "chamber.walls", "end point")
        check_range(math.dist(self.start, self.end), "size", "chamber.walls", "length")


# ---------------------------------------------------------------------------------------------
# Parts

PART_SHAPES = ("round", "rectangle", "polygon")
PART_MODES = ("fixed", "free")


@dataclass(frozen=True)
class Part:
    """A part being finished: a rigid body of its own, fixed in the chamber or free among the media.

    Outline (in the part's own frame; :mod:`drumsim.parts` turns it into surfaces): ``round``
    (``radius``), ``rectangle`` (``size`` = [width, height]) or ``polygon`` (convex ``vertices``,
    or a regular polygon of ``sides`` and circumradius ``radius``). Sides are flat; every corner is
    rounded with ``edge_radius`` (deburred; 0 = sharp, a vertex), the rounding kept inside the
    nominal outline. The part's frame has its origin at the centroid of the (rounded) outline, so
    ``position`` is where its centre of mass is: in the chamber's body frame for a ``fixed`` part
    (it turns with the chamber), in the lab frame at the start of settling for a ``free`` one (then
    ``velocity`` [m/s] and ``spin`` [rad/s] are its start); ``angle`` [rad] turns the outline.

    Mass and inertia: the part is its outline extruded by ``thickness`` [m] along the drum axis,
    m = rho A t, I = rho t J (J the outline's polar second moment about the centroid). Without
    ``thickness`` it takes t = 4/3 sqrt(A / pi), the mean thickness of the sphere whose cross-section
    has the outline's area: the balls are spheres, so a round part without thickness weighs
    exactly what a ball of its radius weighs (its inertia is the prism's, 1/2 m R^2, not 2/5 m R^2).
    """

    name: str
    shape: str = "rectangle"
    material: str = "steel"
    mode: str = "fixed"
    position: tuple[float, float] = (0.0, 0.0)  # m, centroid (body frame if fixed, lab if free)
    angle: float = 0.0  # rad
    radius: float | None = None  # m: round; polygon of ``sides``: circumradius
    size: tuple[float, float] | None = None  # m: rectangle [width, height]
    sides: int = 0  # polygon: a regular one of this many sides
    vertices: tuple[tuple[float, float], ...] = ()  # m: polygon, convex, part frame
    edge_radius: float = 0.0  # m, radius of every corner (0: sharp)
    thickness: float | None = None  # m along the axis; None: 4/3 sqrt(A / pi)
    velocity: tuple[float, float] = (0.0, 0.0)  # m/s, free parts
    spin: float = 0.0  # rad/s, free parts

    def __post_init__(self) -> None:
        where = f"part '{self.name}'"
        object.__setattr__(self, "position", _vec2(self.position, f"{where}: position"))
        object.__setattr__(self, "velocity", _vec2(self.velocity, f"{where}: velocity"))
        if self.size is not None:
            object.__setattr__(self, "size", _vec2(self.size, f"{where}: size"))
        try:
            verts = tuple(_vec2(v, f"{where}: vertices") for v in self.vertices)
        except TypeError:
            raise _err(f"{where}: vertices {self.vertices!r} must be a list of [x, y] pairs") from None
        object.__setattr__(self, "vertices", verts)
        check_field_types(self, where)
        if not self.name:
            raise _err("part: a part needs a non-empty name")
        if self.shape not in PART_SHAPES:
            raise _err(f"{where}: shape '{self.shape}' is unknown (allowed: {', '.join(PART_SHAPES)})")
        if self.mode not in PART_MODES:
            raise _err(f"{where}: mode '{self.mode}' is unknown (allowed: {', '.join(PART_MODES)})")
        given = {k for k in ("radius", "size") if getattr(self, k) is not None}
        given |= {k for k in ("sides", "vertices") if getattr(self, k)}
        wanted = {"round": [{"radius"}], "rectangle": [{"size"}],
                  "polygon": [{"vertices"}, {"sides", "radius"}]}[self.shape]
        if given not in wanted:
            need = " or ".join(" and ".join(sorted(w)) for w in wanted)
            raise _err(f"{where}: a {self.shape} part takes {need} (got {', '.join(sorted(given)) or 'none'})")
        if self.radius is not None and not self.radius > 0:
            raise _err(f"{where}: radius {self.radius} m must be > 0")
        if self.size is not None and not (self.size[0] > 0 and self.size[1] > 0):
            raise _err(f"{where}: size {list(self.size)} m must be > 0 in both directions")
        if self.sides and (int(self.sides) != self.sides or self.sides < 3):
            raise _err(f"{where}: sides {self.sides} must be a whole number >= 3")
        if not self.edge_radius >= 0:
            raise _err(f"{where}: edge_radius {self.edge_radius} m must be >= 0")
        if self.shape == "round" and self.edge_radius:
            raise _err(f"{where}: a round part has no edges (edge_radius {self.edge_radius} m must be 0)")
        if self.thickness is not None and not self.thickness > 0:
            raise _err(f"{where}: thickness {self.thickness} m must be > 0")
        if self.mode == "fixed" and (self.velocity != (0.0, 0.0) or self.spin):
            raise _err(f"{where}: a fixed part moves with the chamber; velocity and spin are for free parts")
        from .parts import part_outline

        part_outline(self)  # refuses a concave outline or an edge radius the outline cannot hold

    @property
    def is_free(self) -> bool:
        return self.mode == "free"


CHAMBER_SHAPES = ("circle", "polygon", "open")


@dataclass(frozen=True)
class Chamber:
    """The vessel, in its body frame (centre at the origin).

    ``circle``: a drum, a concave wall of ``radius``. ``polygon``: a segmented barrel of ``sides``
    flat sides with circumradius ``radius``, a flat side at the bottom when ``orientation`` is 0.
    ``open``: no enclosing wall, only the explicit ``walls`` (validation scenes).
    ``depth`` is the slice thickness [m] that per-metre figures divide by; None = one diameter of
    the largest ball. ``length`` is the drum's length [m], for a fill given as a media mass;
    None = not given.
    """

    shape: str = "circle"
    radius: float = 0.1  # m
    sides: int = 0
    orientation: float = 0.0  # rad
    material: str = "steel"
    depth: float | None = None  # m
    lifters: tuple[Lifter, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    walls: tuple[FlatWall, ...] = ()
    length: float | None = None  # m
    stated: Stated = field(default=(), compare=False, repr=False)  # radius as "diameter"

    def __post_init__(self) -> None:
        for name in ("lifters", "obstacles", "walls"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        check_field_types(self, "chamber")
        object.__setattr__(self, "stated", units.check_stated(self.stated, "chamber", {"radius": ("diameter",)}))
        if self.length is not None and not self.length > 0:
            raise _err(f"chamber.length {self.length} m must be > 0")
        if self.shape not in CHAMBER_SHAPES:
            raise _err(f"chamber.shape '{self.shape}' is unknown (allowed: {', '.join(CHAMBER_SHAPES)})")
        if self.shape != "open" and not self.radius > 0:
            raise _err(f"chamber.radius {self.radius} m must be > 0")
        if self.shape != "open":
            check_range(self.radius, "chamber radius", "chamber", "radius")
        check_range(self.orientation, "angle", "chamber", "orientation")
        check_range(self.depth, "length", "chamber", "depth")
        check_range(self.length, "length", "chamber", "length")
        if self.shape == "polygon" and (int(self.sides) != self.sides or self.sides < 3):
            raise _err(f"chamber.sides {self.sides} must be a whole number >= 3 for a polygon")
        if self.shape == "polygon":
            check_range(self.sides, "sides", "chamber", "sides")
        if self.shape != "polygon" and self.sides:
            raise _err(f"chamber.sides {self.sides} is only for shape 'polygon' (shape is '{self.shape}')")
        if self.shape == "open" and self.lifters:
            raise _err("chamber: an 'open' chamber has no wall to stand lifters on")
        if self.depth is not None and not self.depth > 0:
            raise _err(f"chamber.depth {self.depth} m must be > 0")
        for lifter in self.lifters:
            if lifter.height >= self.inscribed_radius:
                raise _err(f"chamber.lifters: height {lifter.height} m must be < the inscribed "
                           f"radius {self.inscribed_radius:.4g} m")
            if lifter.width >= self.inscribed_radius:
                raise _err(f"chamber.lifters: width {lifter.width} m must be < the inscribed "
                           f"radius {self.inscribed_radius:.4g} m")
        for ob in self.obstacles:
            reach = math.hypot(*ob.center) + ob.radius
            if self.shape != "open" and reach >= self.inscribed_radius:
                raise _err(f"obstacle '{ob.name}' (centre {ob.center}, radius {ob.radius} m) does not "
                           f"fit inside the chamber: |centre| + radius = {reach:.4g} m must be < the "
                           f"inscribed radius {self.inscribed_radius:.4g} m")

    @property
    def inscribed_radius(self) -> float:
        """Radius of the largest circle inside the wall [m] (= radius for a drum)."""
        if self.shape == "polygon":
            return self.radius * math.cos(math.pi / self.sides)
        return self.radius

    @property
    def area(self) -> float:
        """Free area inside the wall, less obstacles [m^2]; 0 for an open chamber."""
        if self.shape == "open":
            return 0.0
        if self.shape == "circle":
            a = math.pi * self.radius ** 2
        else:
            a = 0.5 * self.sides * self.radius ** 2 * math.sin(2 * math.pi / self.sides)
        return a - sum(math.pi * o.radius ** 2 for o in self.obstacles)

    def surface_materials(self) -> set[str]:
        names = {self.material}
        names.update(o.material for o in self.obstacles if o.material)
        names.update(w.material for w in self.walls if w.material)
        return names


# ---------------------------------------------------------------------------------------------
# Scene


@dataclass(frozen=True)
class Scene:
    """Everything a backend needs to simulate, and nothing about how."""

    name: str
    chamber: Chamber
    species: tuple[Species, ...]
    motion: Motion = field(default_factory=Motion)
    effects: tuple[str, ...] = ("gravity", "contact", "friction")
    materials: tuple[Material, ...] = ()  # every material used; presets are filled in by name
    pairs: tuple[PairOverride, ...] = ()
    gravity: tuple[float, float] = (0.0, -STANDARD_GRAVITY)  # m/s^2, acts only with effect 'gravity'
    initial: InitialState = field(default_factory=InitialState)
    parts: tuple[Part, ...] = ()  # rigid parts, fixed or free (drumsim.parts)
    duration: float = 1.0  # s, default length of a run
    frame_dt: float = 0.01  # s, default interval between recorded frames
    description: str = ""
    #: the machine preset (drumsim.machines) that built this scene, so that it saves in the
    #: machine's terms while it still describes the scene; no part of equality
    machine: Any = field(default=None, compare=False, repr=False)
    #: what the balls move in and what acts on them from afar (drumsim.fields): the data of the
    #: effects 'drag', 'electrostatic' and 'magnetic'
    fluid: Fluid | None = None
    drag: Drag = field(default_factory=Drag)
    electrostatic: Electrostatics | None = None
    magnetic: Magnetics | None = None

    def __post_init__(self) -> None:
        from .effects import EFFECTS

        if isinstance(self.effects, str):
            raise _err(f"effects: {self.effects!r} must be a list of effect names (allowed: {', '.join(EFFECTS)})")
        object.__setattr__(self, "species", tuple(self.species))
        object.__setattr__(self, "effects", tuple(self.effects))
        object.__setattr__(self, "pairs", tuple(self.pairs))
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "gravity", _vec2(self.gravity, "gravity"))
        check_field_types(self, "")
        if not self.name:
            raise _err("name: a scene needs a non-empty name")
        if not self.species:
            raise _err("species: a scene needs at least one species")
        names = [s.name for s in self.species]
        if len(set(names)) != len(names):
            raise _err(f"species: names must be unique (got {names})")
        for e in self.effects:
            if not isinstance(e, str):
                raise _err(f"effects: {e!r} must be an effect's name (allowed: {', '.join(EFFECTS)})")
            if e not in EFFECTS:
                raise _err(f"effects: '{e}' is unknown (allowed: {', '.join(EFFECTS)})")
        if len(set(self.effects)) != len(self.effects):
            raise _err(f"effects: {list(self.effects)} lists an effect twice")
        for needs, needed in (("friction", "contact"), ("rolling", "contact")):
            if needs in self.effects and needed not in self.effects:
                raise _err(f"effects: '{needs}' acts through contacts and needs 'contact' too")
        # Resolve materials: the scene's own first, then presets by name.
        own = {m.name: m for m in self.materials}
        if len(own) != len(self.materials):
            raise _err("materials: names must be unique")
        wanted = {s.material for s in self.species} | self.chamber.surface_materials()
        wanted.update(p.material for p in self.parts)
        for p in self.pairs:
            wanted.update(p.materials)
        for name in sorted(wanted - own.keys()):
            if name not in PRESETS:
                raise _err(f"material '{name}' is neither defined in [materials] nor a preset "
                           f"(presets: {', '.join(sorted(PRESETS))})")
            own[name] = PRESETS[name]
        object.__setattr__(self, "materials", tuple(own[k] for k in sorted(own)))
        check_range(math.hypot(*self.gravity), "gravity", "", "gravity |g|")
        if not self.duration > 0:
            raise _err(f"duration {self.duration} s must be > 0")
        check_range(self.duration, "time", "", "duration")
        if not (0 < self.frame_dt <= self.duration):
            raise _err(f"frame_dt {self.frame_dt} s must be in (0, duration = {self.duration} s]")
        check_range(self.frame_dt, "frame interval", "", "frame_dt")
        species_names = set(names)
        for b in self.initial.balls:
            if b.species not in species_names:
                raise _err(f"initial.balls: species '{b.species}' is not in species ({', '.join(names)})")
        if self.initial.balls and any(s.count or s.fill is not None for s in self.species):
            raise _err("initial.balls: with explicit balls, species take no count or fill (give count = 0)")
        self._check_parts()
        if not self.initial.balls:
            if self.chamber.shape == "open" and any(s.count or s.fill is not None for s in self.species):
                raise _err("initial: an open chamber has no inside to fill; place balls explicitly")
            smallest = min(s.radius.minimum for s in self.species)
            check_range(self.chamber.radius / smallest, "chamber/ball radius ratio", "species",
                        f"chamber radius {self.chamber.radius:g} m / smallest ball radius {smallest:g} m =")
            self._check_fill()
        check_fields(self)

    # -- derived quantities (pure functions of the data) -------------------------------------

    def material(self, name: str) -> Material:
        for m in self.materials:
            if m.name == name:
                return m
        raise KeyError(name)

    def pair(self, a: str, b: str) -> PairProperties:
        """Pair values for materials named ``a`` and ``b``."""
        return pair_properties(self.material(a), self.material(b), self.pairs)

    def ball_counts(self) -> tuple[int, ...]:
        """Number of balls of each species."""
        if self.initial.balls:
            return tuple(sum(1 for b in self.initial.balls if b.species == s.name) for s in self.species)
        area = self.free_area
        return tuple(
            int(s.count) if s.count is not None
            else max(1, round(s.fill * area * RANDOM_CLOSE_PACKING_2D / (math.pi * s.radius.mean_square)))
            for s in self.species
        )

    @property
    def n_balls(self) -> int:
        return sum(self.ball_counts())

    @property
    def depth(self) -> float:
        """Slice depth [m] for per-metre figures."""
        if self.chamber.depth is not None:
            return self.chamber.depth
        return 2.0 * max(s.radius.maximum for s in self.species)

    @property
    def max_radius(self) -> float:
        if self.initial.balls:
            return max(self._ball_radius(b) for b in self.initial.balls)
        return max(s.radius.maximum for s in self.species)

    @property
    def min_radius(self) -> float:
        if self.initial.balls:
            return min(self._ball_radius(b) for b in self.initial.balls)
        return min(s.radius.minimum for s in self.species)

    def _ball_radius(self, b: Ball) -> float:
        return b.radius if b.radius is not None else self.species_named(b.species).radius.average

    def species_named(self, name: str) -> Species:
        return next(s for s in self.species if s.name == name)

    @property
    def mean_ball_radius(self) -> float:
        """Mean radius [m] of the balls the scene starts with (weighted by count): the r of the
        critical speed sqrt(g / (R - r))."""
        if self.initial.balls:
            return float(np.mean([self._ball_radius(b) for b in self.initial.balls]))
        counts = self.ball_counts()
        total = sum(counts)
        if total == 0:
            return float(np.mean([s.radius.average for s in self.species]))
        return sum(n * s.radius.average for n, s in zip(counts, self.species)) / total

    @property
    def fill_fraction(self) -> float:
        """Bed fill fraction J the balls are expected to take: their disks' area (mean square radius
        times count) at random close packing over the chamber's free area. The drum-milling
        convention: a bed filling the chamber to its centre line is J = 0.5. nan for an open
        chamber; :func:`bed_fill_fraction` gives it for sampled radii."""
        area = self.free_area
        if not area > 0:
            return math.nan
        solid = sum(n * math.pi * s.radius.mean_square for n, s in zip(self.ball_counts(), self.species))
        return solid / RANDOM_CLOSE_PACKING_2D / area

    @property
    def free_area(self) -> float:
        """Chamber area the balls can take [m^2]: inside the wall, less obstacles and parts."""
        from .parts import part_outline

        return self.chamber.area - sum(part_outline(p).area for p in self.parts)

    def _check_parts(self) -> None:
        from .parts import part_outline

        names = [p.name for p in self.parts]
        if len(set(names)) != len(names):
            raise _err(f"parts: names must be unique (got {names})")
        ch = self.chamber
        for p in self.parts:
            reach = math.hypot(*p.position) + part_outline(p).bounding_radius
            if p.mode == "fixed" and ch.shape != "open" and reach >= ch.inscribed_radius:
                raise _err(f"part '{p.name}' (centre {p.position}, reaching {part_outline(p).bounding_radius:.4g} m "
                           f"from it) does not fit inside the chamber: {reach:.4g} m must be < the inscribed "
                           f"radius {ch.inscribed_radius:.4g} m")
            self._check_part_clear(p)

    def _check_part_clear(self, p: Part) -> None:
        """Refuse a part that starts reaching outside the wall or into a lifter, a flat wall or an
        obstacle (its outline against points along every segment, 1/50 of it apart; touching is allowed)."""
        from .geometry import chamber_geometry, rounded_polygon_distance, to_body_frame
        from .parts import part_outline

        geom = chamber_geometry(self.chamber, {m.name: k for k, m in enumerate(self.materials)})
        o = part_outline(p)
        # the part's pose in the chamber's body frame at t = 0
        if p.mode == "fixed":
            centre, angle = np.asarray(p.position), p.angle
        else:
            a0 = float(self.motion.angle(0.0))
            centre, angle = to_body_frame(np.asarray(p.position), a0, self.motion.offset(0.0)), p.angle - a0
        c, sn = math.cos(angle), math.sin(angle)
        ring = o.polyline(4) @ np.array([[c, sn], [-sn, c]]) + centre
        where = f"part '{p.name}' at position {p.position} m, angle {p.angle} rad"
        if geom.closed and not geom.inside(ring).all():
            raise _err(f"{where}: its outline reaches outside the chamber (allowed: wholly inside the wall)")
        u = np.linspace(0.0, 1.0, 51)[:, None]
        for ax, ay, bx, by in geom.segments:
            pts = np.array([ax, ay]) + u * np.array([bx - ax, by - ay]) - centre
            local = pts @ np.array([[c, -sn], [sn, c]])
            if min(rounded_polygon_distance(x, y, o.inner, o.rho)[0] for x, y in local) < -1e-9 * o.bounding_radius:
                raise _err(f"{where}: overlaps the wall or lifter from ({ax:.4g}, {ay:.4g}) to ({bx:.4g}, {by:.4g}) m "
                           "(allowed: clear of every surface)")
        for cx, cy, r in geom.convex:
            x, y = (np.array([cx, cy]) - centre) @ np.array([[c, -sn], [sn, c]])
            if rounded_polygon_distance(x, y, o.inner, o.rho)[0] < r * (1 - 1e-9):
                raise _err(f"{where}: overlaps the obstacle at ({cx:.4g}, {cy:.4g}) m (allowed: clear of every surface)")

    def _check_fill(self) -> None:
        """The bed must fit: at most MAX_FILL of the chamber's area (a species given by its fill
        counts with that fill, not with the rounding of its ball count), and no more balls than
        random placement can place (:func:`drumsim.initial.placement_capacity`). Rigid parts alone
        (no ball counted) need no bed."""
        if self.parts and not any(s.count or s.fill is not None for s in self.species):
            return
        area = self.free_area
        if not area > 0:
            raise _err(f"chamber: no free area inside the wall ({area:.4g} m^2: the obstacles fill it)")
        counts = self.ball_counts()
        fill = sum(s.fill if s.fill is not None else n * math.pi * s.radius.mean_square / RANDOM_CLOSE_PACKING_2D / area
                   for s, n in zip(self.species, counts))
        if fill > MAX_FILL * (1 + 1e-12):
            raise _err(f"species: the balls cannot fit: their bed ({fill * area:.4g} m^2 at random close packing) "
                       f"would take {fill:.4%} of the chamber's free area {area:.4g} m^2 "
                       f"(allowed: at most {MAX_FILL:.1%})")
        n = sum(counts)
        if n == 0:
            raise _err("species: the scene has no balls (every count is 0; give a count or fill, or initial.balls)")
        from .initial import placement_capacity

        room = placement_capacity(self)
        if room is not None and n > room:
            raise _err(f"species: the balls cannot fit: {n} balls of radius up to {self.max_radius:.4g} m, and random "
                       f"placement has room for only {room} in this chamber (bed fill {fill:.3g}; at most about "
                       f"{fill * room / n:.3g} fits); lower count or fill")

    # -- TOML (drumsim.scene_io) --------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """A TOML-ready dict (no None values) that :meth:`from_dict` reads back to an equal scene,
        in the units the scene was given in."""
        from .scene_io import scene_to_dict

        return scene_to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scene":
        from .scene_io import scene_from_dict

        return scene_from_dict(data)

    def to_toml(self, path: str | Path | None = None) -> str:
        from .scene_io import scene_to_toml

        return scene_to_toml(self, path)


def vars_(obj: Any) -> dict[str, Any]:
    """Shallow field dict of a dataclass instance (its compared fields: not what was stated)."""
    import dataclasses

    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.compare}


def load_scene(name_or_path: str | Path) -> Scene:
    """A bundled scene by name or a scene file by path (:func:`drumsim.scene_io.load_scene`)."""
    from .scene_io import load_scene as load

    return load(name_or_path)


def bundled_scenes() -> list[str]:
    """Names of the bundled scenes (:func:`drumsim.scene_io.bundled_scenes`)."""
    from .scene_io import bundled_scenes as names

    return names()
