"""Hard cases: scenes that stress a backend's numerical stability, each with its reason and what a
backend must do with it (`tests/test_hard_cases.py`, `comparisons/hard_cases.py`).

Every case either **runs healthy** — no NaN or infinity, no ball outside the chamber's geometry at
any frame, the largest overlap below ``overlap`` of the radius, and the energy budget closing
(kinetic + potential + elastic + dissipated = chamber work, the dissipated energy never falling by
more than ``energy`` of the energy scale M g L + the largest kinetic energy: energy is not made)
— or **stops loudly** with a :class:`~drumsim.errors.HealthError` whose message names what helps
(``stops``: a regular expression per backend), or the backend **warns** that the scene needs what
it ignores (``warns``). :func:`check_hard_case` measures all of it from the result's own arrays,
independently of the run's health monitor (brute-force pair distances, the chamber's geometry).

Quick members are small enough for the default test run; ``slow`` ones (the 20 000-ball drum, the
1 m drum, the long centrifuging run) are run by ``comparisons/hard_cases.py``.
"""
from __future__ import annotations

import dataclasses
import math
import re
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .errors import HealthError
from .materials import PRESETS, Material
from .motion import Motion, Oscillation, Rotation, Vibration
from .scene import Ball, Chamber, InitialState, Lifter, RadiusDistribution, Scene, Species


@dataclass(frozen=True)
class HardCase:
    """One hard case. ``build()`` gives the scene; ``duration``/``frame_dt`` [s] the run; ``overlap``
    (largest overlap / radius) and ``energy`` (largest energy made / energy scale) are the
    tolerances of a healthy run; ``stops`` / ``warns``: backend -> regular expression its HealthError /
    warning must match instead; ``options``: backend -> options."""

    name: str
    reason: str
    build: Callable[[], Scene]
    duration: float
    frame_dt: float
    overlap: float = 0.25
    energy: float = 0.01
    stops: dict[str, str] = field(default_factory=dict)
    warns: dict[str, str] = field(default_factory=dict)
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: backend -> the options its stop message advises: with them the case must run healthy
    remedies: dict[str, dict[str, Any]] = field(default_factory=dict)
    slow: bool = False


_SHORT = {"restitution": "e", "friction": "mu", "rolling_friction": "mur", "youngs_modulus": "E"}


def _material(base: str, **changes) -> Material:
    """The preset ``base`` with ``changes``, named for them (``glass_e0.01``)."""
    tag = "_".join(f"{_SHORT.get(k, k)}{v:g}" for k, v in changes.items())
    return dataclasses.replace(PRESETS[base], name=f"{base}_{tag}", **changes)


def drum(name: str, *, radius: float = 0.04, ball: float | RadiusDistribution = 0.003, count: int | None = 30,
         fill: float | None = None, material: str | Material = "glass", wall: str | Material = "steel",
         motion: Motion | None = None, lifters: tuple = (), shape: str = "circle", sides: int = 0,
         effects: tuple[str, ...] = ("gravity", "contact", "friction"), settle: float = 0.05,
         extra: tuple[Species, ...] = (), obstacles: tuple = ()) -> Scene:
    """A drum of ``radius`` [m] with ``count`` balls (or a ``fill``) of radius ``ball`` [m]."""
    mats = tuple(m for m in (material, wall) if isinstance(m, Material))
    mname = material.name if isinstance(material, Material) else material
    wname = wall.name if isinstance(wall, Material) else wall
    radius_d = ball if isinstance(ball, RadiusDistribution) else RadiusDistribution.fixed(ball)
    species = (Species("media", radius_d, mname, count=None if fill is not None else count, fill=fill),) + extra
    return Scene(name=name, chamber=Chamber(shape=shape, radius=radius, sides=sides, material=wname, lifters=lifters,
                                            obstacles=obstacles),
                 species=species, materials=mats, motion=motion or Motion(), effects=effects,
                 initial=InitialState(settle_time=settle), duration=1.0, frame_dt=0.01)


def _froude(fr: float, radius: float) -> Motion:
    return Motion(rotation=Rotation.from_froude(fr, radius))


