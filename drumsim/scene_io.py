"""Scene files: TOML in, TOML out, in the units the user wrote.

Reading checks every key (a typo is an error naming the table and the allowed keys) and accepts
each speed, size and amount in the process engineer's terms as well as in SI:

* ``[chamber]``: ``radius`` or ``diameter`` [m]; ``length`` [m] (for a fill given as a mass);
* ``[motion.rotation]``: ``omega`` [rad/s], ``rpm``, ``froude``, ``critical_percent`` (of
  sqrt(g / (R - r))) or ``critical_fraction`` (of sqrt(g / R)), see :mod:`drumsim.units`;
* ``[motion.revolution]`` (a planetary barrel's turret): ``radius`` [m], ``omega`` or ``rpm``,
  ``ratio``, ``phase``, ``ramp_time``;
* ``[[motion.vibration]]``: ``amplitude`` [m, m], or ``gamma`` (peak acceleration in g) with a
  ``direction``;
* ``[[species]]``: ``radius`` or ``diameter`` (a number or a distribution) [m]; ``material`` or
  ``media`` (the catalogue of :mod:`drumsim.media`); ``count``, ``fill``, ``fill_percent`` or
  ``mass`` [kg, in a chamber of ``length``];
* ``[machine]``: a machine preset in its own terms (:mod:`drumsim.machines`), instead of
  ``[chamber]``, ``[motion]`` and ``[[species]]``;
* ``[fluid]`` (``preset`` = air | water | compound, or ``name``, ``density`` [kg/m^3],
  ``viscosity`` [Pa s], ``relative_permittivity``; ``moves_with``), ``[drag]``,
  ``[electrostatic]`` (``charges`` [C] per species, ``field`` [V/m], ``cutoff`` [m],
  ``surface_charges`` [C/m^2], ``[electrostatic.charging]``) and ``[magnetic]``
  (``susceptibility`` per species, ``field`` [T], ``gradient`` [T/m], ``[[magnetic.magnets]]``,
  ``frame``, ``omega`` [rad/s] or ``rpm``, ``dipoles``, ``cutoff`` [m]): :mod:`drumsim.fields`.

Writing gives each value as it was stated (``rpm = 30`` stays ``rpm = 30``, a preset fluid stays
``preset = "water"``) as long as that still gives the scene's SI value exactly; if the scene was changed since (a new radius under a Froude
number), the same key with the value recomputed, else the SI value. A scene built by a machine
preset is written as its ``[machine]`` table while that table still builds exactly this scene.
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from . import media as media_catalogue
from . import units
from .errors import SceneError
from .fields import FLUIDS, Charging, Drag, Electrostatics, Fluid, LineMagnet, Magnetics, fluid_preset
from .materials import Material, PairOverride
from .motion import (ROTATION_SPEED_KEYS, STANDARD_GRAVITY, Motion, Oscillation, Revolution, Rotation, Vibration,
                     _amplitude_from_gamma)
from .scene import (Ball, Chamber, FlatWall, InitialState, Lifter, Obstacle, Part, RadiusDistribution, Scene,
                    Species, _finite, _vec2, vars_)

SCENES_DIR = Path(__file__).parent / "scenes"


def _err(message: str) -> SceneError:
    return SceneError(message)


# ---------------------------------------------------------------------------------------------
# Files


def load_scene(name_or_path: str | Path) -> Scene:
    """A bundled scene by name (see :func:`bundled_scenes`) or a scene file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SCENES_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise SceneError(f"scene '{name_or_path}' is neither a file nor a bundled scene "
                             f"(bundled: {', '.join(bundled_scenes())})")
    if path.is_dir():
        raise SceneError(f"scene {path} is a folder; give a .toml file or a bundled scene's name")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"scene file {path} does not exist") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"scene file {path} is not UTF-8 text (TOML is): byte {exc.start} is "
                         f"{exc.object[exc.start:exc.start + 1]!r}") from None
    except OSError as exc:
        raise SceneError(f"scene file {path} cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene file {path} is not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"scene file {path} nests arrays or tables too deeply to be a scene") from None
    try:
        return scene_from_dict(data)
    except SceneError as exc:
        raise SceneError(f"{path.name}: {exc}") from None
    except RecursionError:
        raise SceneError(f"{path.name}: a value nests arrays or tables too deeply to be a scene") from None


def bundled_scenes() -> list[str]:
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml"))


def scene_to_toml(scene: Scene, path: str | Path | None = None) -> str:
    """The scene as TOML text (written to ``path`` if given)."""
    import tomli_w

    text = tomli_w.dumps(scene_to_dict(scene))
    if path is not None:
        Path(path).write_text(text)
    return text


# ---------------------------------------------------------------------------------------------
# Unit conversions with the scene's context. Each maps a stated value to the SI one and back,
# through the same functions the dataclasses' constructors use, so that a stated value gives
# exactly the stored SI value.


def _speed_converters(radius: float, g: float, ball_radius: float) -> dict[str, tuple]:
    """key -> (to omega, from omega) for a rotation speed in a chamber of ``radius`` [m]."""
    def positive(f):
        return lambda w: f(w) if w >= 0 else None

    return {
        "rpm": (lambda v: Rotation.from_rpm(v).omega, units.rpm_from_omega),
        "froude": (lambda v: Rotation.from_froude(v, radius, g).omega,
                   positive(lambda w: units.froude_from_omega(w, radius, g))),
        "critical_fraction": (lambda v: Rotation.from_critical_fraction(v, radius, g).omega,
                              positive(lambda w: w / units.critical_speed(radius, g))),
        "critical_percent": (lambda v: Rotation.from_critical_percent(v, radius, ball_radius, g).omega,
                             positive(lambda w: 100.0 * w / units.critical_speed(radius, g, ball_radius))),
    }


def _scene_g(gravity) -> float:
    return math.hypot(*gravity) or STANDARD_GRAVITY


def _species_bulk(species: Species, material: Material) -> float:
    st = units.stated(species, "material")
    return media_catalogue.bulk_density(material, st[1] if st else None)


# ---------------------------------------------------------------------------------------------
# dict -> dataclasses. Keys are checked, so a typo is an error, not a silent default.


def _take(table: Any, where: str, allowed: dict[str, bool]) -> dict[str, Any]:
    """Check that ``table`` is a table with only ``allowed`` keys (value: required?)."""
    if not isinstance(table, dict):
        raise _err(f"{where}: expected a table, got {table!r}")
    unknown = set(table) - set(allowed)
    if unknown:
        raise _err(f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
                   f"(allowed: {', '.join(allowed)})")
    missing = [k for k, req in allowed.items() if req and k not in table]
    if missing:
        raise _err(f"{where}: missing key(s) {', '.join(missing)}")
    return table


def _one_of(table: dict[str, Any], where: str, keys: tuple[str, ...], what: str, required: bool = True) -> str | None:
    """The one key of ``keys`` that ``table`` holds (None if none and not ``required``)."""
    given = [k for k in keys if k in table]
    if len(given) > 1 or (required and not given):
        raise _err(f"{where}: give exactly one of {what} "
                   f"(got {', '.join(f'{k} = {table[k]!r}' for k in given) or 'none'})")
    return given[0] if given else None


def _within(where: str, message: str) -> str:
    """``message`` said at ``where``, without saying the place twice (no 'radius: radius: ...')."""
    if not where or message.startswith((where + ":", where + ".", where + " ")):
        return message
    head, sep, rest = message.partition(": ")
    if sep and (where.endswith((" " + head, "." + head)) or head == re.sub(r"\[\d+\]", "", where)):
        return f"{where}: {rest}"
    return f"{where}: {message}"


def _construct(cls, where: str, **kwargs):
    try:
        return cls(**kwargs)
    except SceneError as exc:
        raise _err(_within(where, str(exc))) from None
    except TypeError as exc:
        raise _err(f"{where}: {exc}") from None


def _radius_from(value: Any, where: str, scale: float = 1.0) -> RadiusDistribution:
    """A radius distribution from its TOML form; ``scale`` 0.5 reads a diameter."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _construct(RadiusDistribution.fixed, where, radius=scale * _finite(value, where, "m"))
    if not isinstance(value, dict):
        raise _err(f"{where}: {value!r} must be a number (m), {{uniform = [low, high]}} or "
                   "{normal = {mean, std}}")
    t = _take(value, where, {"uniform": False, "normal": False})
    if "uniform" in t and len(t) == 1:
        lo, hi = _vec2(t["uniform"], f"{where}.uniform")
        return _construct(RadiusDistribution.uniform, where, low=scale * lo, high=scale * hi)
    if "normal" in t and len(t) == 1:
        n = _take(t["normal"], f"{where}.normal", {"mean": True, "std": True})
        return _construct(RadiusDistribution.normal, where, mean=scale * _finite(n["mean"], where),
                          std=scale * _finite(n["std"], where))
    raise _err(f"{where}: give a number (m), {{uniform = [low, high]}} or {{normal = {{mean, std}}}}")


def _radius_to(r: RadiusDistribution, scale: float = 1.0) -> Any:
    if r.kind == "fixed":
        return scale * r.mean
    if r.kind == "uniform":
        return {"uniform": [scale * r.low, scale * r.high]}
    return {"normal": {"mean": scale * r.mean, "std": scale * r.std}}


def _material_from(name: str, table: Any) -> Material:
    where = f"materials.{name}"
    keys = {f.name: False for f in dataclasses.fields(Material) if f.name != "name"}
    t = dict(_take(table, where, {"preset": False, **keys}))
    base = None
    if "preset" in t:
        from .materials import preset

        try:
            base = preset(t.pop("preset"))
        except SceneError as exc:
            raise _err(f"{where}: {exc}") from None
    if base is not None:
        return _construct(Material, f"material '{name}'", **{**vars_(base), "name": name, **t})
    missing = [k for k in ("density", "youngs_modulus", "poisson_ratio", "restitution", "friction") if k not in t]
    if missing:
        raise _err(f"{where}: missing key(s) {', '.join(missing)} (or give preset = NAME)")
    return _construct(Material, f"material '{name}'", name=name, **t)


def _rotation_from(table: Any, radius: float, g: float, ball_radius: float) -> Rotation:
    keys = ("omega", *ROTATION_SPEED_KEYS)
    r = _take(table, "motion.rotation", {**{k: False for k in keys}, "ramp_time": False})
    k = _one_of(r, "motion.rotation", keys,
                "omega (rad/s), rpm, froude, critical_fraction (of sqrt(g/R)), critical_percent (of sqrt(g/(R - r)))")
    ramp = _finite(r.get("ramp_time", 0.0), "motion.rotation.ramp_time", "s")
    _finite(r[k], f"motion.rotation.{k}")
    v = r[k]  # as written (30 stays an int), to be saved back the same
    if k in ("froude", "critical_fraction", "critical_percent") and radius <= 0:
        raise _err(f"motion.rotation.{k}: needs a chamber radius")
    return _construct(
        {"omega": lambda: Rotation(v, ramp), "rpm": lambda: Rotation.from_rpm(v, ramp),
         "froude": lambda: Rotation.from_froude(v, radius, g, ramp),
         "critical_fraction": lambda: Rotation.from_critical_fraction(v, radius, g, ramp),
         "critical_percent": lambda: Rotation.from_critical_percent(v, radius, ball_radius, g, ramp)}[k],
        "motion.rotation")


def _vibration_from(table: Any, g: float) -> Vibration:
    where = "motion.vibration"
    t = _take(table, where, {"amplitude": False, "gamma": False, "direction": False, "frequency": True,
                             "phase": False})
    k = _one_of(t, where, ("amplitude", "gamma"), "amplitude ([ax, ay] in m) or gamma (peak acceleration in g, "
                                                   "with direction = [x, y])")
    if k == "amplitude":
        if "direction" in t:
            raise _err(f"{where}: direction goes with gamma; amplitude [ax, ay] has its own")
        return _construct(Vibration, where, **t)
    return _construct(Vibration.from_gamma, where, gamma=_finite(t["gamma"], f"{where}.gamma"),
                      frequency=t["frequency"], direction=tuple(t.get("direction", (0.0, 1.0))), g=g,
                      phase=t.get("phase", 0.0))


def _revolution_from(table: Any) -> Revolution:
    where = "motion.revolution"
    t = _take(table, where, {"radius": True, "omega": False, "rpm": False, "ratio": False, "phase": False,
                             "ramp_time": False})
    k = _one_of(t, where, ("omega", "rpm"), "omega (rad/s) or rpm (the turret's speed)")
    rest = {key: t[key] for key in ("ratio", "phase", "ramp_time") if key in t}
    if k == "rpm":
        _finite(t["rpm"], f"{where}.rpm")
        return _construct(Revolution.from_rpm, where, radius=t["radius"], rpm=t["rpm"], **rest)
    return _construct(Revolution, where, radius=t["radius"], omega=t["omega"], **rest)


def _motion_from(table: Any, radius: float, g: float, ball_radius: float) -> Motion:
    t = _take(table, "motion", {"rotation": False, "oscillation": False, "vibration": False, "revolution": False})
    rotation = _rotation_from(t["rotation"], radius, g, ball_radius) if "rotation" in t else Rotation()
    osc = [
        _construct(Oscillation, "motion.oscillation",
                   **_take(o, "motion.oscillation", {"amplitude": True, "frequency": True, "phase": False}))
        for o in _as_list(t.get("oscillation", []), "motion.oscillation")
    ]
    vib = [_vibration_from(v, g) for v in _as_list(t.get("vibration", []), "motion.vibration")]
    revolution = _revolution_from(t["revolution"]) if "revolution" in t else None
    return Motion(rotation=rotation, oscillations=tuple(osc), vibrations=tuple(vib), revolution=revolution)


def _as_list(value: Any, where: str) -> list:
    if isinstance(value, dict):
        return [value]
    if not isinstance(value, list):
        raise _err(f"{where}: expected a table or a list of tables")
    return value


def _chamber_from(table: Any) -> Chamber:
    names = [f.name for f in dataclasses.fields(Chamber) if f.compare]
    c = dict(_take(table, "chamber", {**{k: False for k in names}, "diameter": False}))
    stated: list = []
    if "diameter" in c:
        if "radius" in c:
            raise _err(f"chamber: give radius or diameter, not both (got radius = {c['radius']!r}, "
                       f"diameter = {c['diameter']!r})")
        _finite(c["diameter"], "chamber.diameter", "m")
        d = c.pop("diameter")
        c["radius"] = 0.5 * d
        stated.append(("radius", "diameter", d))
    c["lifters"] = tuple(
        _construct(Lifter, "chamber.lifters", **_take(x, "chamber.lifters", _keys(Lifter)))
        for x in _as_list(c.get("lifters", []), "chamber.lifters"))
    c["obstacles"] = tuple(
        _construct(Obstacle, "chamber.obstacles", **_take(x, "chamber.obstacles", _keys(Obstacle)))
        for x in _as_list(c.get("obstacles", []), "chamber.obstacles"))
    c["walls"] = tuple(
        _construct(FlatWall, "chamber.walls", **_take(x, "chamber.walls", _keys(FlatWall)))
        for x in _as_list(c.get("walls", []), "chamber.walls"))
    return _construct(Chamber, "chamber", **c, stated=tuple(stated))


def _keys(cls) -> dict[str, bool]:
    return {f.name: False for f in dataclasses.fields(cls) if f.compare}


def _species_from(i: int, table: Any, chamber: Chamber, materials: dict[str, Material]) -> tuple[Species, Material | None]:
    """A species and, when it names a catalogue medium, that medium's material (to add to the
    scene's materials unless the scene defines it or it is a preset)."""
    where = f"species[{i}]"
    s = _take(table, where, {"name": True, "radius": False, "diameter": False, "material": False, "media": False,
                             "count": False, "fill": False, "fill_percent": False, "mass": False})
    where = f"{where} '{s['name']}'"
    stated: list = []
    size = _one_of(s, where, ("radius", "diameter"), "radius or diameter (m: a number or a distribution)")
    if size == "diameter":
        radius = _radius_from(s["diameter"], f"{where}: diameter", scale=0.5)
        stated.append(("radius", "diameter", s["diameter"]))
    else:
        radius = _radius_from(s["radius"], f"{where}: radius")
    kind = _one_of(s, where, ("material", "media"), f"material or media (catalogue: {', '.join(media_catalogue.MEDIA)})")
    extra = None
    if kind == "media":
        try:
            med = media_catalogue.medium(s["media"])
        except SceneError as exc:
            raise _err(f"{where}: {exc}") from None
        material = med.material.name
        extra = med.material
        stated.append(("material", "media", s["media"]))
    else:
        material = s["material"]
    amount = _one_of(s, where, ("count", "fill", "fill_percent", "mass"),
                     "count (balls), fill (bed fraction of the chamber), fill_percent or mass (kg of media, "
                     "with chamber.length)", required=False)
    count, fill = s.get("count"), s.get("fill")
    if amount == "fill_percent":
        fill = _finite(s["fill_percent"], f"{where}.fill_percent", "%") / 100.0
        stated.append(("fill", "fill_percent", s["fill_percent"]))
    elif amount == "mass":
        m = _finite(s["mass"], f"{where}.mass", "kg")
        if chamber.length is None:
            raise _err(f"{where}: mass {m} kg needs the drum's length: give chamber.length (m)")
        mat = materials.get(material) or extra
        if mat is None:
            from .materials import PRESETS

            mat = PRESETS.get(material)
        if mat is None:
            raise _err(f"{where}: mass {m} kg needs the density of material '{material}', which is not defined")
        bulk = media_catalogue.bulk_density(mat, s.get("media"))
        fill = units.fill_from_mass(m, bulk, chamber.area, chamber.length)
        stated.append(("fill", "mass", s["mass"]))
    sp = _construct(Species, where, name=s["name"], radius=radius, material=material, count=count, fill=fill,
                    stated=tuple(stated))
    return sp, extra


def scene_from_dict(data: dict[str, Any]) -> Scene:
    """The scene a TOML document (as a dict) describes."""
    d = _take(data, "scene", {
        "name": True, "description": False, "effects": False, "gravity": False, "duration": False,
        "frame_dt": False, "chamber": False, "motion": False, "species": False, "materials": False,
        "pairs": False, "initial": False, "machine": False, "parts": False, **{k: False for k in FIELD_TABLES},
    })
    effects = d.get("effects", None if "machine" in d else ("gravity", "contact", "friction"))
    if effects is not None and not isinstance(effects, (list, tuple)):
        from .effects import EFFECTS

        raise _err(f"effects: {effects!r} must be a list of effect names (allowed: {', '.join(EFFECTS)})")
    ini = _take(d.get("initial", {}), "initial", {"balls": False, "settle_time": False})
    balls = tuple(
        _construct(Ball, f"initial.balls[{i}]", **_take(b, f"initial.balls[{i}]", _keys(Ball)))
        for i, b in enumerate(_as_list(ini.get("balls", []), "initial.balls")))
    initial = _construct(InitialState, "initial", balls=balls, settle_time=ini.get("settle_time"))
    parts = tuple(_construct(Part, f"parts[{i}]", **_take(x, f"parts[{i}]", _keys(Part)))
                  for i, x in enumerate(_as_list(d.get("parts", []), "parts")))
    top = dict(name=d["name"], description=d.get("description", ""),
               effects=tuple(effects) if effects is not None else None, initial=initial,
               duration=d.get("duration", 1.0), frame_dt=d.get("frame_dt", 0.01), parts=parts)
    if "machine" in d:
        return _machine_scene(d, top)
    missing = [k for k in ("chamber", "species") if k not in d]
    if missing:
        raise _err(f"scene: missing key(s) {', '.join(missing)} (or a [machine] table instead of chamber, "
                   "motion and species)")
    chamber = _chamber_from(d["chamber"])
    gravity = _vec2(d.get("gravity", (0.0, -STANDARD_GRAVITY)), "gravity")
    mats = d.get("materials", {})
    mats = _take(mats, "materials", {k: False for k in mats} if isinstance(mats, dict) else {})
    own = {k: _material_from(k, v) for k, v in mats.items()}
    species, extra = [], {}
    for i, s in enumerate(_as_list(d["species"], "species")):
        sp, mat = _species_from(i, s, chamber, own)
        species.append(sp)
        if mat is not None and mat.name not in own:
            extra[mat.name] = mat
    from .materials import PRESETS

    materials = tuple(own.values()) + tuple(m for k, m in extra.items() if k not in PRESETS)
    pairs = tuple(
        _construct(PairOverride, "pairs", **{**_take(p, "pairs", _keys(PairOverride)),
                                             "materials": tuple(p.get("materials", ()))})
        for p in _as_list(d.get("pairs", []), "pairs"))
    for p in pairs:
        if len(p.materials) != 2:
            raise _err(f"pairs: materials {list(p.materials)} must name two materials")
    where = f"scene '{d['name']}'"
    scene = _construct(Scene, where, chamber=chamber, species=tuple(species), materials=materials, pairs=pairs,
                       gravity=gravity, **{**top, "effects": top["effects"]}, **_fields_from(d))
    if "motion" not in d:
        return scene
    motion = _motion_from(d["motion"], chamber.radius, _scene_g(gravity), scene.mean_ball_radius)
    return _construct(lambda **kw: dataclasses.replace(scene, **kw), where, motion=motion)


def _machine_scene(d: dict[str, Any], top: dict[str, Any]) -> Scene:
    from .machines import machine_from_dict

    clash = [k for k in ("chamber", "motion", "species", "materials", "pairs", "gravity") if k in d]
    if clash:
        raise _err(f"scene: a [machine] table describes the chamber, its motion and its load; "
                   f"drop {', '.join(clash)} (or describe the scene without [machine])")
    machine = machine_from_dict(d["machine"])
    fields = _fields_from(d)
    try:
        return _machine_with_fields(machine, top, fields)
    except SceneError as exc:
        raise _err(_within(f"machine '{machine.type}'", str(exc))) from None


def _machine_with_fields(machine, top: dict[str, Any], fields: dict[str, Any]) -> Scene:
    """The machine's scene with the scene file's fluid and fields (which a machine does not describe)."""
    effects = top.get("effects")
    plain = None if effects is None else tuple(e for e in effects if e not in FIELD_EFFECTS)
    scene = machine.scene(**{**top, "effects": plain})
    if not fields and effects == plain:
        return scene
    return dataclasses.replace(scene, effects=effects if effects is not None else scene.effects, **fields)


# ---------------------------------------------------------------------------------------------
# The fluid, charges and fields (drumsim.fields)

FIELD_TABLES = ("fluid", "drag", "electrostatic", "magnetic")
FIELD_EFFECTS = ("drag", "electrostatic", "magnetic")


def _fields_from(d: dict[str, Any]) -> dict[str, Any]:
    """The Scene arguments of the tables of :data:`FIELD_TABLES` that ``d`` holds."""
    out: dict[str, Any] = {}
    if "fluid" in d:
        out["fluid"] = _fluid_from(d["fluid"])
    if "drag" in d:
        out["drag"] = _construct(Drag, "drag", **_take(d["drag"], "drag", _keys(Drag)))
    if "electrostatic" in d:
        t = dict(_take(d["electrostatic"], "electrostatic", _keys(Electrostatics)))
        if "charging" in t:
            t["charging"] = _construct(Charging, "electrostatic.charging",
                                       **_take(t["charging"], "electrostatic.charging", _keys(Charging)))
        out["electrostatic"] = _construct(Electrostatics, "electrostatic", **t)
    if "magnetic" in d:
        where = "magnetic"
        t = dict(_take(d["magnetic"], where, {**_keys(Magnetics), "rpm": False}))
        t["magnets"] = tuple(_construct(LineMagnet, f"{where}.magnets", **_take(m, f"{where}.magnets", _keys(LineMagnet)))
                             for m in _as_list(t.get("magnets", []), f"{where}.magnets"))
        if _one_of(t, where, ("omega", "rpm"), "omega (rad/s) or rpm (the field's own rotation)",
                   required=False) == "rpm":
            _finite(t["rpm"], f"{where}.rpm")
            rpm = t.pop("rpm")  # as written (60 stays an int), to be saved back the same
            t["omega"], t["stated"] = units.omega_from_rpm(rpm), (("omega", "rpm", rpm),)
        out["magnetic"] = _construct(Magnetics, where, **t)
    return out


def _fluid_from(table: Any) -> Fluid:
    keys = {f.name: False for f in dataclasses.fields(Fluid)}
    t = dict(_take(table, "fluid", {"preset": False, **keys}))
    if "preset" in t:
        base = fluid_preset(t.pop("preset"))
        given = {k: v for k, v in t.items() if k != "moves_with"}
        values = {**vars_(base), **t}
        if given:  # a preset with values changed is the user's own fluid: not the preset's source
            values["source"] = t.get("source", "")
        return _construct(Fluid, "fluid", **values)
    missing = [k for k in ("name", "density", "viscosity") if k not in t]
    if missing:
        raise _err(f"fluid: missing key(s) {', '.join(missing)} (or give preset = one of {', '.join(FLUIDS)})")
    return _construct(Fluid, "fluid", **t)


def _fields_to(s: Scene) -> dict[str, Any]:
    out: dict[str, Any] = {}
    f = s.fluid
    if f is not None:
        base = FLUIDS.get(f.name)
        if base is not None and dataclasses.replace(base, moves_with=f.moves_with) == f:
            out["fluid"] = {"preset": f.name, **({"moves_with": f.moves_with} if f.moves_with != "lab" else {})}
        else:
            out["fluid"] = _drop_none({**vars_(f), "source": f.source or None})
    if s.drag != Drag():
        out["drag"] = vars_(s.drag)
    el = s.electrostatic
    if el is not None:
        out["electrostatic"] = _drop_none({
            "charges": dict(el.charges) or None, "field": list(el.field) if any(el.field) else None,
            "cutoff": el.cutoff, "surface_charges": dict(el.surface_charges) or None,
            "charging": None if el.charging is None else {**vars_(el.charging),
                                                          "contact_potential": dict(el.charging.contact_potential)}})
    mag = s.magnetic
    if mag is not None:
        rotation = _as_stated(mag, "omega", mag.omega, {"rpm": (units.omega_from_rpm, units.rpm_from_omega)})
        key, value = rotation or ("omega", mag.omega)
        out["magnetic"] = _drop_none({
            "susceptibility": dict(mag.susceptibility), "field": list(mag.field),
            "gradient": [list(r) for r in mag.gradient],
            "magnets": [{"position": list(m.position), "moment": list(m.moment)} for m in mag.magnets],
            "frame": mag.frame, key: value if (value or key == "rpm") else None, "phase": mag.phase or None,
            "dipoles": mag.dipoles, "cutoff": mag.cutoff})
    return out


# ---------------------------------------------------------------------------------------------
# dataclasses -> dict, in the units the scene was given in


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None and not (isinstance(v, (tuple, list)) and not v)}


