"""The physically sensible range of every scene value, in one table.

A value outside its range is refused with a :class:`~drumsim.errors.SceneError` naming the field,
the value, the range and why. The ranges are wide: they admit every drum, medium and machine of
barrel finishing and milling with room to spare (a 1 cm and a 1 m drum, 10 um powders to 1 m
boulders, gels to diamond), and refuse what only a typo or a fuzzer gives (a density of 1e-300
kg/m^3, a drum of 1e300 m), which would otherwise end deep inside numpy or a backend, or ask for
more steps than any machine can take. How long a run is allowed to be is a separate question,
answered by the run's budget (:mod:`drumsim.plan`).
"""
from __future__ import annotations

import math
import numbers

from .errors import SceneError

#: name -> (low, high, unit, why). Bounds are inclusive; a value must also pass the field's own
#: check (e.g. a radius > 0) before its range is looked at.
RANGES: dict[str, tuple[float, float, str, str]] = {
    "chamber radius": (1e-3, 10.0, "m", "from a 2 mm lab drum to the largest mills (12 m across)"),
    "ball radius": (1e-5, 1.0, "m", "10 um powder to 1 m boulders"),
    "chamber/ball radius ratio": (1.0, 1000.0, "", "chamber radius over the smallest ball's: beyond 1000 a "
                                  "cross-section holds millions of balls (placement builds a lattice of "
                                  "(R/r)^2 sites)"),
    "length": (1e-4, 100.0, "m", "drum length or slice depth"),
    "size": (1e-5, 100.0, "m", "lifter heights and widths, part radii, wall lengths: from a 10 um ball's size up"),
    "density": (1.0, 1e5, "kg/m^3", "aerogel to twice osmium"),
    "youngs_modulus": (1e3, 1e13, "Pa", "soft gels to ten times diamond (or 'rigid' for a surface)"),
    "friction": (0.0, 10.0, "", "Coulomb coefficients of real surfaces are below ~2"),
    "rolling_friction": (0.0, 1.0, "", "lever arm over effective radius"),
    "restitution": (1e-4, 1.0, "", "below 1e-4 the damping that gives it is not resolved by any step"),
    "angular speed": (-1e4, 1e4, "rad/s", "95 000 rpm; a drum at Fr = 16 in 1 mm turns at 400 rad/s"),
    "time": (0.0, 1e6, "s", "a ramp, duration or settling of up to 11.6 days simulated"),
    "frequency": (0.0, 1e5, "Hz", "up to ultrasonic vibration"),
    "rocking amplitude": (-2 * math.pi, 2 * math.pi, "rad", "a rocking chamber turns less than a full turn"),
    "vibration amplitude": (-1.0, 1.0, "m", "a vibratory tub moves millimetres"),
    "turret radius": (1e-3, 100.0, "m", "planetary barrels have turrets of 0.1-1 m"),
    "turret ratio": (-100.0, 100.0, "", "chamber turns per turret turn"),
    "gravity": (0.0, 1e4, "m/s^2", "up to 1000 g"),
    "angle": (-1e3, 1e3, "rad", "angles and phases"),
    "position": (-1e3, 1e3, "m", "positions of balls and walls"),
    "speed": (0.0, 1e3, "m/s", "a ball's initial speed; a rifle bullet is ~1000 m/s"),
    "spin": (-1e6, 1e6, "rad/s", "a ball's initial spin"),
    "lifter count": (1, 1000, "", "bars or ribs round the wall"),
    "sides": (3, 1000, "", "a polygonal barrel's sides (more is a drum)"),
    "frame interval": (1e-9, 1e6, "s", "between recorded frames: no step of any backend is below a nanosecond"),
    "count": (0, 10 ** 9, "", "balls of a species; how many a run may hold is the run's budget"),
}


def check_range(value, name: str, where: str, field: str | None = None) -> None:
    """Refuse ``value`` outside ``RANGES[name]``, naming ``where`` and ``field`` (default ``name``)."""
    if value is None or isinstance(value, bool) or not isinstance(value, numbers.Real):
        return  # the field's type check speaks for these
    lo, hi, unit, why = RANGES[name]
    v = float(value)
    if lo <= v <= hi:
        return
    u = f" {unit}" if unit else ""
    at = f"{where}: " if where else ""
    raise SceneError(f"{at}{field or name} {value!r}{u} is outside the sensible range [{lo:g}, {hi:g}]{u} ({why})")
