"""What the balls move in and what acts on them from a distance: the fluid, charges and electric
fields, susceptibilities and magnetic fields. Frozen, validated scene data (SI units), read from
and written to a scene file's ``[fluid]``, ``[drag]``, ``[electrostatic]`` and ``[magnetic]``
tables by :mod:`drumsim.scene_io`; the physics that uses them is in :mod:`drumsim.effects`
(``drag``, ``electrostatic``, ``magnetic``). Like the rest of the scene, nothing here knows of
backends.

A table without its effect in ``Scene.effects`` is inert (so that an effect can be switched off
with ``dataclasses.replace(scene, effects=...)`` and on again); an effect without its table is
refused.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from dataclasses import field as _field
from typing import Any

import numpy as np

from .effects.drag import DRAG_LAWS
from .effects.electrostatic import AIR_BREAKDOWN_FIELD, CONTACT_GAP
from .effects.magnetic import MAX_SPHERE_SUSCEPTIBILITY
from .errors import SceneError, check_field_types
from .units import Stated, check_stated

MOVES_WITH = ("lab", "chamber")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SceneError(f"{where} {value!r} must be a finite number")
    return float(value)


def _flag(value: Any, where: str) -> None:
    if not isinstance(value, bool):
        raise SceneError(f"{where} {value!r} must be true or false")


def _pair(value: Any, where: str) -> tuple[float, float]:
    try:
        x, y = value
    except (TypeError, ValueError):
        raise SceneError(f"{where} {value!r} must be a pair [x, y]") from None
    return _number(x, where), _number(y, where)


def _table(value: Any, where: str, unit: str) -> tuple[tuple[str, float], ...]:
    """A name -> number table (a dict, or (name, value) pairs) as sorted pairs."""
    items = value.items() if isinstance(value, dict) else value
    try:
        out = tuple((str(k), v) for k, v in items)
    except (TypeError, ValueError):
        raise SceneError(f"{where} {value!r} must be a table of name = value ({unit})") from None
    names = [k for k, _ in out]
    if len(set(names)) != len(names):
        raise SceneError(f"{where}: names must be unique (got {names})")
    return tuple(sorted((k, _number(v, f"{where}.{k}")) for k, v in out))


# ---------------------------------------------------------------------------------------------
# The fluid (effect 'drag'; its permittivity also serves 'electrostatic')


@dataclass(frozen=True)
class Fluid:
    """The fluid filling the chamber: density [kg/m^3], dynamic viscosity [Pa s], relative
    permittivity, and whether it is at rest in the lab or turns rigidly with the chamber."""

    name: str
    density: float  # kg/m^3, >= 0
    viscosity: float  # Pa s, >= 0
    relative_permittivity: float = 1.0  # >= 1
    moves_with: str = "lab"  # "lab" | "chamber"
    source: str = ""

    def __post_init__(self) -> None:
        where = f"fluid '{self.name}'"
        check_field_types(self, where)
        if not self.density >= 0:
            raise SceneError(f"{where}: density {self.density} kg/m^3 must be >= 0")
        if not self.viscosity >= 0:
            raise SceneError(f"{where}: viscosity {self.viscosity} Pa s must be >= 0")
        if not self.relative_permittivity >= 1:
            raise SceneError(f"{where}: relative_permittivity {self.relative_permittivity} must be >= 1")
        if self.moves_with not in MOVES_WITH:
            raise SceneError(f"{where}: moves_with '{self.moves_with}' is unknown (allowed: {', '.join(MOVES_WITH)})")

    def values(self) -> tuple[float, float, float]:
        """(density, viscosity, relative permittivity): what a preset fixes."""
        return self.density, self.viscosity, self.relative_permittivity


#: name -> preset fluid (at rest in the lab; give ``moves_with`` to change that)
FLUIDS: dict[str, Fluid] = {
    f.name: f
    for f in (
        Fluid("air", density=1.204, viscosity=1.813e-5, relative_permittivity=1.00059,
              source="dry air at 20 C, 1 atm: CRC Handbook of Chemistry and Physics, 97th ed. (2016), "
                     "6-10 (viscosity), 6-18 (density); permittivity 6-187"),
        Fluid("water", density=998.2, viscosity=1.002e-3, relative_permittivity=80.1,
              source="water at 20 C: IAPWS-95 density, IAPWS 2008 viscosity; permittivity Fernandez et al., "
                     "J. Phys. Chem. Ref. Data 26, 1125 (1997)"),
        Fluid("compound", density=1005.0, viscosity=1.1e-3, relative_permittivity=80.1,
              source="a water-based finishing compound at working dilution (a few per cent of surfactants, "
                     "rust inhibitors and cleaners in water: Tipton, 'Introduction to mass finishing "
                     "compounds'; Roesler, 'water compound mix'): ESTIMATED within ~10 % of water's density and "
                     "viscosity, which dilute aqueous surfactant solutions keep; give measured values as a "
                     "custom fluid"),
    )
}


def fluid_preset(name: str) -> Fluid:
    """The preset fluid called ``name``; a clear error lists the others."""
    try:
        return FLUIDS[name]
    except KeyError:
        raise SceneError(f"fluid: preset '{name}' is unknown (presets: {', '.join(FLUIDS)}); "
                         "or give name, density (kg/m^3) and viscosity (Pa s)") from None


@dataclass(frozen=True)
class Drag:
    """How the fluid's resistance is modelled (:mod:`drumsim.effects.drag`)."""

    law: str = "schiller_naumann"  # "schiller_naumann" | "stokes" | "newton"
    added_mass: bool = False
    rotational: bool = False  # rotational drag on the balls' spin
    lubrication: bool = False  # contact restitution lubricated by the fluid (Stokes number)

    def __post_init__(self) -> None:
        check_field_types(self, "drag")
        if self.law not in DRAG_LAWS:
            raise SceneError(f"drag: law '{self.law}' is unknown (allowed: {', '.join(DRAG_LAWS)})")
        for name in ("added_mass", "rotational", "lubrication"):
            _flag(getattr(self, name), f"drag: {name}")