def _touching() -> Scene:
    """Balls started exactly touching the wall and each other: a row along the bottom of the
    drum, each on the circle of radius R - r at chord 2r from the next, and one resting on two."""
    R, r = 0.04, 0.004
    step = 2 * math.asin(r / (R - r))
    row = [(-math.pi / 2 + (k - 3) * step) for k in range(7)]
    pos = [((R - r) * math.cos(a), (R - r) * math.sin(a)) for a in row]
    (x0, y0), (x1, y1) = pos[3], pos[4]
    mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy)
    h = math.sqrt(max((2 * r) ** 2 - (0.5 * d) ** 2, 0.0))
    top = (mx - dy / d * h, my + dx / d * h)
    balls = tuple(Ball("media", p) for p in pos) + (Ball("media", top),)
    return Scene(name="touching", chamber=Chamber(radius=R, material="steel"),
                 species=(Species("media", RadiusDistribution.fixed(r), "plastic_media", count=0),),
                 motion=Motion(rotation=Rotation.from_rpm(30)), initial=InitialState(balls=balls),
                 duration=1.0, frame_dt=0.01)


def _elastic(name: str, motion: Motion | None = None, count: int = 20) -> Scene:
    """e = 1, mu = 0 balls in a smooth drum: nothing dissipates; a turning smooth wall does no work on
    frictionless balls (its force is normal, its velocity tangential): energy cannot grow."""
    elastic = _material("plastic_media", restitution=1.0, friction=0.0, rolling_friction=0.0)
    wall = _material("steel", restitution=1.0, friction=0.0, rolling_friction=0.0)
    return drum(name, count=count, material=elastic, wall=wall, effects=("gravity", "contact"), settle=0.0,
                motion=motion)


def _elastic_still() -> Scene:
    return _elastic("elastic_still")


def _elastic_turning() -> Scene:
    return _elastic("elastic_turning", Motion(rotation=Rotation.from_rpm(60)), count=80)


def _mix_1_10(wall: str, big: str = "plastic_media") -> Scene:
    small = Species("fines", RadiusDistribution.fixed(0.0008), "plastic_media", count=30)
    return drum(f"mix_1_10_{wall}", radius=0.03, ball=0.008, count=3, material=big, wall=wall,
                extra=(small,), motion=Motion(rotation=Rotation.from_rpm(20)), settle=0.03)


#: The largest overlap / radius of a healthy run: past a quarter radius small-strain Hertz no longer
#: holds (the monitor's default limit). Stiff balls on stiff walls are held to STIFF: a resolved
#: impact of glass or steel at these speeds overlaps by well under 1 % of the radius.
SOFT, STIFF = 0.25, 0.05