def _as_stated(obj: Any, name: str, si: Any, converters: dict[str, tuple]) -> tuple[str, Any] | None:
    """(key, value) to write the field ``name`` of ``obj`` in, if it was stated and a key in
    ``converters`` (key -> (to_si, from_si)) still expresses ``si`` exactly."""
    st = units.stated(obj, name)
    if st is None or st[0] not in converters:
        return None
    to_si, from_si = converters[st[0]]
    return units.written(si, st[0], st[1], to_si, from_si)


def _rotation_to(rot: Rotation, scene: Scene) -> dict[str, Any]:
    conv = _speed_converters(scene.chamber.radius, _scene_g(scene.gravity), scene.mean_ball_radius)
    key, value = _as_stated(rot, "omega", rot.omega, conv) or ("omega", rot.omega)
    return _drop_none({key: value, "ramp_time": rot.ramp_time or None})


def _vibration_to(v: Vibration, g: float) -> dict[str, Any]:
    def to_si(value):
        gamma, direction = value
        return _amplitude_from_gamma(gamma, v.frequency, direction, g)

    def from_si(amp):
        return units.gamma_from_amplitude(math.hypot(*amp), v.frequency, g), tuple(amp)

    got = _as_stated(v, "amplitude", v.amplitude, {"gamma": (to_si, from_si)})
    out = {**vars_(v), "amplitude": list(v.amplitude)}
    if got is not None:
        gamma, direction = got[1]
        del out["amplitude"]
        out = {"gamma": gamma, "direction": list(direction), **out}
    return out