# ---------------------------------------------------------------------------------------------
# Charges and electric fields (effect 'electrostatic')


@dataclass(frozen=True)
class Charging:
    """Contact charging by the condenser model (:mod:`drumsim.effects.electrostatic`).

    ``contact_potential``: material name -> contact potential [V] (work function / e); every
    material that balls touch needs one."""

    contact_potential: tuple[tuple[str, float], ...]
    gap: float = CONTACT_GAP  # m
    efficiency: float = 1.0  # in (0, 1]
    saturation_field: float = AIR_BREAKDOWN_FIELD  # V/m

    def __post_init__(self) -> None:
        where = "electrostatic.charging"
        object.__setattr__(self, "contact_potential", _table(self.contact_potential, f"{where}: contact_potential", "V"))
        check_field_types(self, where)
        if not self.gap > 0:
            raise SceneError(f"{where}: gap {self.gap} m must be > 0")
        if not 0 < self.efficiency <= 1:
            raise SceneError(f"{where}: efficiency {self.efficiency} must be in (0, 1]")
        if not self.saturation_field > 0:
            raise SceneError(f"{where}: saturation_field {self.saturation_field} V/m must be > 0")


#: the surface groups a surface charge can be given for, besides obstacles by name
SURFACE_GROUPS = ("chamber", "lifters", "walls")


@dataclass(frozen=True)
class Electrostatics:
    """Charges and electric fields.

    ``charges``: species name -> charge of each of its balls [C] (a hand-placed ball may give its
    own, ``Ball.charge``). ``field``: uniform external field [V/m], lab frame. ``cutoff`` [m]: None
    sums every pair exactly, a distance only the pairs closer than it (see the error this leaves,
    :mod:`drumsim.effects.electrostatic`). ``surface_charges``: surface charge density [C/m^2] of
    an obstacle (by name), of the ``lifters``, of the explicit flat ``walls``, or of a polygonal
    ``chamber``'s sides."""

    charges: tuple[tuple[str, float], ...] = ()
    field: tuple[float, float] = (0.0, 0.0)  # V/m
    cutoff: float | None = None  # m
    surface_charges: tuple[tuple[str, float], ...] = ()  # C/m^2
    charging: Charging | None = None

    def __post_init__(self) -> None:
        where = "electrostatic"
        object.__setattr__(self, "charges", _table(self.charges, f"{where}: charges", "C"))
        object.__setattr__(self, "surface_charges", _table(self.surface_charges, f"{where}: surface_charges", "C/m^2"))
        object.__setattr__(self, "field", _pair(self.field, f"{where}: field"))
        check_field_types(self, where)
        if self.cutoff is not None and not self.cutoff > 0:
            raise SceneError(f"{where}: cutoff {self.cutoff} m must be > 0 (or absent: every pair, exactly)")

    def charge_of(self, species: str) -> float:
        return dict(self.charges).get(species, 0.0)