HARD_CASES: tuple[HardCase, ...] = (
    HardCase("steel_in_rubber_fast", "stiff steel balls (E = 210 GPa: the shortest contacts) against a soft rubber "
             "liner (E = 10 MPa) at 120 rpm: the step must resolve both",
             lambda: drum("steel_in_rubber_fast", count=10, ball=0.004, material="steel", wall="rubber_liner",
                          motion=Motion(rotation=Rotation.from_rpm(120)), settle=0.02), 0.05, 0.005),
    HardCase("froude_3_sudden", "Fr = 3 from rest at once (no ramp): the wall jerks to speed and throws the bed",
             lambda: drum("froude_3_sudden", count=20, material="plastic_media", wall="rubber_liner",
                          motion=_froude(3.0, 0.04), lifters=(Lifter(0.004, count=8),), settle=0.03), 0.1, 0.01),
    HardCase("froude_16_sudden", "Fr = 16 from rest at once: wall speed 2.5 m/s, the bed centrifuges",
             lambda: drum("froude_16_sudden", count=20, material="plastic_media", wall="rubber_liner",
                          motion=_froude(16.0, 0.04), lifters=(Lifter(0.004, count=8),), settle=0.03), 0.1, 0.01),
    HardCase("vibration_gamma_10", "vibration at Gamma = 10 (50 Hz): the wall hits the bed at A omega each cycle",
             lambda: drum("vibration_gamma_10", count=20, material="plastic_media", settle=0.03,
                          motion=Motion(vibrations=(Vibration.from_gamma(10.0, 50.0),))), 0.06, 0.005),
    HardCase("rocking_fast", "rocking at 20 Hz, 0.2 rad: the angular acceleration reverses 40 times a second",
             lambda: drum("rocking_fast", count=20, material="plastic_media", lifters=(Lifter(0.004, count=6),),
                          motion=Motion(oscillations=(Oscillation(0.2, 20.0),)), settle=0.03), 0.06, 0.005),
    HardCase("fill_80", "an 80 % bed fill: the densest bed placement takes, every ball in lasting contact",
             lambda: drum("fill_80", radius=0.025, ball=RadiusDistribution.uniform(0.0024, 0.0026), count=None,
                          fill=0.8, material="plastic_media", motion=Motion(rotation=Rotation.from_rpm(20)),
                          settle=0.03), 0.05, 0.01),
    HardCase("single_ball", "one ball: no neighbours, the neighbour list and the bed metrics at their edge",
             lambda: drum("single_ball", count=1, material="plastic_media", motion=Motion(rotation=Rotation.from_rpm(30))),
             0.15, 0.01),
    HardCase("mix_1_10", "a 1 : 10 radius mix: the small balls set the step, the large ones the loads",
             lambda: _mix_1_10("steel"), 0.04, 0.01),
    HardCase("mix_1_10_soft_liner", "the same mix with steel large balls, settling on a soft liner: the fines "
             "under them overlap the liner past a quarter radius; the guard must say what helps (a stiffer "
             "material, a smaller radius ratio), not a smaller step",
             lambda: _mix_1_10("rubber_liner", "steel"), 0.04, 0.01,
             stops={"hertz": r"smaller radius ratio.*stiffer material.*a smaller step would not help",
                    "pymunk": r"step_fraction.*substeps.*iterations"},
             remedies={"pymunk": {"substeps": 2}}),
    HardCase("heavy_part", "a heavy steel part (r = 10 mm) among light plastic media on a rubber liner: a load "
             "60 times a medium's",
             lambda: drum("heavy_part", count=20, ball=0.0025, material="plastic_media", wall="rubber_liner",
                          extra=(Species("part", RadiusDistribution.fixed(0.01), "steel", count=1),),
                          motion=Motion(rotation=Rotation.from_rpm(30)), settle=0.03), 0.06, 0.01),
    HardCase("restitution_0.01", "e = 0.01: the damping is near its largest, the contact nearly plastic",
             lambda: drum("restitution_0.01", count=20, material=_material("plastic_media", restitution=0.01),
                          motion=Motion(rotation=Rotation.from_rpm(40)), settle=0.03), 0.06, 0.01),
    HardCase("restitution_0.99", "e = 0.99: nearly no damping, impacts ring on",
             lambda: drum("restitution_0.99", count=20, material=_material("plastic_media", restitution=0.99),
                          wall=_material("steel", restitution=0.99), motion=Motion(rotation=Rotation.from_rpm(40)),
                          settle=0.03), 0.06, 0.01),
    HardCase("friction_0", "mu = 0: the bed slips on the wall, nothing turns the balls",
             lambda: drum("friction_0", count=20, material=_material("plastic_media", friction=0.0),
                          wall=_material("steel", friction=0.0), motion=Motion(rotation=Rotation.from_rpm(40)),
                          settle=0.03), 0.06, 0.01),
    HardCase("friction_2", "mu = 2: sticking contacts, the tangential springs loaded to their limit",
             lambda: drum("friction_2", count=20, material=_material("plastic_media", friction=2.0),
                          wall=_material("steel", friction=2.0), motion=Motion(rotation=Rotation.from_rpm(40)),
                          settle=0.03), 0.06, 0.01),
    HardCase("hexagon_vertices", "a hexagonal barrel with lifter bars: balls hit its corners and the bars' tips "
             "(vertex contacts, R* = r)",
             lambda: drum("hexagon_vertices", radius=0.04, shape="polygon", sides=6, count=25, material="plastic_media",
                          wall="rubber_liner", lifters=(Lifter(0.008, angle=0.5236, count=3, width=0.006),),
                          motion=Motion(rotation=Rotation.from_rpm(90)), settle=0.03), 0.1, 0.01),
    HardCase("touching_start", "balls started exactly touching the wall and each other (overlap 0 at t = 0)",
             _touching, 0.08, 0.01, overlap=STIFF),
    HardCase("soft_E_1e5", "E = 1e5 Pa (a gel): Hertz overlaps past a quarter radius under the bed's weight; hertz "
             "must stop and say 'stiffer material'; pymunk, which ignores stiffness, must say it matters",
             lambda: drum("soft_E_1e5", count=30, material=_material("glass", youngs_modulus=1e5),
                          wall=_material("steel", youngs_modulus=1e5), motion=Motion(rotation=Rotation.from_rpm(30))),
             0.05, 0.01, stops={"hertz": r"stiffer material"}, warns={"pymunk": r"ignores the contacts' stiffness"}),
    HardCase("stiff_E_1e11", "E = 1e11 Pa balls and wall: the shortest contact times, the smallest step",
             lambda: drum("stiff_E_1e11", count=15, material=_material("plastic_media", youngs_modulus=1e11),
                          wall=_material("steel", youngs_modulus=1e11), motion=Motion(rotation=Rotation.from_rpm(30)),
                          settle=0.02), 0.04, 0.01, overlap=STIFF),
    HardCase("drum_1cm", "a 1 cm drum (R = 5 mm) of 0.6 mm balls: small lengths, short contacts",
             lambda: drum("drum_1cm", radius=0.005, ball=0.0006, count=10, material="plastic_media", settle=0.02,
                          motion=Motion(rotation=Rotation.from_rpm(120))), 0.04, 0.005),
    HardCase("elastic_still", "e = 1, mu = 0, a still chamber: no dissipation and no work, so the energy must not grow",
             _elastic_still, 0.1, 0.01),
    HardCase("elastic_turning", "e = 1, mu = 0 in a smooth turning drum: its wall does no work on frictionless "
             "balls, so the energy must not grow (pymunk's impulse solver makes some: the monitor's energy check)",
             _elastic_turning, 0.5, 0.01, slow=True),
    HardCase("drum_1m", "a 1 m drum (R = 0.5 m) of 1 cm balls: falls across the drum at 4.4 m/s",
             lambda: drum("drum_1m", radius=0.5, ball=0.01, count=300, material="ceramic_media", wall="rubber_liner",
                          motion=_froude(0.05, 0.5), lifters=(Lifter(0.02, count=12),), settle=0.3), 0.5, 0.02,
             slow=True),
    HardCase("froude_16_long", "Fr = 16 from rest, 1 s: the centrifuged bed held against the wall for many turns",
             lambda: drum("froude_16_long", count=60, material="plastic_media", wall="rubber_liner",
                          motion=_froude(16.0, 0.04), lifters=(Lifter(0.004, count=8),)), 1.0, 0.01, slow=True),
    HardCase("balls_20000", "20 000 balls: the neighbour lists, the buffers and the health monitor at scale",
             lambda: drum("balls_20000", radius=0.45, ball=RadiusDistribution.uniform(0.0018, 0.0022), count=20000,
                          material="plastic_media", wall="rubber_liner", motion=_froude(0.01, 0.45),
                          lifters=(Lifter(0.004, count=16),), settle=0.01), 0.01, 0.005, slow=True),
)