def _revolution_to(rev: Revolution) -> dict[str, Any]:
    got = _as_stated(rev, "omega", rev.omega, {"rpm": (lambda v: Revolution.from_rpm(1.0, v).omega,
                                                       units.rpm_from_omega)})
    key, value = got or ("omega", rev.omega)
    return _drop_none({"radius": rev.radius, key: value, "ratio": rev.ratio, "phase": rev.phase or None,
                       "ramp_time": rev.ramp_time or None})


def _species_to(sp: Species, scene: Scene) -> dict[str, Any]:
    out: dict[str, Any] = {"name": sp.name}
    half = {"diameter": (lambda v: _radius_from(v, "diameter", scale=0.5), lambda r: _radius_to(r, 2.0))}
    got = _as_stated(sp, "radius", sp.radius, half)
    out.update({"diameter": got[1]} if got else {"radius": _radius_to(sp.radius)})
    got = _as_stated(sp, "material", sp.material,
                     {"media": (lambda name: media_catalogue.medium(name).material.name, lambda m: None)})
    out.update({"media": got[1]} if got else {"material": sp.material})
    if sp.fill is not None:
        ch = scene.chamber
        conv = {"fill_percent": (lambda p: p / 100.0, lambda f: f * 100.0)}
        if ch.length is not None:
            bulk = _species_bulk(sp, scene.material(sp.material))
            conv["mass"] = (lambda m: units.fill_from_mass(m, bulk, ch.area, ch.length),
                            lambda f: units.mass_from_fill(f, bulk, ch.area, ch.length))
        got = _as_stated(sp, "fill", sp.fill, conv)
        out.update({got[0]: got[1]} if got else {"fill": sp.fill})
    else:
        out["count"] = sp.count
    return out


