"""Materials of balls and chamber surfaces, with named presets that cite where their values come from.

A contact between two materials needs *pair* values (restitution, friction, rolling friction);
:func:`pair_properties` gives the combination rule, which a scene can override per pair.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .errors import SceneError, check_field_types
from .ranges import check_range


#: the value of ``Material.youngs_modulus`` for a surface that does not deform
RIGID = "rigid"


@dataclass(frozen=True)
class Material:
    """Bulk and surface properties of one material, SI units.

    ``restitution``, ``friction`` and ``rolling_friction`` are this material's values against
    itself; against another material the pair rule of :func:`pair_properties` applies.
    ``rolling_friction`` is dimensionless (lever arm over effective radius).

    ``youngs_modulus`` may be ``"rigid"`` (or ``inf``) for a surface that does not deform: its
    compliance is 0 in Hertz's 1/E* and Mindlin's 1/G*, so a ball against it sees E* from the ball
    alone. It is kept as written, so that a scene saves back as it was given. Balls cannot be rigid
    on the hertz backend (two rigid balls would have no contact stiffness).
    """

    name: str
    density: float  # kg/m^3
    youngs_modulus: float | str  # Pa, or "rigid"
    poisson_ratio: float  # in [0, 0.5)
    restitution: float  # in (0, 1]
    friction: float  # Coulomb sliding coefficient, >= 0
    rolling_friction: float = 0.0  # >= 0
    source: str = ""

    def __post_init__(self) -> None:
        where = f"material '{self.name}'"
        check_field_types(self, where, skip=("youngs_modulus",))
        _check(self.density > 0, f"{where}: density {self.density} kg/m^3 must be > 0")
        e = self.youngs_modulus
        rigid = e == RIGID if isinstance(e, str) else False
        number = isinstance(e, numbers.Real) and not isinstance(e, bool)
        _check(rigid or (number and e > 0),  # inf is allowed (rigid), NaN fails the comparison
               f"{where}: youngs_modulus {e!r} must be a number > 0 Pa, or '{RIGID}' (or inf) for a rigid surface")
        _check(0.0 <= self.poisson_ratio < 0.5,
               f"{where}: poisson_ratio {self.poisson_ratio} must be in [0, 0.5)")
        _check(0.0 < self.restitution <= 1.0,
               f"{where}: restitution {self.restitution} must be in (0, 1]")
        _check(self.friction >= 0.0, f"{where}: friction {self.friction} must be >= 0")
        _check(self.rolling_friction >= 0.0,
               f"{where}: rolling_friction {self.rolling_friction} must be >= 0")
        check_range(self.density, "density", where)
        if number and e != math.inf:
            check_range(e, "youngs_modulus", where)
        for name in ("restitution", "friction", "rolling_friction"):
            check_range(getattr(self, name), name, where)

    @property
    def is_rigid(self) -> bool:
        """True for a material given as ``youngs_modulus = "rigid"`` or ``inf``."""
        return self.modulus == math.inf

    @property
    def modulus(self) -> float:
        """Young's modulus E [Pa] as a number: inf for a rigid material."""
        return math.inf if isinstance(self.youngs_modulus, str) else float(self.youngs_modulus)

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa] (inf for a rigid material)."""
        return self.modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class PairOverride:
    """Measured pair values for two named materials, replacing the combination rule."""

    materials: tuple[str, str]
    restitution: float | None = None
    friction: float | None = None
    rolling_friction: float | None = None

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "materials", tuple(self.materials))
        except TypeError:
            raise SceneError(f"pairs: materials {self.materials!r} must name two materials") from None
        if len(self.materials) != 2 or not all(isinstance(m, str) for m in self.materials):
            raise SceneError(f"pairs: materials {list(self.materials)} must name two materials")
        where = f"pair {self.materials[0]}-{self.materials[1]}"
        check_field_types(self, where)
        if self.restitution is not None:
            _check(0.0 < self.restitution <= 1.0,
                   f"{where}: restitution {self.restitution} must be in (0, 1]")
        if self.friction is not None:
            _check(self.friction >= 0.0, f"{where}: friction {self.friction} must be >= 0")
        if self.rolling_friction is not None:
            _check(self.rolling_friction >= 0.0,
                   f"{where}: rolling_friction {self.rolling_friction} must be >= 0")
        for name in ("restitution", "friction", "rolling_friction"):
            check_range(getattr(self, name), name, where)


@dataclass(frozen=True)
class PairProperties:
    """What a contact between two materials needs, resolved once per pair."""

    restitution: float
    friction: float
    rolling_friction: float
    effective_modulus: float  # E* [Pa], eq. (12) with the erratum (sum)
    effective_shear_modulus: float  # G* [Pa], Mindlin


def pair_properties(a: Material, b: Material, overrides: tuple[PairOverride, ...] = ()) -> PairProperties:
    """Pair values for a contact of material ``a`` with ``b``.

    Rule when no override names the pair: restitution, friction and rolling friction are the
    arithmetic means of the two materials' values (the materials' own values are what is usually
    measured; a measured pair value should be given as a :class:`PairOverride`). Elastic constants
    combine as Hertz and Mindlin say, see :mod:`drumsim.effects.contact`.
    """
    from .effects.contact import effective_modulus
    from .effects.friction import effective_shear_modulus

    e = 0.5 * (a.restitution + b.restitution)
    mu = 0.5 * (a.friction + b.friction)
    mu_r = 0.5 * (a.rolling_friction + b.rolling_friction)
    for o in overrides:
        if set(o.materials) == {a.name, b.name} or (o.materials[0] == o.materials[1] == a.name == b.name):
            e = o.restitution if o.restitution is not None else e
            mu = o.friction if o.friction is not None else mu
            mu_r = o.rolling_friction if o.rolling_friction is not None else mu_r
    return PairProperties(
        restitution=e,
        friction=mu,
        rolling_friction=mu_r,
        effective_modulus=effective_modulus(a.modulus, a.poisson_ratio, b.modulus, b.poisson_ratio),
        effective_shear_modulus=effective_shear_modulus(a.shear_modulus, a.poisson_ratio,
                                                        b.shear_modulus, b.poisson_ratio),
    )


def _check(ok: bool, message: str) -> None:
    if not ok or (isinstance(ok, float) and math.isnan(ok)):
        raise SceneError(message)


#: Named presets. Values are typical; each cites its source. Finishing media vary by maker:
#: give measured values in the scene file when you have them.
PRESETS: dict[str, Material] = {
    m.name: m
    for m in (
        Material(
            "steel", density=7800.0, youngs_modulus=210e9, poisson_ratio=0.29,
            restitution=0.9, friction=0.2, rolling_friction=0.002,
            source="AISI 52100 bearing-steel balls: E, nu, rho from ASM Handbook vol. 1; "
                   "e ~ 0.9 at ~1 m/s (Goldsmith, Impact, 1960); mu 0.2 for wet (compound) steel on steel",
        ),
        Material(
            "glass", density=2500.0, youngs_modulus=63e9, poisson_ratio=0.23,
            restitution=0.97, friction=0.092, rolling_friction=0.001,
            source="soda-lime glass beads: Foerster, Louge, Chang & Allia, Phys. Fluids 6, 1108 (1994): "
                   "e = 0.97, mu = 0.092; E and nu from the same paper's material table",
        ),
        Material(
            "ceramic_media", density=2600.0, youngs_modulus=70e9, poisson_ratio=0.22,
            restitution=0.6, friction=0.5, rolling_friction=0.01,
            source="vitrified-bonded (porcelain) abrasive media: E, nu, rho of porcelain "
                   "(Callister, Materials Science and Engineering, table B.2); e, mu typical of wet tumbling",
        ),
        Material(
            "plastic_media", density=1800.0, youngs_modulus=3.5e9, poisson_ratio=0.35,
            restitution=0.55, friction=0.45, rolling_friction=0.01,
            source="polyester-resin-bonded abrasive media: E, nu of cured unsaturated polyester "
                   "(Callister table B.2, 2-4.4 GPa); rho of filled resin media ~1.7-1.9 g/cm^3",
        ),
        Material(
            "rubber_liner", density=1150.0, youngs_modulus=10e6, poisson_ratio=0.45,
            restitution=0.5, friction=0.8, rolling_friction=0.02,
            source="natural-rubber / polyurethane drum liner, 60-70 Shore A: E ~ 5-15 MPa "
                   "(Gent, Engineering with Rubber, 3rd ed., ch. 3); nu kept below 0.5 for Hertz",
        ),
    )
}


def preset(name: str) -> Material:
    """The preset material called ``name``; a clear error lists the others."""
    try:
        return PRESETS[name]
    except KeyError:
        raise SceneError(f"material '{name}' is not a preset (presets: {', '.join(sorted(PRESETS))}); "
                         "give a [materials.NAME] table instead") from None


def soften(scene, factor: float, materials: tuple[str, ...] | None = None):
    """``scene`` with every finite Young's modulus divided by ``factor`` (>= 1), a new scene.

    The standard DEM trick for bulk flows (Lommen, Schott & Lodewijks, Particuology 12, 107
    (2014); Malone & Xu, Powder Technol. 184, 189 (2008)): a Hertz contact lasts
    t_c ~ (m*^2 / (R* E*^2 v))^(1/5), so a softer one lasts factor^(2/5) longer and the step it
    allows grows alike, the Rayleigh bound as factor^(1/2), while the restitution, friction and
    every dimensionless contact ratio (k_t / k_n, since G follows E through nu) are kept. What it
    costs is overlap: the largest overlap of an impact, (5 m* v^2 / (4 N0))^(2/5), grows as
    factor^(2/5) too, which :func:`drumsim.accuracy.softening_overlap` checks against a scene's
    impact speeds. Rigid surfaces stay rigid. ``materials`` (names) limits the change to those;
    the scene is renamed ``'<name> (E / factor)'``.
    """
    import dataclasses

    if isinstance(factor, bool) or not isinstance(factor, numbers.Real) or not (math.isfinite(factor) and factor >= 1):
        raise SceneError(f"soften: factor {factor!r} must be a finite number >= 1 (Young's modulus is divided by it)")
    names = {m.name for m in scene.materials}
    unknown = sorted(set(materials or ()) - names)
    if unknown:
        raise SceneError(f"soften: materials {', '.join(unknown)} are not in the scene ({', '.join(sorted(names))})")
    chosen = names if materials is None else set(materials)
    mats = tuple(dataclasses.replace(m, youngs_modulus=float(m.youngs_modulus) / factor)
                 if m.name in chosen and not m.is_rigid else m for m in scene.materials)
    return dataclasses.replace(scene, materials=mats, name=scene.name if factor == 1 else f"{scene.name} (E / {factor:g})")
