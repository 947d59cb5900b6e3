"""How the chamber moves: analytic pose and velocities at any time.

The chamber is a rigid body. Its material point with body-frame position ``p`` is, in the lab
frame, at ``offset(t) + R(angle(t)) p``; its velocity is ``velocity(t) + omega(t) x (x - offset(t))``.
Angles in radians, counter-clockwise positive; frequencies in Hz; SI elsewhere.

A :class:`Motion` is a sum of a :class:`Rotation` (steady, with an optional linear spin-up ramp),
any number of :class:`Oscillation` (angular rocking) and :class:`Vibration` (translation), and at
most one :class:`Revolution` (the chamber's centre carried round a turret axis: a planetary barrel).
Backends read a motion only through :class:`Motion`'s pose and velocity methods and its ``peak_*``
bounds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import units
from .errors import SceneError, check_field_types
from .ranges import check_range
from .units import Stated

STANDARD_GRAVITY = 9.80665  # m/s^2


def _ramped_angle(omega: float, ramp_time: float, t):
    """Angle [rad] turned by t [s] at a rate rising linearly from 0 to ``omega`` over
    ``ramp_time`` (0: full speed at once); 0 before t = 0."""
    t = np.maximum(t, 0.0)
    if ramp_time == 0.0:
        return omega * t
    return np.where(t < ramp_time, 0.5 * omega * t * t / ramp_time, omega * (t - 0.5 * ramp_time))


def _ramped_rate(omega: float, ramp_time: float, t):
    """d/dt of :func:`_ramped_angle` [rad/s]: 0 before t = 0, where the angle is held at 0."""
    t = np.asarray(t, dtype=float)
    if ramp_time == 0.0:
        return np.where(t < 0.0, 0.0, omega)[()]
    return (omega * np.clip(t / ramp_time, 0.0, 1.0))[()]


#: The keys a rotation speed may be stated in besides omega (see drumsim.units).
ROTATION_SPEED_KEYS = ("rpm", "froude", "critical_fraction", "critical_percent")


@dataclass(frozen=True)
class Rotation:
    """Steady rotation at ``omega`` [rad/s], reached by a linear ramp over ``ramp_time`` [s].

    ``stated`` remembers the unit the speed was given in (``(("omega", "rpm", 30.0),)``), so that
    a scene saves it back as given; it takes no part in equality. The constructors ``from_rpm``,
    ``from_froude``, ``from_critical_fraction`` and ``from_critical_percent`` fill it in.
    """

    omega: float = 0.0  # rad/s, counter-clockwise positive
    ramp_time: float = 0.0  # s; 0 = starts at full speed
    stated: Stated = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        check_field_types(self, "motion.rotation")
        if not math.isfinite(self.omega):
            raise SceneError(f"motion.rotation: omega {self.omega} rad/s must be finite")
        if not (self.ramp_time >= 0.0):
            raise SceneError(f"motion.rotation: ramp_time {self.ramp_time} s must be >= 0")
        object.__setattr__(self, "stated", units.check_stated(self.stated, "motion.rotation",
                                                              {"omega": ROTATION_SPEED_KEYS}))
        given = units.stated(self, "omega")
        check_range(self.omega, "angular speed", "motion.rotation",
                    "omega" if given is None else f"omega (from {given[0]} = {given[1]!r}):")
        check_range(self.ramp_time, "time", "motion.rotation", "ramp_time")

    @classmethod
    def from_rpm(cls, rpm: float, ramp_time: float = 0.0) -> "Rotation":
        return cls(omega=units.omega_from_rpm(rpm), ramp_time=ramp_time, stated=(("omega", "rpm", rpm),))

    @classmethod
    def from_froude(cls, froude: float, radius: float, g: float = STANDARD_GRAVITY,
                    ramp_time: float = 0.0) -> "Rotation":
        """Fr = omega^2 R / g; Fr = 1 is the speed at which a point on the wall is held at the top."""
        return cls(omega=units.omega_from_froude(froude, radius, g), ramp_time=ramp_time,
                   stated=(("omega", "froude", froude),))

    @classmethod
    def from_critical_fraction(cls, fraction: float, radius: float, g: float = STANDARD_GRAVITY,
                               ramp_time: float = 0.0) -> "Rotation":
        """``fraction`` of sqrt(g/R), a point ball's critical speed (``fraction``^2 = Fr). For the
        mill convention, with the ball's size, use :meth:`from_critical_percent`."""
        if fraction < 0:
            raise SceneError(f"motion.rotation: critical_fraction {fraction} must be >= 0")
        return cls(omega=fraction * units.critical_speed(radius, g), ramp_time=ramp_time,
                   stated=(("omega", "critical_fraction", fraction),))

    @classmethod
    def from_critical_percent(cls, percent: float, radius: float, ball_radius: float,
                              g: float = STANDARD_GRAVITY, ramp_time: float = 0.0) -> "Rotation":
        """``percent`` % of the critical speed sqrt(g / (R - r)) of balls of radius r [m]
        (:func:`drumsim.units.critical_speed`: the tumbling-mill convention)."""
        if percent < 0:
            raise SceneError(f"motion.rotation: critical_percent {percent} must be >= 0")
        return cls(omega=percent / 100.0 * units.critical_speed(radius, g, ball_radius), ramp_time=ramp_time,
                   stated=(("omega", "critical_percent", percent),))

    def angle(self, t):
        return _ramped_angle(self.omega, self.ramp_time, t)

    def angular_velocity(self, t):
        return _ramped_rate(self.omega, self.ramp_time, t)