def _top_level(s: Scene) -> dict[str, Any]:
    return {"name": s.name, "description": s.description, "duration": s.duration, "frame_dt": s.frame_dt,
            "effects": list(s.effects)}


def _initial_to(s: Scene) -> dict[str, Any]:
    return _drop_none({
        "settle_time": s.initial.settle_time,
        "balls": [_drop_none({**vars_(b), "position": list(b.position), "velocity": list(b.velocity)})
                  for b in s.initial.balls],
    })


def scene_to_dict(s: Scene) -> dict[str, Any]:
    """A TOML-ready dict (no None values) that :func:`scene_from_dict` reads back to an equal
    scene, each value in the units it was stated in."""
    if s.machine is not None:
        top = dict(name=s.name, description=s.description, effects=s.effects, initial=s.initial,
                   duration=s.duration, frame_dt=s.frame_dt, parts=s.parts)
        fields = dict(fluid=s.fluid, drag=s.drag, electrostatic=s.electrostatic, magnetic=s.magnetic)
        try:
            same = _machine_with_fields(s.machine, top, fields) == s
        except SceneError:
            same = False
        if same:
            out = {**_top_level(s), "machine": s.machine.to_dict(), **_fields_to(s)}
            if s.parts:
                out["parts"] = _parts_to(s)
            initial = _initial_to(s)
            if initial:
                out["initial"] = initial
            return _plain(out)
    ch = s.chamber
    size = ({"diameter": units.stated(ch, "radius")[1]}
            if units.stated(ch, "radius") and 0.5 * units.stated(ch, "radius")[1] == ch.radius else {"radius": ch.radius})
    chamber = _drop_none({
        "shape": ch.shape, **size, "sides": ch.sides or None, "orientation": ch.orientation,
        "material": ch.material, "depth": ch.depth, "length": ch.length,
        "lifters": [vars_(x) for x in ch.lifters], "obstacles": [_drop_none(vars_(x)) for x in ch.obstacles],
        "walls": [_drop_none(vars_(x)) for x in ch.walls],
    })
    for ob in chamber.get("obstacles", []):
        ob["center"] = list(ob["center"])
    for w in chamber.get("walls", []):
        w["start"], w["end"] = list(w["start"]), list(w["end"])
    m = s.motion
    motion: dict[str, Any] = {}
    if m.rotation.omega or m.rotation.ramp_time:
        motion["rotation"] = _rotation_to(m.rotation, s)
    if m.oscillations:
        motion["oscillation"] = [vars_(o) for o in m.oscillations]
    if m.vibrations:
        motion["vibration"] = [_vibration_to(v, _scene_g(s.gravity)) for v in m.vibrations]
    if m.revolution is not None:
        motion["revolution"] = _revolution_to(m.revolution)
    out: dict[str, Any] = {**_top_level(s), "gravity": list(s.gravity), "chamber": chamber}
    if motion:
        out["motion"] = motion
    out["species"] = [_species_to(sp, s) for sp in s.species]
    out["materials"] = {mat.name: {k: v for k, v in vars_(mat).items() if k != "name"} for mat in s.materials}
    if s.pairs:
        out["pairs"] = [_drop_none({**vars_(p), "materials": list(p.materials)}) for p in s.pairs]
    if s.parts:
        out["parts"] = _parts_to(s)
    initial = _initial_to(s)
    if initial:
        out["initial"] = initial
    out.update(_fields_to(s))
    return _plain(out)


def _parts_to(s: Scene) -> list[dict[str, Any]]:
    """[[parts]] tables: each part's given fields, defaults left out."""
    defaults = {f.name: f.default for f in dataclasses.fields(Part)}
    return [{k: v for k, v in _drop_none(vars_(p)).items() if k == "name" or v != defaults[k]} for p in s.parts]


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and tuples as lists, for TOML and JSON
    (a scene built in Python may hold ``np.int64(12)`` as a count)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
