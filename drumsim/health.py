"""Run health: a run that has gone wrong stops, loudly, saying what to change.

The run loop (:func:`drumsim.run`) hands every recorded frame to a :class:`HealthMonitor`, for
every backend. It checks, in this order:

* **non-finite values**: positions, velocities, spins, energies;
* **containment**: every ball centre inside the chamber's geometry (its wall, and not inside a part
  or a solid lifter bar: :meth:`~drumsim.geometry.ChamberGeometry.inside`), in the chamber's body
  frame at the frame's pose. A centre outside has left the chamber;
* **largest overlap / radius**: ball-ball (over the smaller radius) and ball-surface, at the frame,
  and the running largest a backend tracks between frames (``max_overlap_ratio``: hertz);
* **energy budget**: kinetic + potential + elastic + dissipated = chamber work (+ the effect work of
  drag, electrostatic and magnetic forces), where dissipated is
  what the budget leaves. Dissipation cannot run backwards, so the dissipated energy may not fall
  below its largest value so far by more than ``energy`` of the run's energy scale
  (M g_eff L + the largest kinetic energy so far; L the chamber's diameter). Energy made from
  nothing is the signature of a step too large for the contacts (explicit integration of a stiff
  spring gains energy every contact) and of impulse solvers that have not converged.

On a breach the monitor raises :class:`HealthError`, which names the ball, the time, what was
exceeded and what to change; the backend is asked for advice from the contact that tripped it
(``health_advice``). The run loop keeps every frame so far (the breaching one included) in
``error.partial_result``; ``meta['health']`` of every result holds the worst figures
(:meth:`HealthMonitor.summary`).

Cost: per frame, a k-d tree over the centres (scipy), the distance of every ball to every surface
and a few sums: O(N log N + N S). At the bundled scenes' frame intervals a frame is thousands of
steps, so the monitor costs well under 1 % of a run (measured in the closing note of issue 17).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import DrumsimError, HealthError
from .geometry import CONTACT_CLASSES, to_body_frame

if TYPE_CHECKING:
    from .backends.base import Backend, Frame
    from .initial import InitialBalls
    from .scene import Scene

#: Largest overlap / radius accepted by default. A settled bed of the bundled media overlaps by
#: ~1e-4 r, a steel part on a rubber liner ~10 % (physical: the liner is soft); a quarter of a
#: radius means contacts are not resolved (impacts outran the step) or the material is far too
#: soft for the load, and the contact model (small-strain Hertz) no longer holds.
OVERLAP_LIMIT = 0.25

#: Largest energy made from nothing accepted by default, as a fraction of the energy scale. A
#: healthy hertz run stays below 1e-3 of it and pymunk's impulse solver at its default 10
#: iterations below ~1e-2 (closing note of issue 17, `comparisons/hard_cases.py`); an unstable step
#: multiplies the energy within a few contacts.
ENERGY_LIMIT = 0.05


@dataclass(frozen=True)
class HealthLimits:
    """What the monitor accepts. ``overlap``: largest overlap / radius (None: the backend's own,
    hertz's ``max_overlap`` option, else :data:`OVERLAP_LIMIT`); ``energy``: largest energy made
    from nothing / the energy scale (:data:`ENERGY_LIMIT`); ``containment``: refuse a ball centre
    outside the chamber. ``drumsim.run(..., health=False)`` records the figures but never stops."""

    overlap: float | None = None
    energy: float = ENERGY_LIMIT
    containment: bool = True
    stop: bool = True

    def __post_init__(self) -> None:
        if self.overlap is not None and not (isinstance(self.overlap, (int, float)) and 0 < self.overlap <= 1):
            raise DrumsimError(f"health: overlap {self.overlap!r} must be in (0, 1] (a fraction of the radius)")
        if not (isinstance(self.energy, (int, float)) and 0 < self.energy <= 10):
            raise DrumsimError(f"health: energy {self.energy!r} must be in (0, 10] (a fraction of the energy scale)")


@dataclass(frozen=True)
class Breach:
    """What the monitor found: kind ('non-finite', 'containment', 'overlap', 'energy'), when [s],
    which ball (None if not one), the other body ('ball', j) or ('ball-wall'/'ball-part', surface
    id), the value and the limit it went past."""

    kind: str
    time: float
    ball: int | None
    value: float
    limit: float
    other: tuple[str, int] | None = None
    position: tuple[float, float] | None = None  # m, lab frame, of the ball
    closing_speed: float = math.nan  # m/s along the contact normal (overlap), >= 0 closing
    detail: str = ""


@dataclass(frozen=True)
class Contact:
    """The contact of largest overlap in a configuration: ball i with ball j (kind 0) or surface j
    (kinds 1, 2); overlap [m], overlap / radius (the smaller radius for two balls), normal (from j
    into i) and closing speed [m/s] (>= 0 when approaching)."""

    i: int
    j: int
    kind: int
    overlap: float
    ratio: float
    normal: tuple[float, float]
    closing_speed: float


def worst_contact(positions: np.ndarray, velocities: np.ndarray | None, radii: np.ndarray, geometry,
                  angle: float, offset: np.ndarray, angular_velocity: float = 0.0,
                  chamber_velocity: np.ndarray | None = None) -> Contact | None:
    """The contact of largest overlap / radius among balls (N, 2) [m] of ``radii`` (N,) and the
    chamber's surfaces at pose (``angle`` [rad], ``offset`` (2,) [m]); None if nothing touches.
    Ball pairs from a k-d tree (scipy), surfaces by :meth:`~drumsim.geometry.ChamberGeometry.nearest`."""
    from scipy.spatial import cKDTree

    n = len(radii)
    best: Contact | None = None
    if n == 0 or not np.isfinite(positions).all():
        return None
    v = np.zeros_like(positions) if velocities is None else velocities
    if n > 1:
        pairs = cKDTree(positions).query_pairs(2.0 * float(radii.max()), output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            d = positions[i] - positions[j]
            dist = np.hypot(d[:, 0], d[:, 1])
            delta = radii[i] + radii[j] - dist
            ratio = delta / np.minimum(radii[i], radii[j])
            k = int(np.argmax(ratio))
            if delta[k] > 0:
                nrm = d[k] / dist[k] if dist[k] > 0 else np.array([0.0, 1.0])
                closing = -float(np.dot(v[i[k]] - v[j[k]], nrm))
                best = Contact(int(i[k]), int(j[k]), 0, float(delta[k]), float(ratio[k]), (float(nrm[0]), float(nrm[1])),
                               closing)
    body = to_body_frame(positions, angle, offset)
    dist, surf = geometry.nearest(body)
    if len(surf) and surf[0] >= 0:
        ratio = (radii - dist) / radii
        k = int(np.argmax(ratio))
        if ratio[k] > 0 and (best is None or ratio[k] > best.ratio):
            # the normal: from the surface into the ball, by a finite difference of the distance
            eps = 1e-6 * float(radii[k])
            p = body[k]
            grad = np.array([geometry.nearest(p + [eps, 0.0])[0][0] - geometry.nearest(p - [eps, 0.0])[0][0],
                             geometry.nearest(p + [0.0, eps])[0][0] - geometry.nearest(p - [0.0, eps])[0][0]])
            nb = grad / max(np.hypot(*grad), 1e-300)
            c, s = math.cos(angle), math.sin(angle)
            nrm = np.array([c * nb[0] - s * nb[1], s * nb[0] + c * nb[1]])
            cv = np.zeros(2) if chamber_velocity is None else np.asarray(chamber_velocity, float)
            rel = positions[k] - offset
            wall_v = cv + angular_velocity * np.array([-rel[1], rel[0]])
            closing = -float(np.dot(v[k] - wall_v, nrm))
            kind = int(geometry.surface_class[surf[k]])
            best = Contact(k, int(surf[k]), kind, float(radii[k] - dist[k]), float(ratio[k]),
                           (float(nrm[0]), float(nrm[1])), closing)
    return best


def energy_scale(scene: "Scene", masses: np.ndarray) -> float:
    """M g_eff L [J]: the load's potential-energy scale (g_eff = |g| + a revolution's Omega^2 a, L
    the chamber's diameter, or 1 m for open walls), at least 1e-300."""
    g = math.hypot(*scene.gravity) if "gravity" in scene.effects else 0.0
    g += scene.motion.peak_centripetal_acceleration()
    length = 2.0 * scene.chamber.radius if scene.chamber.shape != "open" else 1.0
    return max(float(np.sum(masses)) * g * length, 1e-300)


class HealthMonitor:
    """Checks each frame of a run (see the module docstring) and keeps the worst figures."""

    def __init__(self, scene: "Scene", balls: "InitialBalls", backend: "Backend",
                 limits: HealthLimits | None = None) -> None:
        from .initial import scene_geometry

        self.scene, self.backend = scene, backend
        self.limits = limits or HealthLimits()
        own = getattr(backend, "overlap_limit", None)
        self.overlap_limit = self.limits.overlap if self.limits.overlap is not None else (own or OVERLAP_LIMIT)
        self.geometry = scene_geometry(scene)
        self.radii, self.masses, self.inertias = balls.radii, balls.masses, balls.inertias
        self.species = balls.species
        self.contact = "contact" in scene.effects
        self.gravity = np.asarray(scene.gravity, float) if "gravity" in scene.effects else np.zeros(2)
        # free rigid parts are part of the load and of its energy (a fixed one is the chamber's)
        self.part_masses = self.part_inertias = None
        if scene.parts:
            from .parts import scene_parts_arrays

            sp = scene_parts_arrays(scene)
            self.part_masses = np.where(sp.free, sp.mass, 0.0)
            self.part_inertias = np.where(sp.free, sp.inertia, 0.0)
        self.base_scale = energy_scale(scene, balls.masses if self.part_masses is None
                                       else np.concatenate([balls.masses, self.part_masses]))
        self.ke_max = 0.0
        self.e0: float | None = None
        self.d_max = -math.inf
        self.worst: dict[str, Any] = {"max_overlap": 0.0, "max_overlap_frames": 0.0, "max_overlap_at": None, "energy_error": 0.0,
                                      "energy_error_at": None, "escaped": 0, "non_finite": False, "frames": 0}

    def resume(self, previous_health: dict[str, Any] | None, previous) -> None:
        """Continue the figures of a checkpoint (its ``meta['health']`` and its frames)."""
        if previous_health:
            for key in self.worst:
                if key in previous_health:
                    self.worst[key] = previous_health[key]
        if previous is not None and previous.n_frames:
            total = previous.total_energy
            work = previous.chamber_work
            self.e0 = float(total[0])
            fields = previous.effect_work if previous.effect_work is not None else np.full(len(total), math.nan)
            d = np.where(np.isfinite(work), work, 0.0) + np.where(np.isfinite(fields), fields, 0.0) - (total - total[0])
            self.d_max = float(np.nanmax(d)) if np.isfinite(d).any() else -math.inf
            ke = previous.kinetic_energy_translational + previous.kinetic_energy_rotational
            self.ke_max = float(np.nanmax(ke)) if np.isfinite(ke).any() else 0.0

    def check(self, frame: "Frame") -> None:
        """Check one frame; raise :class:`HealthError` on a breach (if ``limits.stop``)."""
        self.worst["frames"] += 1
        for breach in (self._finite(frame), self._containment(frame), self._overlap(frame), self._energy(frame)):
            if breach is not None:
                self.worst["breach"] = breach.kind
                if self.limits.stop:
                    raise HealthError(self.message(breach), breach)
                return

    def record(self, breach: Breach) -> None:
        """Keep a breach found elsewhere (a backend's own guard between frames) in the figures."""
        self.worst["breach"] = breach.kind
        if breach.kind == "overlap" and math.isfinite(breach.value):
            self.worst["max_overlap"] = max(self.worst["max_overlap"], breach.value)
            self.worst["max_overlap_at"] = {"time": breach.time, "ball": breach.ball, "with": breach.other}
        elif breach.kind == "non-finite":
            self.worst["non_finite"] = True

    # -- the checks -------------------------------------------------------------------------

    def _finite(self, f: "Frame") -> Breach | None:
        for name in ("positions", "velocities", "spins"):
            arr = np.asarray(getattr(f, name))
            bad = ~np.isfinite(arr).reshape(len(self.radii), -1).all(axis=1) if len(self.radii) else np.zeros(0, bool)
            if bad.any():
                self.worst["non_finite"] = True
                i = int(np.flatnonzero(bad)[0])
                return Breach("non-finite", float(f.time), i, math.nan, math.nan, detail=name)
        return None

    def _containment(self, f: "Frame") -> Breach | None:
        if not self.geometry.closed and not len(self.geometry.convex) and not len(self.geometry.bars):
            return None
        body = to_body_frame(f.positions, f.chamber_angle, f.chamber_offset)
        out = ~self.geometry.inside(body)
        if out.any():
            self.worst["escaped"] = max(int(self.worst["escaped"]), int(out.sum()))
            if self.limits.containment:
                i = int(np.flatnonzero(out)[0])
                return Breach("containment", float(f.time), i, float(out.sum()), 0.0,
                              position=(float(f.positions[i, 0]), float(f.positions[i, 1])))
        return None

    def _overlap(self, f: "Frame") -> Breach | None:
        if not self.contact:
            return None
        c = worst_contact(f.positions, f.velocities, self.radii, self.geometry, f.chamber_angle, f.chamber_offset,
                          f.chamber_angular_velocity, f.chamber_velocity)
        running = getattr(self.backend, "max_overlap_ratio", None)
        ratio = c.ratio if c is not None else 0.0
        if c is not None and ratio > self.worst.get("max_overlap_frames", 0.0):
            self.worst["max_overlap_frames"] = ratio  # the largest seen at a frame, and where
            self.worst["max_overlap_at"] = {"time": float(f.time), "ball": c.i, "with": _other(c)}
        self.worst["max_overlap"] = max(self.worst["max_overlap"], ratio,
                                        float(running) if running is not None else 0.0)
        if c is not None and ratio > self.overlap_limit:
            return Breach("overlap", float(f.time), c.i, ratio, self.overlap_limit, other=_other(c),
                          position=(float(f.positions[c.i, 0]), float(f.positions[c.i, 1])),
                          closing_speed=c.closing_speed)
        return None

    def _energy(self, f: "Frame") -> Breach | None:
        if not np.isfinite(f.chamber_work):
            return None
        from .result import ball_energies

        ke_t, ke_r, pe = ball_energies(self.masses, self.inertias, self.gravity, f.positions, f.velocities, f.spins)
        if self.part_masses is not None and f.parts is not None:
            pt, pr, pp = ball_energies(self.part_masses, self.part_inertias, self.gravity, f.parts.positions,
                                       f.parts.velocities, f.parts.spins)
            ke_t, ke_r, pe = ke_t + pt, ke_r + pr, pe + pp
        elastic = f.elastic_energy if np.isfinite(f.elastic_energy) else 0.0
        total = float(ke_t + ke_r + pe + elastic)
        if not math.isfinite(total):
            self.worst["non_finite"] = True
            return Breach("non-finite", float(f.time), None, math.nan, math.nan, detail="energy")
        if self.e0 is None:
            self.e0 = total
        self.ke_max = max(self.ke_max, float(ke_t + ke_r))
        # the fluid's and the fields' work (drag, electrostatic, magnetic) is work done on the balls too
        fields = float(f.effect_work) if np.isfinite(f.effect_work) else 0.0
        d = float(f.chamber_work) + fields - (total - self.e0)
        self.d_max = max(self.d_max, d)
        scale = self.base_scale + self.ke_max
        error = (self.d_max - d) / scale
        if error > self.worst["energy_error"]:
            self.worst["energy_error"] = error
            self.worst["energy_error_at"] = float(f.time)
        self.worst["energy_scale"] = scale
        if error > self.limits.energy:
            speed = np.hypot(f.velocities[:, 0], f.velocities[:, 1]) if len(self.radii) else np.zeros(0)
            i = int(np.argmax(0.5 * self.masses * speed ** 2)) if len(speed) else None
            return Breach("energy", float(f.time), i, error, self.limits.energy,
                          detail=f"{(self.d_max - d):.4g} J made from nothing (energy scale {scale:.4g} J)")
        return None

    # -- reporting --------------------------------------------------------------------------

    def message(self, b: Breach) -> str:
        """The error message for ``b``: what, which ball, when, the limit, and what to change."""
        get = getattr(self.backend, "health_advice", None)
        advice = get(b) if get is not None else None
        return describe(b, self.scene, self.radii, self.species, advice or f"lower dt (now {self.backend.dt:.4g} s)")

    def summary(self) -> dict[str, Any]:
        """The worst figures, for ``meta['health']``."""
        out = dict(self.worst)
        out["limits"] = {"overlap": self.overlap_limit, "energy": self.limits.energy,
                         "containment": self.limits.containment}
        return out


def describe(b: Breach, scene: "Scene", radii: np.ndarray, species: np.ndarray, advice: str,
             settling: bool = False) -> str:
    """The message of a breach: when, which ball, what went past which limit, and ``advice``."""
    def ball(i, position):
        if i is None:
            return "the run"
        k = int(species[i])
        name = scene.species[k].name if 0 <= k < len(scene.species) else "?"
        where = f" at ({position[0]:.4g}, {position[1]:.4g}) m" if position else ""
        return f"ball {i} (species '{name}', r = {radii[i]:.4g} m){where}"

    who = ball(b.ball, b.position)
    if b.kind == "non-finite":
        what = f"the {b.detail} of {who} became non-finite" if b.ball is not None else f"the {b.detail} became non-finite"
    elif b.kind == "containment":
        what = f"{who} left the chamber ({int(b.value)} ball(s) outside its wall, inside a part or a lifter bar)"
    elif b.kind == "overlap":
        other = f"ball {b.other[1]} (r = {radii[b.other[1]]:.4g} m)" if b.other and b.other[0] == "ball" else \
            f"surface {b.other[1]} ({b.other[0][5:]})" if b.other else "a neighbour"
        what = (f"{who} and {other}: the overlap reached {_pct(b.value)} of the "
                f"{'smaller ' if b.other and b.other[0] == 'ball' else ''}radius (allowed: {_pct(b.limit)}; "
                f"{'separating' if b.closing_speed < 0 else 'closing'} at {abs(b.closing_speed):.3g} m/s)")
    else:
        what = (f"the energy budget broke: {b.value:.2%} of the energy scale made from nothing "
                f"({b.detail}; allowed: {b.limit:.0%}); the most energetic ball is {who}")
    when = f"t = {b.time:.6g} s" + (" (settling, before t = 0)" if settling or b.time < 0 else "")
    return f"run health: at {when} {what}. What to change: {advice}"


def _pct(x: float) -> str:
    return f"{100 * x:.3g} %"


def _other(c: Contact) -> tuple[str, int]:
    return ("ball", c.j) if c.kind == 0 else (CONTACT_CLASSES[c.kind], c.j)