@dataclass(frozen=True)
class Oscillation:
    """Angular rocking: angle = amplitude sin(2 pi frequency t + phase) [rad]."""

    amplitude: float  # rad
    frequency: float  # Hz
    phase: float = 0.0  # rad

    def __post_init__(self) -> None:
        check_field_types(self, "motion.oscillation")
        if not (self.frequency > 0):
            raise SceneError(f"motion.oscillation: frequency {self.frequency} Hz must be > 0")
        if not math.isfinite(self.amplitude):
            raise SceneError(f"motion.oscillation: amplitude {self.amplitude} rad must be finite")
        check_range(self.amplitude, "rocking amplitude", "motion.oscillation", "amplitude")
        check_range(self.frequency, "frequency", "motion.oscillation", "frequency")
        check_range(self.phase, "angle", "motion.oscillation", "phase")

    def angle(self, t):
        return self.amplitude * np.sin(2 * math.pi * self.frequency * t + self.phase)

    def angular_velocity(self, t):
        w = 2 * math.pi * self.frequency
        return self.amplitude * w * np.cos(w * t + self.phase)


@dataclass(frozen=True)
class Vibration:
    """Translation: offset = amplitude sin(2 pi frequency t + phase) [m], amplitude a 2-vector."""

    amplitude: tuple[float, float]  # m
    frequency: float  # Hz
    phase: float = 0.0  # rad
    stated: Stated = field(default=(), compare=False, repr=False)  # e.g. (("amplitude", "gamma", (5.0, (0, 1))),)

    @classmethod
    def from_gamma(cls, gamma: float, frequency: float, direction: tuple[float, float] = (0.0, 1.0),
                   g: float = STANDARD_GRAVITY, phase: float = 0.0) -> "Vibration":
        """A vibration of peak acceleration ``gamma`` g (Gamma = A omega^2 / g) along ``direction``."""
        return cls(_amplitude_from_gamma(gamma, frequency, direction, g), frequency, phase,
                   stated=(("amplitude", "gamma", (gamma, tuple(direction))),))

    def __post_init__(self) -> None:
        object.__setattr__(self, "stated", units.check_stated(self.stated, "motion.vibration",
                                                              {"amplitude": ("gamma",)}))
        try:
            amplitude = tuple(float(a) for a in self.amplitude)
        except (TypeError, ValueError):
            raise SceneError(f"motion.vibration: amplitude {self.amplitude!r} must be [ax, ay] in m") from None
        if len(amplitude) != 2 or not all(math.isfinite(a) for a in amplitude):
            raise SceneError(f"motion.vibration: amplitude {self.amplitude!r} must be [ax, ay] in m, finite")
        object.__setattr__(self, "amplitude", amplitude)
        check_field_types(self, "motion.vibration")
        if not (self.frequency > 0):
            raise SceneError(f"motion.vibration: frequency {self.frequency} Hz must be > 0")
        for a in self.amplitude:
            check_range(a, "vibration amplitude", "motion.vibration", "amplitude")
        check_range(self.frequency, "frequency", "motion.vibration", "frequency")
        check_range(self.phase, "angle", "motion.vibration", "phase")

    def offset(self, t):
        s = np.sin(2 * math.pi * self.frequency * np.asarray(t, dtype=float) + self.phase)
        return s[..., None] * np.asarray(self.amplitude)

    def velocity(self, t):
        w = 2 * math.pi * self.frequency
        c = np.cos(w * np.asarray(t, dtype=float) + self.phase)
        return (w * c)[..., None] * np.asarray(self.amplitude)

    @property
    def peak_speed(self) -> float:
        """A omega [m/s]."""
        return math.hypot(*self.amplitude) * 2 * math.pi * self.frequency


