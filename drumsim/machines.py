"""Finishing machines in their own words: presets that build scenes.

A preset is a frozen dataclass of what a process engineer says about a machine (drum diameter,
speed in rpm or % of critical, fill, media), validated like the rest of a scene;
:meth:`Machine.scene` builds the :class:`~drumsim.scene.Scene` it describes, and that scene
remembers its preset, so that :mod:`drumsim.scene_io` saves it as the preset's ``[machine]``
table for as long as the table still builds it::

    [machine]
    type = "planetary"         # barrel | hexagonal | octagonal | rocking | planetary | vibratory
    drum_diameter = 0.2        # m
    turret_radius = 0.15       # m
    turret_rpm = 200
    ratio = -1.0               # chamber turns relative to the turret arm per turret turn
    fill = 0.5                 # bed fraction of the chamber volume
    media = "ceramic"          # drumsim.media catalogue
    media_diameter = 0.006     # m

Each preset names its reference and the ranges the machine is used in (:attr:`Machine.RANGES`);
a value outside them is allowed (the physics holds) and :meth:`Machine.notes` says so. Media are
balls with a +-10 % spread of diameter round ``media_diameter``: equal disks crystallise in a
plane, which no real load does (the bundled drum scenes use the same spread).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

from . import units
from .errors import SceneError, check_field_types
from .materials import PRESETS
from .media import MEDIA
from .motion import STANDARD_GRAVITY, Motion, Oscillation, Revolution, Rotation, Vibration
from .scene import MAX_FILL, Chamber, InitialState, Lifter, RadiusDistribution, Scene, Species

#: Half-width of the media's diameter spread, as a fraction of the diameter (see the module docstring).
SIZE_SPREAD = 0.1

_BARREL_FILL = ("kramer.vserve.co, 'Mass finishing basics part 2': a rotary barrel is filled 50-60 % "
                "full so that the top layer slides down as the load turns over")
_REGIMES = ("Mellmann, Powder Technol. 118, 251 (2001), Table 1: Fr 1e-4 (rolling) to 1 (centrifuging); "
            "a finishing barrel tumbles its load and must not centrifuge it")


@dataclass(frozen=True, kw_only=True)
class Machine:
    """What every machine has: a drum, a liner, and a load of media. Give ``fill`` (bed fraction
    of the chamber's volume, the drum-milling convention) or ``media_mass`` [kg] with
    ``drum_length`` [m]."""

    type: ClassVar[str] = ""
    REFERENCE: ClassVar[str] = ""
    #: field -> (low, high, source): the range the machine is used in
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {}

    drum_diameter: float  # m (polygon barrels: across the corners)
    fill: float | None = None  # bed fraction of the chamber volume
    media_mass: float | None = None  # kg of media, with drum_length
    drum_length: float | None = None  # m
    media: str = "ceramic"  # drumsim.media catalogue name
    media_diameter: float | None = None  # m; None = the medium's typical size
    liner: str = "rubber_liner"  # material of the chamber wall (drumsim.materials preset)
    lifters: int = 0  # ribs or lifter bars on the wall
    lifter_height: float | None = None  # m; None = one media radius (a ribbed liner)

    def __post_init__(self) -> None:
        where = f"machine '{self.type}'"
        check_field_types(self, where)
        if not self.drum_diameter > 0:
            raise SceneError(f"{where}: drum_diameter {self.drum_diameter} m must be > 0")
        if (self.fill is None) == (self.media_mass is None):
            raise SceneError(f"{where}: give exactly one of fill (bed fraction of the chamber volume) or "
                             "media_mass (kg, with drum_length)")
        if self.fill is not None and not 0 < self.fill <= MAX_FILL:
            raise SceneError(f"{where}: fill {self.fill} must be in (0, {MAX_FILL}]")
        if self.media_mass is not None and self.drum_length is None:
            raise SceneError(f"{where}: media_mass {self.media_mass} kg needs drum_length (m)")
        for name in ("media_mass", "drum_length", "media_diameter", "lifter_height"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise SceneError(f"{where}: {name} {v} must be > 0")
        if self.media not in MEDIA:
            raise SceneError(f"{where}: media '{self.media}' is not in the catalogue (media: {', '.join(MEDIA)})")
        lo, hi = MEDIA[self.media].diameters
        if not lo <= self.diameter <= hi:
            raise SceneError(f"{where}: media_diameter {self.diameter} m is outside the sizes of "
                             f"{self.media} media, [{lo}, {hi}] m")
        if self.liner not in PRESETS:
            raise SceneError(f"{where}: liner '{self.liner}' is not a material preset "
                             f"(presets: {', '.join(sorted(PRESETS))})")
        if int(self.lifters) != self.lifters or self.lifters < 0:
            raise SceneError(f"{where}: lifters {self.lifters} must be a whole number >= 0")

    # -- the pieces of a scene ----------------------------------------------------------------

    @property
    def diameter(self) -> float:
        """m, the media's mean diameter."""
        return self.media_diameter if self.media_diameter is not None else MEDIA[self.media].typical_diameter

    @property
    def radius(self) -> float:
        """m, the chamber's (circum)radius."""
        return 0.5 * self.drum_diameter

    def _chamber(self, shape: str = "circle", sides: int = 0) -> Chamber:
        lifters = ()
        if self.lifters:
            h = self.lifter_height if self.lifter_height is not None else 0.5 * self.diameter
            lifters = (Lifter(height=h, count=self.lifters),)
        return Chamber(shape=shape, radius=self.radius, sides=sides, material=self.liner, lifters=lifters,
                       length=self.drum_length, stated=(("radius", "diameter", self.drum_diameter),))

    def _species(self, chamber: Chamber) -> Species:
        med = MEDIA[self.media]
        d = self.diameter
        radius = RadiusDistribution.uniform(0.5 * d * (1 - SIZE_SPREAD), 0.5 * d * (1 + SIZE_SPREAD))
        stated = [("material", "media", self.media)]
        fill = self.fill
        if self.media_mass is not None:
            fill = units.fill_from_mass(self.media_mass, med.bulk_density, chamber.area, self.drum_length)
            stated.append(("fill", "mass", self.media_mass))
        return Species("media", radius, med.material.name, fill=fill, stated=tuple(stated))

    def _chamber_shape(self) -> Chamber:
        return self._chamber()

    def _motion(self, scene: Scene) -> Motion:
        raise NotImplementedError

    def _gravity(self) -> tuple[float, float]:
        return (0.0, -STANDARD_GRAVITY)

    def describe(self) -> str:
        """One line in the machine's terms."""
        raise NotImplementedError

    def _load(self) -> str:
        amount = f"{self.fill:.0%} fill" if self.fill is not None else f"{self.media_mass:g} kg"
        return f"{amount} of {self.diameter * 1e3:g} mm {self.media} media"

    def scene(self, name: str | None = None, *, description: str = "", duration: float = 1.0,
              frame_dt: float = 0.01, effects: tuple[str, ...] | None = None,
              initial: InitialState | None = None, parts: tuple = ()) -> Scene:
        """The scene of this machine (effects default: gravity, contact, friction, rolling), with the
        rigid ``parts`` (:class:`drumsim.scene.Part`) in it."""
        chamber = self._chamber_shape()
        species = self._species(chamber)
        mat = MEDIA[self.media].material
        scene = Scene(
            name=name or self.type, description=description or self.describe(), chamber=chamber,
            species=(species,), effects=tuple(effects) if effects is not None else
            ("gravity", "contact", "friction", "rolling"),
            materials=() if mat.name in PRESETS else (mat,), gravity=self._gravity(),
            initial=initial if initial is not None else InitialState(), duration=duration, frame_dt=frame_dt,
            parts=tuple(parts), machine=self)
        return dataclasses.replace(scene, motion=self._motion(scene))

    def to_dict(self) -> dict[str, Any]:
        """The ``[machine]`` table: the type and every field given (None left out)."""
        out: dict[str, Any] = {"type": self.type}
        out.update({f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None})
        return out

    def notes(self) -> list[str]:
        """Where this machine is outside the ranges it is used in (:attr:`RANGES`)."""
        out = []
        for key, (lo, hi, source) in self.RANGES.items():
            v = self.derived(key)
            if v is not None and math.isfinite(v) and not lo <= v <= hi:
                out.append(f"{key} {v:.3g} is outside the usual {lo:g} to {hi:g} ({source})")
        return out

    def derived(self, key: str) -> float | None:
        """A field, or a derived value a range is stated for (e.g. 'g' of a planetary barrel)."""
        return getattr(self, key, None)


@dataclass(frozen=True, kw_only=True)
class _Turning(Machine):
    """A barrel turning about its own axis: give one of ``rpm``, ``critical_percent`` (of
    sqrt(g / (R - r)), r the media radius) or ``froude`` (omega^2 R / g); ``ramp_time`` [s]."""

    rpm: float | None = None
    critical_percent: float | None = None
    froude: float | None = None
    ramp_time: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        given = [k for k in ("rpm", "critical_percent", "froude") if getattr(self, k) is not None]
        if len(given) != 1:
            raise SceneError(f"machine '{self.type}': give exactly one of rpm, critical_percent, froude "
                             f"(got {', '.join(given) or 'none'})")
        if not self.ramp_time >= 0:
            raise SceneError(f"machine '{self.type}': ramp_time {self.ramp_time} s must be >= 0")

    def _motion(self, scene: Scene) -> Motion:
        R, g = scene.chamber.radius, STANDARD_GRAVITY
        if self.rpm is not None:
            rot = Rotation.from_rpm(self.rpm, self.ramp_time)
        elif self.froude is not None:
            rot = Rotation.from_froude(self.froude, R, g, self.ramp_time)
        else:
            rot = Rotation.from_critical_percent(self.critical_percent, R, scene.mean_ball_radius, g, self.ramp_time)
        return Motion(rotation=rot)

    def _speed(self) -> str:
        if self.rpm is not None:
            return f"{self.rpm:g} rpm"
        if self.froude is not None:
            return f"Fr = {self.froude:g}"
        return f"{self.critical_percent:g} % of critical speed"

    def derived(self, key: str) -> float | None:
        if key == "froude_number":
            r = 0.5 * self.diameter
            if self.rpm is not None:
                w = units.omega_from_rpm(self.rpm)
            elif self.froude is not None:
                return self.froude
            else:
                w = self.critical_percent / 100 * units.critical_speed(self.radius, STANDARD_GRAVITY, r)
            return units.froude_from_omega(w, self.radius, STANDARD_GRAVITY)
        return super().derived(key)


@dataclass(frozen=True, kw_only=True)
class RoundBarrel(_Turning):
    """Horizontal round (rotary) barrel: a drum turning about its horizontal axis, the load
    sliding and rolling down its surface. Default liner: 16 ribs one media radius high (a smooth
    liner does not carry a bed of balls, see the bundled scenes)."""

    type: ClassVar[str] = "barrel"
    REFERENCE: ClassVar[str] = _BARREL_FILL
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {
        "fill": (0.5, 0.6, "Kramer, rotary barrels"), "froude_number": (1e-4, 1.0, _REGIMES)}
    lifters: int = 16

    def describe(self) -> str:
        return f"Round barrel, D = {self.drum_diameter * 1e3:g} mm, {self._speed()}, {self._load()}"


@dataclass(frozen=True, kw_only=True)
class HexagonalBarrel(_Turning):
    """Hexagonal barrel (``drum_diameter`` across the corners): its flats lift the load, so no
    lifters by default."""

    type: ClassVar[str] = "hexagonal"
    SIDES: ClassVar[int] = 6
    REFERENCE: ClassVar[str] = _BARREL_FILL
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = RoundBarrel.RANGES

    def _chamber_shape(self) -> Chamber:
        return self._chamber("polygon", self.SIDES)

    def describe(self) -> str:
        return (f"{self.type.capitalize()} barrel, {self.drum_diameter * 1e3:g} mm across the corners, "
                f"{self._speed()}, {self._load()}")


@dataclass(frozen=True, kw_only=True)
class OctagonalBarrel(HexagonalBarrel):
    """Octagonal barrel (``drum_diameter`` across the corners)."""

    type: ClassVar[str] = "octagonal"
    SIDES: ClassVar[int] = 8


@dataclass(frozen=True, kw_only=True)
class RockingBarrel(Machine):
    """Oscillating (rocking) barrel: the chamber swings +-``amplitude_deg`` about its axis at
    ``frequency`` [Hz] instead of turning: the paper's rotor-type machine "rotates and/or
    oscillates" (Kipcharsky, see PAPER.md). No maker's range was found; the ranges below are what
    the model takes (a swing short of a full turn)."""

    type: ClassVar[str] = "rocking"
    REFERENCE: ClassVar[str] = "V. Kipcharsky, the BARRING program's rotating and/or oscillating chamber (PAPER.md)"
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {
        "amplitude_deg": (0.0, 180.0, "less than half a turn each way: no maker's range found")}
    amplitude_deg: float = 35.0  # deg, each way
    frequency: float = 1.5  # Hz
    lifters: int = 16

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.frequency > 0:
            raise SceneError(f"machine 'rocking': frequency {self.frequency} Hz must be > 0")

    def _motion(self, scene: Scene) -> Motion:
        return Motion(oscillations=(Oscillation(math.radians(self.amplitude_deg), self.frequency),))

    def describe(self) -> str:
        return (f"Rocking barrel, D = {self.drum_diameter * 1e3:g} mm, +-{self.amplitude_deg:g} deg at "
                f"{self.frequency:g} Hz, {self._load()}")


@dataclass(frozen=True, kw_only=True)
class PlanetaryBarrel(Machine):
    """Planetary (centrifugal) barrel: the chamber's centre is carried round a turret axis at
    ``turret_radius`` a [m] and ``turret_rpm``, while the chamber turns ``ratio`` k times relative
    to the turret arm per turret turn (k < 0: counter-rotating, the usual design; see
    :class:`drumsim.motion.Revolution` for the frames). The load feels a field of about
    Omega^2 a ("G", reported in g) turning with the turret, plus gravity when the turret axis is
    horizontal (``turret_axis = "vertical"``: gravity normal to the cross-section). The chamber
    starts below the turret axis, where the field and gravity agree, and the turret spins up over
    ``ramp_time`` [s]. ``sides`` 6 or 8 gives a hexagonal or octagonal barrel (0: round).

    Ranges: 1 to 50 g ("pressures as high as 50 Gs have been claimed", D. Davidson, "Centrifugal
    isotropic finishing", Surface Analytics / SME; "sometimes 25 times greater than the force of
    gravity"), a turret-to-barrel rate from 1:1 (abrasive) to 4:1 (gentle micro-finishing), read as
    |k| from 1 down to 1/4, and a fill of 50 to 90 % of the barrel (both: "Centrifugal barrel
    finishing: a form of high energy finishing", submitbestarticles.net, 2016). Turrets turn the
    barrels in the sense opposite to their own (Hammond Roto-Finish, RCB; Ceramed Engineers).
    """

    type: ClassVar[str] = "planetary"
    REFERENCE: ClassVar[str] = ("Hammond Roto-Finish RCB centrifugal barrel (counter-rotating barrels on a turret, "
                                "several g); Davidson, Surface Analytics (up to 50 g)")
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {
        "g": (1.0, 50.0, "Davidson: up to 50 g claimed"),
        "ratio": (-1.0, -0.25, "turret:barrel 1:1 to 4:1, counter-rotating"),
        "fill": (0.5, 0.9, "50-90 % of the barrel"),
    }
    turret_radius: float  # m, a
    turret_rpm: float  # the turret's speed, counter-clockwise positive
    ratio: float = -1.0  # k, chamber turns relative to the turret arm per turret turn
    turret_axis: str = "horizontal"  # or "vertical" (gravity normal to the cross-section)
    sides: int = 0  # 0 round, 6 hexagonal, 8 octagonal
    ramp_time: float = 0.3  # s, the turret's spin-up

    def __post_init__(self) -> None:
        super().__post_init__()
        where = "machine 'planetary'"
        if not self.turret_radius > 0:
            raise SceneError(f"{where}: turret_radius {self.turret_radius} m must be > 0")
        if self.turret_radius < self.radius:
            raise SceneError(f"{where}: turret_radius {self.turret_radius} m must be >= the drum radius "
                             f"{self.radius} m (the turret axis cannot pass through the barrel)")
        if self.turret_axis not in ("horizontal", "vertical"):
            raise SceneError(f"{where}: turret_axis '{self.turret_axis}' is unknown (allowed: horizontal, vertical)")
        if self.sides not in (0, 6, 8) and not (int(self.sides) == self.sides and self.sides >= 3):
            raise SceneError(f"{where}: sides {self.sides} must be 0 (round) or a whole number >= 3")
        if not self.ramp_time >= 0:
            raise SceneError(f"{where}: ramp_time {self.ramp_time} s must be >= 0")

    @property
    def omega(self) -> float:
        """rad/s, the turret's Omega."""
        return units.omega_from_rpm(self.turret_rpm)

    @property
    def g_level(self) -> float:
        """Omega^2 a / g: the centrifugal acceleration in g."""
        return self.omega ** 2 * self.turret_radius / STANDARD_GRAVITY

    def derived(self, key: str) -> float | None:
        return self.g_level if key == "g" else super().derived(key)

    def _chamber_shape(self) -> Chamber:
        return self._chamber("polygon", self.sides) if self.sides else self._chamber()

    def _gravity(self) -> tuple[float, float]:
        return (0.0, -STANDARD_GRAVITY) if self.turret_axis == "horizontal" else (0.0, 0.0)

    def _motion(self, scene: Scene) -> Motion:
        return Motion(revolution=Revolution.from_rpm(self.turret_radius, self.turret_rpm, self.ratio,
                                                     phase=-0.5 * math.pi, ramp_time=self.ramp_time))

    def describe(self) -> str:
        shape = {0: "round", 6: "hexagonal", 8: "octagonal"}.get(self.sides, f"{self.sides}-sided")
        return (f"Planetary barrel ({shape}), D = {self.drum_diameter * 1e3:g} mm on a turret of a = "
                f"{self.turret_radius * 1e3:g} mm at {self.turret_rpm:g} rpm ({self.g_level:.3g} g), ratio "
                f"{self.ratio:g}, {self._load()}")


@dataclass(frozen=True, kw_only=True)
class VibratoryTub(Machine):
    """Vibratory tub, seen in cross-section: a round chamber shaken, circularly by default (an
    eccentric weight on a shaft along the tub, "shaking the tub in a circular motion", Kramer
    Industries; Wikipedia, *Vibratory finishing*, after DeGarmo), or vertically. Give
    ``amplitude`` [m] or ``gamma`` (peak acceleration A omega^2 / g), and ``frequency`` [Hz].
    A real tub is open at the top; this cross-section is closed (the load never reaches the top
    at the fills used). No maker's range for the amplitude was found; Gamma above 1 is what makes
    the load leave the floor."""

    type: ClassVar[str] = "vibratory"
    REFERENCE: ClassVar[str] = "Kramer Industries (circular tub motion); Wikipedia, Vibratory finishing"
    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {
        "gamma_level": (1.0, math.inf, "below 1 g the load does not leave the floor")}
    frequency: float = 25.0  # Hz
    amplitude: float | None = None  # m
    gamma: float | None = None  # peak acceleration in g
    direction: str = "circular"  # or "vertical"

    def __post_init__(self) -> None:
        super().__post_init__()
        where = "machine 'vibratory'"
        if (self.amplitude is None) == (self.gamma is None):
            raise SceneError(f"{where}: give exactly one of amplitude (m) or gamma (peak acceleration in g)")
        if not self.frequency > 0:
            raise SceneError(f"{where}: frequency {self.frequency} Hz must be > 0")
        if self.direction not in ("circular", "vertical"):
            raise SceneError(f"{where}: direction '{self.direction}' is unknown (allowed: circular, vertical)")
        for name in ("amplitude", "gamma"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise SceneError(f"{where}: {name} {v} must be > 0")

    @property
    def gamma_level(self) -> float:
        """Gamma = A omega^2 / g."""
        if self.gamma is not None:
            return self.gamma
        return units.gamma_from_amplitude(self.amplitude, self.frequency, STANDARD_GRAVITY)

    def derived(self, key: str) -> float | None:
        return self.gamma_level if key == "gamma_level" else super().derived(key)

    def _motion(self, scene: Scene) -> Motion:
        f, g = self.frequency, STANDARD_GRAVITY
        dirs = [((0.0, 1.0), 0.0)] + ([((1.0, 0.0), 0.5 * math.pi)] if self.direction == "circular" else [])
        if self.gamma is not None:
            vib = tuple(Vibration.from_gamma(self.gamma, f, d, g, phase) for d, phase in dirs)
        else:
            vib = tuple(Vibration((self.amplitude * d[0], self.amplitude * d[1]), f, phase) for d, phase in dirs)
        return Motion(vibrations=vib)

    def describe(self) -> str:
        a = self.amplitude if self.amplitude is not None else units.amplitude_from_gamma(self.gamma, self.frequency,
                                                                                          STANDARD_GRAVITY)
        return (f"Vibratory tub ({self.direction}), D = {self.drum_diameter * 1e3:g} mm, {a * 1e3:.3g} mm at "
                f"{self.frequency:g} Hz (Gamma {self.gamma_level:.3g}), {self._load()}")


#: type -> preset class.
MACHINES: dict[str, type[Machine]] = {
    cls.type: cls for cls in (RoundBarrel, HexagonalBarrel, OctagonalBarrel, RockingBarrel, PlanetaryBarrel,
                              VibratoryTub)
}


def machine_from_dict(table: Any) -> Machine:
    """The preset a ``[machine]`` table describes; unknown types and keys are refused."""
    if not isinstance(table, dict):
        raise SceneError(f"machine: expected a table, got {table!r}")
    kind = table.get("type")
    if kind not in MACHINES:
        raise SceneError(f"machine: type {kind!r} is unknown (allowed: {', '.join(MACHINES)})")
    cls = MACHINES[kind]
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(table) - set(allowed) - {"type"})
    if unknown:
        raise SceneError(f"machine '{kind}': unknown key(s) {', '.join(unknown)} (allowed: type, {', '.join(allowed)})")
    try:
        return cls(**{k: v for k, v in table.items() if k != "type"})
    except TypeError as exc:
        raise SceneError(f"machine '{kind}': {exc}") from None