# ---------------------------------------------------------------------------------------------
# Susceptibilities and magnetic fields (effect 'magnetic')


@dataclass(frozen=True)
class LineMagnet:
    """A bar magnet along the drum's axis, magnetised across it: position [m] and moment per metre
    of length [A m] in the field's frame (see :mod:`drumsim.effects.magnetic`)."""

    position: tuple[float, float]
    moment: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _pair(self.position, "magnetic.magnets: position"))
        object.__setattr__(self, "moment", _pair(self.moment, "magnetic.magnets: moment"))


FIELD_FRAMES = ("lab", "chamber")


@dataclass(frozen=True)
class Magnetics:
    """Magnetisable balls and the external field.

    ``susceptibility``: species name -> the balls' apparent susceptibility chi (a sphere's,
    at most 3: :func:`drumsim.effects.magnetic.sphere_susceptibility`). The field, in its frame
    (``frame`` "lab", or "chamber": turning with it) turning on top at ``omega`` [rad/s] from
    ``phase`` [rad]: ``field`` B_0 [T] + ``gradient`` G_0 [T/m] (rows dB_x/d(x, y), dB_y/d(x, y);
    symmetric and traceless, as a field in free space must be) times the position + the
    ``magnets``. ``dipoles``: induced dipole-dipole forces between balls closer than ``cutoff``
    [m] (None: four diameters of the largest ball)."""

    susceptibility: tuple[tuple[str, float], ...]
    field: tuple[float, float] = (0.0, 0.0)  # T
    gradient: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))  # T/m
    magnets: tuple[LineMagnet, ...] = ()
    frame: str = "lab"
    omega: float = 0.0  # rad/s
    phase: float = 0.0  # rad
    dipoles: bool = False
    cutoff: float | None = None  # m
    #: as given: omega as "rpm"
    stated: Stated = _field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        where = "magnetic"
        object.__setattr__(self, "susceptibility", _table(self.susceptibility, f"{where}: susceptibility", "-"))
        object.__setattr__(self, "field", _pair(self.field, f"{where}: field"))
        try:
            rows = tuple(_pair(row, f"{where}: gradient") for row in self.gradient)
        except TypeError:
            rows = ()
        if len(rows) != 2:
            raise SceneError(f"{where}: gradient {self.gradient!r} must be [[dBx/dx, dBx/dy], [dBy/dx, dBy/dy]] (T/m)")
        object.__setattr__(self, "gradient", rows)
        object.__setattr__(self, "magnets", tuple(self.magnets))
        object.__setattr__(self, "stated", check_stated(self.stated, where, {"omega": ("rpm",)}))
        check_field_types(self, where)
        _flag(self.dipoles, f"{where}: dipoles")
        for name, chi in self.susceptibility:
            if not -1.5 <= chi <= MAX_SPHERE_SUSCEPTIBILITY:
                raise SceneError(
                    f"{where}: susceptibility of '{name}' {chi} must be in [-1.5, {MAX_SPHERE_SUSCEPTIBILITY:g}] "
                    "(a sphere's apparent susceptibility 3 chi_m / (chi_m + 3); for a material's chi_m use "
                    "drumsim.effects.magnetic.sphere_susceptibility; steel balls: about 3)")
        (gxx, gxy), (gyx, gyy) = rows
        scale = max(abs(gxx), abs(gxy), abs(gyx), abs(gyy), 1e-300)
        if abs(gxy - gyx) > 1e-9 * scale or abs(gxx + gyy) > 1e-9 * scale:
            raise SceneError(f"{where}: gradient {[list(r) for r in rows]} T/m must be symmetric (curl B = 0) "
                             "and traceless (div B = 0): [[a, b], [b, -a]]")
        if self.frame not in FIELD_FRAMES:
            raise SceneError(f"{where}: frame '{self.frame}' is unknown (allowed: {', '.join(FIELD_FRAMES)})")
        if self.cutoff is not None and not self.cutoff > 0:
            raise SceneError(f"{where}: cutoff {self.cutoff} m must be > 0 (or absent: four largest diameters)")

    def susceptibility_of(self, species: str) -> float:
        return dict(self.susceptibility).get(species, 0.0)