def _amplitude_from_gamma(gamma: float, frequency: float, direction, g: float) -> tuple[float, float]:
    """[ax, ay] [m] of peak acceleration gamma g along ``direction`` (any length, not zero)."""
    try:
        dx, dy = (float(v) for v in direction)
    except (TypeError, ValueError):
        raise SceneError(f"motion.vibration: direction {direction!r} must be [x, y]") from None
    norm = math.hypot(dx, dy)
    if not (norm > 0 and math.isfinite(norm)):
        raise SceneError(f"motion.vibration: direction {direction!r} must be a finite, non-zero [x, y]")
    if not (frequency > 0):
        raise SceneError(f"motion.vibration: frequency {frequency} Hz must be > 0")
    a = units.amplitude_from_gamma(gamma, frequency, g)
    return (a * dx / norm, a * dy / norm)


@dataclass(frozen=True)
class Revolution:
    """The chamber's centre carried round a turret: a planetary (centrifugal) barrel.

    Frames and senses (lab frame, counter-clockwise positive, the turret axis at the lab origin):
    the turret turns at ``omega`` Omega [rad/s] (after a linear ramp over ``ramp_time`` [s]); the
    chamber's centre rides on it at ``radius`` a [m], at polar angle ``phase`` + theta(t), theta the
    turret's angle turned since t = 0. The chamber turns **relative to the turret arm** ``ratio`` k
    times per turret turn: k < 0 counter-rotates (the usual centrifugal barrel: "the barrels rotate
    in the opposite direction of the turret", Hammond Roto-Finish, RCB centrifugal barrel; Ceramed
    Engineers, "the barrels rotate a given ratio in the opposite direction"), k = 0 is a chamber
    fixed to the turret, k = -1 one that keeps its orientation in the lab (translates on a circle).
    Hence its lab angular velocity is (1 + k) Omega.

    What the load feels: in the frame that moves with the chamber's centre without turning, the
    centre's acceleration gives a uniform field Omega^2 a along the arm, outward from the turret
    axis, turning with the turret, plus gravity when the turret axis is horizontal. Relative to
    that field the chamber turns at k Omega: a planetary barrel is a drum turning at k Omega in a
    gravity of about Omega^2 a (Omega^2 a / g is the "G" makers quote). Stating k relative to the
    arm is what a gear train fixes (a planet gear's turns on its carrier) and makes |k| the load's
    tumbling rate per turret turn.
    """

    radius: float  # m, a: turret axis to chamber centre
    omega: float  # rad/s, Omega: the turret's speed, counter-clockwise positive
    ratio: float = 0.0  # k: chamber turns relative to the turret arm per turret turn
    phase: float = 0.0  # rad, polar angle of the chamber centre at t = 0
    ramp_time: float = 0.0  # s, the turret's linear spin-up
    stated: Stated = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        check_field_types(self, "motion.revolution")
        if not self.radius > 0:
            raise SceneError(f"motion.revolution: radius {self.radius} m must be > 0")
        if not self.ramp_time >= 0:
            raise SceneError(f"motion.revolution: ramp_time {self.ramp_time} s must be >= 0")
        check_range(self.radius, "turret radius", "motion.revolution", "radius")
        check_range(self.omega, "angular speed", "motion.revolution", "omega")
        check_range(self.ratio, "turret ratio", "motion.revolution", "ratio")
        check_range(self.phase, "angle", "motion.revolution", "phase")
        check_range(self.ramp_time, "time", "motion.revolution", "ramp_time")
        object.__setattr__(self, "stated", units.check_stated(self.stated, "motion.revolution",
                                                              {"omega": ("rpm",)}))

    @classmethod
    def from_rpm(cls, radius: float, rpm: float, ratio: float = 0.0, phase: float = 0.0,
                 ramp_time: float = 0.0) -> "Revolution":
        return cls(radius, units.omega_from_rpm(rpm), ratio, phase, ramp_time, stated=(("omega", "rpm", rpm),))

    def turret_angle(self, t):
        """theta(t) [rad], the turret's turn since t = 0."""
        return _ramped_angle(self.omega, self.ramp_time, t)

    def turret_rate(self, t):
        """d theta / dt [rad/s]."""
        return _ramped_rate(self.omega, self.ramp_time, t)

    def angle(self, t):
        """The chamber's lab angle from the revolution, (1 + k) theta [rad]."""
        return (1.0 + self.ratio) * self.turret_angle(t)

    def angular_velocity(self, t):
        return (1.0 + self.ratio) * self.turret_rate(t)

    def offset(self, t):
        """(2,) or (T, 2) [m], the chamber centre a (cos, sin)(phase + theta)."""
        phi = self.phase + self.turret_angle(np.asarray(t, dtype=float))
        return self.radius * np.stack([np.cos(phi), np.sin(phi)], axis=-1)

    def velocity(self, t):
        """(2,) or (T, 2) [m/s], a theta' (-sin, cos)(phase + theta)."""
        t = np.asarray(t, dtype=float)
        phi = self.phase + self.turret_angle(t)
        v = self.radius * self.turret_rate(t)
        return np.stack([-v * np.sin(phi), v * np.cos(phi)], axis=-1)

    @property
    def centrifugal_acceleration(self) -> float:
        """Omega^2 a [m/s^2] at full speed."""
        return self.omega * self.omega * self.radius