CASES = {c.name: c for c in HARD_CASES}


@dataclass
class HardCaseResult:
    """What a hard case did on a backend (SI; overlaps and energies relative, see the module)."""

    case: str
    backend: str
    outcome: str  # "healthy", "stopped", "warned", or "FAILED: why"
    max_overlap: float = math.nan  # largest overlap / radius at any frame, or the backend's running max
    energy_error: float = math.nan  # largest energy made from nothing / energy scale
    wall_time: float = math.nan  # s
    frames: int = 0
    message: str = ""

    @property
    def ok(self) -> bool:
        return not self.outcome.startswith("FAILED")


def run_hard_case(case: HardCase | str, backend: str, **kw) -> HardCaseResult:
    """Run ``case`` on ``backend`` and judge it (see the module docstring)."""
    import drumsim

    case = CASES[case] if isinstance(case, str) else case
    scene = case.build()
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            r = drumsim.run(scene, backend=backend, duration=case.duration, frame_dt=case.frame_dt, progress=False,
                            options=case.options.get(backend), **kw)
            error = None
        except HealthError as exc:
            r, error = getattr(exc, "partial_result", None), exc
    wall = time.perf_counter() - t0
    out = HardCaseResult(case.name, backend, "healthy", wall_time=wall, frames=r.n_frames if r is not None else 0)
    if r is not None and r.n_frames:
        out.max_overlap, out.energy_error = measured_overlap(r), measured_energy_error(r)
    said = " | ".join(str(w.message) for w in caught)
    if backend in case.warns:
        if re.search(case.warns[backend], said):
            out.outcome, out.message = "warned", said
        else:
            out.outcome = f"FAILED: no warning matching {case.warns[backend]!r} (warnings: {said or 'none'})"
            return out
    if backend in case.stops:
        if error is None:
            out.outcome = f"FAILED: ran to the end; expected a stop matching {case.stops[backend]!r}"
        elif not re.search(case.stops[backend], str(error)):
            out.outcome = f"FAILED: stopped, but the message does not match {case.stops[backend]!r}: {error}"
        else:
            out.outcome, out.message = "stopped", str(error)
        return out
    if error is not None:
        out.outcome, out.message = f"FAILED: stopped: {error}", str(error)
        return out
    out.outcome = judge(r, case.overlap, case.energy) or out.outcome
    return out


