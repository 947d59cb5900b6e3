"""The physical effects a scene can call for, one module each, in one table.

A scene lists the effects it wants (``Scene.effects``); a backend builds only those into its step
and declares which it can do (``Backend.supported_effects``). The body and pair forces beyond
contact (drag, electrostatic, magnetic) take their data from the scene's ``fluid``,
``electrostatic`` and ``magnetic`` tables (:mod:`drumsim.fields`). Each module holds the formulas of
its effect, once, as plain scalar functions: Python code calls them directly, the Hertz backend
compiles the same functions with numba, the pymunk backend applies them as forces.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Effect:
    name: str
    module: str  # drumsim.effects.<module>
    summary: str


#: name -> effect. Read this table to know what drumsim can simulate.
EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        Effect("gravity", "gravity", "body force m g, eq. (1)"),
        Effect("contact", "contact", "Hertz normal force with Tsuji viscous damping from the restitution, eqs. (7)-(12)"),
        Effect("friction", "friction", "Mindlin tangential spring with Coulomb limit |F_t| <= mu F_n"),
        Effect("rolling", "rolling", "constant directional rolling-resistance torque mu_r R* F_n"),
        Effect("drag", "drag", "the fluid (scene.fluid): drag by Reynolds number (Stokes, Schiller-Naumann, Newton), "
                               "buoyancy; optionally added mass, rotational drag, lubricated restitution, eq. (3)"),
        Effect("electrostatic", "electrostatic", "Coulomb forces between charged balls in the fluid's permittivity, "
                                                 "external field, charged surfaces; optionally contact charging, eq. (4)"),
        Effect("magnetic", "magnetic", "magnetisable balls in an external field with a gradient, kappa G B; "
                                       "induced dipole-dipole forces"),
    )
}