@dataclass(frozen=True)
class Motion:
    """Sum of a rotation, rockings, vibrations and a revolution. ``Motion()`` is a chamber at rest."""

    rotation: Rotation = field(default_factory=Rotation)
    oscillations: tuple[Oscillation, ...] = ()
    vibrations: tuple[Vibration, ...] = ()
    revolution: Revolution | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "oscillations", tuple(self.oscillations))
        object.__setattr__(self, "vibrations", tuple(self.vibrations))
        if self.revolution is not None and not isinstance(self.revolution, Revolution):
            raise SceneError(f"motion.revolution: {self.revolution!r} must be a Revolution")

    # Each takes a time t [s], a float or an array (T,), and returns the same shape ((T, 2) for
    # vectors), so that a backend can evaluate a whole chunk of steps at once.

    def angle(self, t):
        """Chamber angle [rad] at time t [s]."""
        out = self.rotation.angle(t) + sum(o.angle(t) for o in self.oscillations)
        return out + self.revolution.angle(t) if self.revolution is not None else out

    def angular_velocity(self, t):
        """Chamber angular velocity [rad/s] at time t [s]."""
        out = self.rotation.angular_velocity(t) + sum(o.angular_velocity(t) for o in self.oscillations)
        return out + self.revolution.angular_velocity(t) if self.revolution is not None else out

    def offset(self, t):
        """Translation of the chamber centre, (2,) or (T, 2) [m], at time t [s]."""
        out = np.zeros(np.shape(t) + (2,))
        for v in self.vibrations:
            out = out + v.offset(t)
        return out + self.revolution.offset(t) if self.revolution is not None else out

    def velocity(self, t):
        """Velocity of the chamber centre, (2,) or (T, 2) [m/s], at time t [s]."""
        out = np.zeros(np.shape(t) + (2,))
        for v in self.vibrations:
            out = out + v.velocity(t)
        return out + self.revolution.velocity(t) if self.revolution is not None else out

    def peak_angular_speed(self) -> float:
        """An upper bound of |omega(t)| [rad/s] over all t."""
        rev = abs((1.0 + self.revolution.ratio) * self.revolution.omega) if self.revolution is not None else 0.0
        return abs(self.rotation.omega) + rev + sum(
            abs(o.amplitude) * 2 * math.pi * o.frequency for o in self.oscillations)

    def peak_translation_speed(self) -> float:
        """An upper bound of |velocity(t)| [m/s] over all t."""
        rev = abs(self.revolution.omega) * self.revolution.radius if self.revolution is not None else 0.0
        return sum(v.peak_speed for v in self.vibrations) + rev

    def peak_translation(self) -> float:
        """An upper bound of |offset(t)| [m]."""
        rev = self.revolution.radius if self.revolution is not None else 0.0
        return sum(math.hypot(*v.amplitude) for v in self.vibrations) + rev

    def peak_centripetal_acceleration(self) -> float:
        """The steady field [m/s^2] the chamber's centre imposes on the load, Omega^2 a of a
        revolution (0 without). A vibration's acceleration alternates within a period and moves
        balls by its peak speed, which :meth:`peak_translation_speed` counts; a revolution's
        points one way for a whole turn, so a ball can fall across the chamber in it."""
        return self.revolution.centrifugal_acceleration if self.revolution is not None else 0.0

    @property
    def translates(self) -> bool:
        """Whether the chamber's centre moves (vibration or revolution)."""
        return bool(self.vibrations) or (self.revolution is not None and self.revolution.omega != 0.0)

    @property
    def ramp_time(self) -> float:
        """s, the longest spin-up of the rotation and the revolution."""
        return max(self.rotation.ramp_time, self.revolution.ramp_time if self.revolution is not None else 0.0)

    @property
    def is_static(self) -> bool:
        return (self.rotation.omega == 0.0 and not self.oscillations and not self.vibrations
                and (self.revolution is None or self.revolution.omega == 0.0))
