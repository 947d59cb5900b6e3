"""What a backend is: it turns a scene into frames, and knows nothing of metrics.

A backend class declares what it takes and what it gives, as ASE's calculators do:
``supported_effects`` (the physics it can simulate), ``options`` (its knobs) and ``provides``
(the outputs of :data:`OUTPUTS` it gives beyond the frame every backend gives). :func:`drumsim.run`
refuses, before the first step, a scene that calls for an effect it lacks and a recorder that needs
an output it does not provide; a frame value it does not provide is NaN, never a made-up 0.
Backend modules import their heavy dependencies (numba, pymunk) only when a backend is
*constructed*, so reading a class's declarations is cheap. :func:`drumsim.testing.check_backend`
is the contract a backend must pass.

The run loop drives a backend like this::

    backend = Backend(scene, balls, dt=dt, options=options)   # may raise TimeStepError
    backend.request(outputs the recorders read)
    backend.settle(scene.initial.settle_duration)             # chamber at rest, then t := 0
    for t in frame_times:
        backend.advance(t)                                     # step until time >= t
        frame = backend.frame()
        impacts = backend.take_impacts()                       # if it provides 'impacts'
        ... the recorders keep what they need of both
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from ..errors import BackendError
from ..initial import InitialBalls, scene_geometry
from ..result import Impacts
from ..scene import Scene


@dataclass(frozen=True)
class BackendOption:
    """One knob of a backend: its default, what it trades, and a check of a given value."""

    default: Any
    doc: str
    check: Callable[[Any], bool] = lambda v: True
    allowed: str = ""  # the allowed range, for the error message

    def validate(self, name: str, backend: str, value: Any) -> Any:
        if not self.check(value):
            raise BackendError(f"backend '{backend}': option {name} = {value!r} is out of range "
                               f"(allowed: {self.allowed or 'see the backend options'})")
        return value


def in_range(lo: float, hi: float, lo_open: bool = True) -> Callable[[Any], bool]:
    """A check for :class:`BackendOption`: a real number in (lo, hi] (or [lo, hi])."""
    def check(v: Any) -> bool:
        return (isinstance(v, (int, float)) and not isinstance(v, bool)
                and (lo < v if lo_open else lo <= v) and v <= hi)
    return check


def whole_number(lo: int, hi: int) -> Callable[[Any], bool]:
    """A check for :class:`BackendOption`: a whole number in [lo, hi]."""
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


#: Outputs a backend may provide beyond the frame every backend gives (time, positions,
#: velocities, angles, spins, the chamber's pose and velocities): name -> what it is.
OUTPUTS: dict[str, str] = {
    "elastic_energy": "Frame.elastic_energy: the energy stored in contacts [J] (NaN if not provided)",
    "chamber_work": "Frame.chamber_work: the cumulative work of the chamber on the balls [J] (NaN if not)",
    "chamber_torque": "Frame.chamber_angular_impulse: the cumulative angular impulse of the balls on "
                      "the chamber [N m s] (NaN if not)",
    "impacts": "take_impacts(): every contact as it begins, with its normal closing speed",
    "checkpoint": "state() and restore(): continue a run exactly where it stopped",
    "effect_work": "Frame.effect_work: the cumulative work of the drag, electrostatic and magnetic forces on the "
                   "balls [J] (NaN without those effects, or if not provided)",
    "parts": "Frame.parts (rigid parts' poses and velocities) and take_part_contacts(): the part contacts "
             "begun and the impulse and sliding work binned along each part's perimeter",
}


@dataclass
class PartFrame:
    """The rigid parts at one instant (P parts, scene order), lab frame, SI; and, filled in by the
    run loop from ``take_part_contacts()``, what they met since the last frame."""

    positions: np.ndarray  # (P, 2) [m], centroids
    angles: np.ndarray  # (P,) [rad]
    velocities: np.ndarray  # (P, 2) [m/s]
    spins: np.ndarray  # (P,) [rad/s]
    contacts: Any = None  # drumsim.result.PartContacts begun since the last frame
    cells: np.ndarray | None = None  # (3, C, 2): per class and cell, normal impulse [N s], sliding work [J]


@dataclass
class Frame:
    """The state at one instant, lab frame, SI. Arrays are copies the backend will not touch.
    The last four are outputs a backend may not provide (see :data:`OUTPUTS`): then NaN."""

    time: float  # s
    positions: np.ndarray  # (N, 2) [m]
    velocities: np.ndarray  # (N, 2) [m/s]
    angles: np.ndarray  # (N,) [rad]
    spins: np.ndarray  # (N,) [rad/s]
    chamber_angle: float  # rad
    chamber_offset: np.ndarray  # (2,) [m]
    chamber_angular_velocity: float  # rad/s
    chamber_velocity: np.ndarray  # (2,) [m/s]
    elastic_energy: float = math.nan  # J, stored in contacts now
    chamber_work: float = math.nan  # J, done by the chamber on the balls since t = 0
    chamber_angular_impulse: float = math.nan  # N m s, time integral since t = 0 of the balls' torque on the chamber
    effect_work: float = math.nan  # J, done by the fluid and the fields (drag, electrostatic, magnetic) since t = 0
    parts: PartFrame | None = None  # rigid parts (a backend that provides 'parts', a scene with parts)


class Backend(ABC):
    """Base of every backend. Subclasses set the class variables and implement the methods."""

    #: registry name, e.g. 'hertz'
    name: ClassVar[str] = ""
    #: effects (see drumsim.effects.EFFECTS) this backend can simulate
    supported_effects: ClassVar[frozenset[str]] = frozenset()
    #: knobs, name -> BackendOption
    options: ClassVar[dict[str, BackendOption]] = {}
    #: outputs (see OUTPUTS) this backend provides beyond the frame every backend gives
    provides: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, scene: Scene, balls: InitialBalls, *, dt: float | None = None,
                 options: dict[str, Any] | None = None) -> None:
        self.scene = scene
        self.balls = balls
        self.option_values = self.resolve_options(options)
        self.requested: frozenset[str] = self.provides  # until the run says otherwise (request)

    @classmethod
    def resolve_options(cls, options: dict[str, Any] | None) -> dict[str, Any]:
        """Defaults overridden by ``options``; unknown names and bad values are refused."""
        options = dict(options or {})
        unknown = set(options) - set(cls.options)
        if unknown:
            raise BackendError(f"backend '{cls.name}': unknown option(s) {', '.join(sorted(unknown))} "
                               f"(options: {', '.join(cls.options) or 'none'})")
        return {k: o.validate(k, cls.name, options.get(k, o.default)) for k, o in cls.options.items()}

    @property
    @abstractmethod
    def dt(self) -> float:
        """The time step [s] in use."""

    @property
    @abstractmethod
    def time(self) -> float:
        """Simulated time [s]; 0 when settling ends."""

    @property
    @abstractmethod
    def steps(self) -> int:
        """Steps taken since t = 0."""

    @abstractmethod
    def settle(self, duration: float) -> None:
        """Run ``duration`` [s] with the chamber held at its t = 0 pose, then set time to 0 and
        forget the work, impulse and impacts of settling."""

    @abstractmethod
    def advance(self, t_end: float) -> None:
        """Step until ``time`` >= ``t_end`` (to within a step)."""

    @abstractmethod
    def frame(self) -> Frame:
        """The state now."""

    def take_impacts(self) -> Impacts:
        """Contacts begun since the last call (or since t = 0); only if ``'impacts'`` is provided."""
        raise NotImplementedError(f"backend '{self.name}' does not provide impacts")

    def take_part_contacts(self) -> tuple[Any, np.ndarray]:
        """(PartContacts begun, cells (3, C, 2) of normal impulse [N s] and sliding work [J]) since the
        last call; only if ``'parts'`` is provided."""
        raise NotImplementedError(f"backend '{self.name}' does not provide parts")

    def request(self, outputs: frozenset[str]) -> None:
        """Told once, before settling: the outputs of ``provides`` that the run's recorders read. A
        backend may skip the work of the others (the run still drains ``take_impacts`` every frame
        if it provides impacts, so that its buffer stays bounded)."""
        self.requested = frozenset(outputs)

    def meta(self) -> dict[str, Any]:
        """Backend-specific values worth keeping with a result (chosen step, knobs, counts)."""
        return {"options": dict(self.option_values)}

    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to continue this run exactly; arrays only. Only if ``'checkpoint'``
        is provided."""
        raise NotImplementedError(f"backend '{self.name}' cannot checkpoint its state")

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Continue from a :meth:`state` (only if ``'checkpoint'`` is provided)."""
        raise NotImplementedError(f"backend '{self.name}' cannot restore a checkpoint")


def expected_impact_speed(scene: Scene, balls: InitialBalls) -> float:
    """The highest ball speed [m/s] a scene is expected to reach, for choosing time steps.

    A fall across the chamber (its diameter; for open walls the extent of walls and balls) under
    gravity plus the steady field of a revolving chamber (a planetary barrel's Omega^2 a)
    + the wall's peak speed (peak omega times the reach, plus the centre's peak speed: a
    vibration's A omega, a turret's Omega a) + the balls' initial speeds (including spin times
    radius) + what electrostatic and magnetic forces can give (:func:`drumsim.fields.expected_speed`).
    At least 0.1 m/s: a chamber at rest still has balls that touch.
    """
    from ..fields import expected_speed

    geom = scene_geometry(scene)
    g = math.hypot(*scene.gravity) if "gravity" in scene.effects else 0.0
    g += scene.motion.peak_centripetal_acceleration()
    if geom.closed:
        height, reach = 2.0 * scene.chamber.radius, scene.chamber.radius
    else:
        pts = [balls.positions]
        if len(geom.segments):
            pts.append(geom.segments.reshape(-1, 2))
        if len(geom.convex):
            pts.append(geom.convex[:, :2])
        pts += [np.array([p.position]) for p in scene.parts]
        pts = np.concatenate(pts)
        height = float(np.ptp(pts[:, 1]) + np.ptp(pts[:, 0])) + (2 * float(balls.radii.max()) if balls.n else 0.0)
        reach = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
    m = scene.motion
    v0 = float(np.max(np.hypot(balls.velocities[:, 0], balls.velocities[:, 1])
                      + np.abs(balls.spins) * balls.radii)) if balls.n else 0.0
    v = v0 + math.sqrt(2.0 * g * height) + m.peak_angular_speed() * reach + m.peak_translation_speed()
    if balls.n:
        v += expected_speed(scene, balls.radii, balls.masses, balls.species, balls.positions)
    return max(v, 0.1)


def drag_relaxation_time(scene: Scene, balls: InitialBalls, speed: float) -> float:
    """The shortest relaxation time [s] of a ball's velocity under the scene's drag
    (:func:`drumsim.effects.drag.relaxation_time` at ``speed`` [m/s] and at rest; inf without
    drag): explicit steps must stay well below it."""
    from ..effects.drag import DRAG_LAWS, relaxation_time

    if "drag" not in scene.effects or balls.n == 0:
        return math.inf
    f = scene.fluid
    return min(relaxation_time(float(m), float(r), f.density, f.viscosity, speed, DRAG_LAWS[scene.drag.law])
               for m, r in zip(balls.masses, balls.radii))