# ---------------------------------------------------------------------------------------------
# Checks against the rest of the scene


def check_scene(scene) -> None:
    """Refuse an effect without its data, and data naming species, materials or surfaces the scene
    does not have (called by :class:`drumsim.scene.Scene`)."""
    effects = set(scene.effects)
    species = [s.name for s in scene.species]
    if "drag" in effects and scene.fluid is None:
        raise SceneError(f"effects: 'drag' needs a fluid (a [fluid] table: preset = one of {', '.join(FLUIDS)}, "
                         "or name, density and viscosity)")
    if scene.drag.lubrication and scene.fluid is not None and scene.fluid.viscosity == 0 and "drag" in effects:
        raise SceneError(f"drag: lubrication needs a viscous fluid (fluid '{scene.fluid.name}' has viscosity 0)")
    acting = sorted(effects & {"drag", "electrostatic", "magnetic"})
    free = [p.name for p in scene.parts if p.mode == "free"]
    if acting and free:
        raise SceneError(f"effects: {', '.join(acting)} act on the balls only, not on rigid parts; the free "
                         f"part(s) {', '.join(free)} would move as if they were absent (make them fixed, or "
                         "leave these effects out)")
    el = scene.electrostatic
    if "electrostatic" in effects and el is None:
        raise SceneError("effects: 'electrostatic' needs an [electrostatic] table (charges per species, "
                         "a field, charged surfaces or contact charging)")
    if el is not None:
        _known("electrostatic: charges", [k for k, _ in el.charges], species, "species")
        obstacles = [o.name for o in scene.chamber.obstacles]
        _known("electrostatic: surface_charges", [k for k, _ in el.surface_charges], list(SURFACE_GROUPS) + obstacles,
               "surfaces")
        if dict(el.surface_charges).get("chamber", 0.0) and scene.chamber.shape != "polygon":
            raise SceneError(f"electrostatic: surface_charges.chamber: a {scene.chamber.shape} chamber takes none "
                             "(a uniformly charged round wall has no field inside, by Gauss's law; only a "
                             "polygon's sides have one)")
        if el.charging is not None:
            given = [k for k, _ in el.charging.contact_potential]
            needed = {s.material for s in scene.species} | scene.chamber.surface_materials()
            _known("electrostatic.charging: contact_potential", given, [m.name for m in scene.materials], "materials")
            missing = sorted(needed - set(given))
            if missing:
                raise SceneError(f"electrostatic.charging: contact_potential has no value for material(s) "
                                 f"{', '.join(missing)} (V; every material balls touch needs one)")
    mag = scene.magnetic
    if "magnetic" in effects and mag is None:
        raise SceneError("effects: 'magnetic' needs a [magnetic] table (susceptibility per species and a field)")
    if mag is not None:
        _known("magnetic: susceptibility", [k for k, _ in mag.susceptibility], species, "species")
        if scene.chamber.shape != "open" and (mag.frame == "chamber" or not scene.motion.translates):
            reach = scene.chamber.radius
            for k, m in enumerate(mag.magnets):
                d = math.hypot(*m.position)
                if d <= reach:
                    raise SceneError(f"magnetic.magnets[{k}]: position {list(m.position)} m is {d:.4g} m from the "
                                     f"field's origin, inside the chamber (radius {reach:.4g} m), where its field "
                                     "is singular; magnets go outside the chamber")