def judge(r, overlap: float, energy: float) -> str:
    """'' if the result ``r`` is healthy within the tolerances, else 'FAILED: why'."""
    from .geometry import to_body_frame
    from .initial import scene_geometry

    for name in ("positions", "velocities", "spins", "kinetic_energy_translational", "potential_energy"):
        a = getattr(r, name)
        if a is not None and not np.isfinite(a).all():
            return f"FAILED: {name} not finite"
    geom = scene_geometry(r.scene)
    for k in range(r.n_frames):
        inside = geom.inside(to_body_frame(r.positions[k], r.chamber_angle[k], r.chamber_offset[k]))
        if not inside.all():
            return f"FAILED: balls {np.flatnonzero(~inside)[:5].tolist()} outside the chamber at t = {r.times[k]:.4g} s"
    o = measured_overlap(r)
    if o > overlap:
        return f"FAILED: largest overlap {o:.3g} of the radius > {overlap}"
    e = measured_energy_error(r)
    if e > energy:
        return f"FAILED: energy budget: {e:.3g} of the energy scale made from nothing > {energy}"
    return ""


def measured_overlap(r) -> float:
    """Largest overlap / radius over the result's frames (ball pairs by brute force over the smaller
    radius, balls and surfaces by the geometry), or the backend's own running largest if it kept one."""
    from .geometry import to_body_frame
    from .initial import scene_geometry

    if "contact" not in r.scene.effects or r.positions is None:
        return 0.0
    geom = scene_geometry(r.scene)
    radii = r.radii
    worst = 0.0
    rmin = np.minimum(radii[:, None], radii[None, :])
    for k in range(r.n_frames):
        x = r.positions[k]
        if len(radii) > 1 and len(radii) <= 3000:
            d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
            np.fill_diagonal(d, np.inf)
            worst = max(worst, float(np.max((radii[:, None] + radii[None, :] - d) / rmin)))
        dist, _ = geom.nearest(to_body_frame(x, r.chamber_angle[k], r.chamber_offset[k]))
        worst = max(worst, float(np.max((radii - dist) / radii)))
    running = r.meta.get("max_overlap_ratio")
    return max(worst, float(running)) if running is not None else worst


def measured_energy_error(r) -> float:
    """Largest energy made from nothing over the run, as a fraction of the energy scale: the largest
    fall of the dissipated energy below its running maximum (dissipation cannot run backwards)
    over M g_eff L + the largest kinetic energy (:func:`drumsim.health.energy_scale`)."""
    from .health import energy_scale

    d = r.dissipated_energy
    if not np.isfinite(d).any():
        return math.nan
    d = np.where(np.isfinite(d), d, -np.inf)
    drop = float(np.max(np.maximum.accumulate(d) - d))
    ke = r.kinetic_energy_translational + r.kinetic_energy_rotational
    scale = energy_scale(r.scene, r.masses) + float(np.nanmax(ke))
    return drop / scale


def table(results: list[HardCaseResult]) -> str:
    """The markdown table ``comparisons/hard_cases.py`` prints."""
    rows = ["| case | backend | outcome | largest overlap / r | energy made / scale | wall time [s] | frames |",
            "|---|---|---|---|---|---|---|"]
    for x in results:
        rows.append(f"| {x.case} | {x.backend} | {x.outcome[:60]} | {x.max_overlap:.3g} | {x.energy_error:.3g} | "
                    f"{x.wall_time:.1f} | {x.frames} |")
    return "\n".join(rows)


__all__ = ["HardCase", "HARD_CASES", "CASES", "HardCaseResult", "run_hard_case", "judge", "measured_overlap",
           "measured_energy_error", "table", "drum"]