def _known(where: str, names: list[str], allowed: list[str], what: str) -> None:
    unknown = [n for n in names if n not in allowed]
    if unknown:
        raise SceneError(f"{where}: {', '.join(repr(n) for n in unknown)} unknown (the scene's {what}: "
                         f"{', '.join(allowed) or 'none'})")


# ---------------------------------------------------------------------------------------------
# Per-ball values, and what the fields can do to the time step


def ball_charges(scene, species) -> np.ndarray:
    """(N,) charges [C] of balls of ``species`` (N,) indices: a hand-placed ball's own charge, else
    its species' (0 without an [electrostatic] table)."""
    el = scene.electrostatic
    if el is None:
        return np.zeros(len(species))
    by_species = np.array([el.charge_of(s.name) for s in scene.species])
    q = by_species[np.asarray(species, np.int64)] if len(species) else np.zeros(0)
    for k, ball in enumerate(scene.initial.balls):
        if ball.charge is not None:
            q[k] = ball.charge
    return q


def ball_susceptibilities(scene, species) -> np.ndarray:
    """(N,) apparent susceptibilities of balls of ``species`` (N,) indices (0 without [magnetic])."""
    mag = scene.magnetic
    if mag is None:
        return np.zeros(len(species))
    return np.array([mag.susceptibility_of(s.name) for s in scene.species])[np.asarray(species, np.int64)]


def dipole_cutoff(scene) -> float:
    """The magnetic dipole cut-off [m]: as given, else four diameters of the largest ball."""
    mag = scene.magnetic
    return mag.cutoff if mag is not None and mag.cutoff is not None else 8.0 * scene.max_radius


def coulomb_constant(scene) -> float:
    """k = 1 / (4 pi eps_0 eps_r) [N m^2/C^2] in the scene's fluid (a vacuum without one)."""
    from .effects.electrostatic import coulomb_constant as k

    return k(scene.fluid.relative_permittivity if scene.fluid is not None else 1.0)


def expected_speed(scene, radii, masses, species, positions) -> float:
    """A speed [m/s] the scene's electrostatic and magnetic forces can give a ball, for choosing
    time steps (0 without them): :func:`drumsim.effects.electrostatic.expected_speed`, and the
    energy of an induced moment in the strongest field inside the chamber, (1/2) kappa B^2, plus
    the speed of a turning field at the chamber's reach."""
    from .effects import electrostatic, magnetic

    v = 0.0
    reach = scene.chamber.radius if scene.chamber.shape != "open" else float(np.ptp(positions) + 2 * np.max(radii))
    if "electrostatic" in scene.effects and scene.electrostatic is not None:
        v += electrostatic.expected_speed(positions, radii, masses, ball_charges(scene, species),
                                          coulomb_constant(scene), scene.electrostatic.field, 2.0 * reach)
    mag = scene.magnetic
    if "magnetic" in scene.effects and mag is not None:
        chi = ball_susceptibilities(scene, species)
        if np.any(chi != 0.0):
            # |B|^2 over points filling the chamber, in the field's frame (a disc of the reach)
            rho = reach * np.sqrt(np.linspace(0.0, 1.0, 24))[:, None]
            ang = np.linspace(0.0, 2.0 * math.pi, 96, endpoint=False)[None, :]
            px, py = (rho * np.cos(ang)).ravel(), (rho * np.sin(ang)).ravel()
            bx = mag.field[0] + mag.gradient[0][0] * px + mag.gradient[0][1] * py
            by = mag.field[1] + mag.gradient[1][0] * px + mag.gradient[1][1] * py
            for m in mag.magnets:
                fx, fy = magnetic.line_magnet_field(px - m.position[0], py - m.position[1], *m.moment)[:2]
                bx, by = bx + fx, by + fy
            b2 = float(np.max(bx * bx + by * by))
            kappa = np.array([magnetic.moment_coefficient(r, c) for r, c in zip(radii, chi)])
            v += float(np.sqrt(np.max(np.abs(kappa) * b2 / np.asarray(masses, float))))
            v += abs(mag.omega) * reach
    return v
