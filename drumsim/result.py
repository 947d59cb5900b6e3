"""What a run produced: frames, impact records, histograms and tallies; saved as .npz + JSON.

A :class:`Result` is what metrics and exporters read. It names no backend type: a result from
either backend, or loaded from disk, or built from another code's data with
:meth:`Result.from_trajectory` (the one place a Result is assembled, the run loop included), is the
same object. Saved files hold only arrays and a JSON string, never pickles; frames streamed to disk
during a run stay in their ``.npy`` files and are opened memory-mapped.

What a backend does not provide is NaN (or absent: ``None``), never a made-up 0: a rigid-contact
backend has no elastic energy, so its ``elastic_energy`` is NaN, and its total energy is kinetic +
potential (see :func:`mechanical_energy`).
"""
from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .effects.contact import effective_mass
from .errors import DrumsimError, ResultFileError
from .geometry import CONTACT_CLASSES

#: The per-ball frame fields a run can record (name -> shape of one ball's value).
BALL_FIELDS: dict[str, tuple[int, ...]] = {"positions": (2,), "velocities": (2,), "angles": (), "spins": ()}

#: Default bins of the impact-speed histogram [m/s]: 5 a decade over 1e-4..1e2, the edges of
#: :func:`drumsim.metrics.impact_spectrum`; slower and faster contacts get an under- and an overflow bin.
DEFAULT_SPEED_EDGES = np.geomspace(1e-4, 1e2, 31)

_ROWS = ("time", "i", "j", "kind", "normal_speed", "position")


@dataclass(repr=False)
class Impacts:
    """Contacts as they begin, one row per new contact, M rows; every contact begun at least
    ``min_speed`` fast is here (the slower ones are only counted, in ``Result.impact_histogram``)."""

    time: np.ndarray  # (M,) [s]
    i: np.ndarray  # (M,) int, ball
    j: np.ndarray  # (M,) int, other ball (kind 0) or surface id (kinds 1, 2; see geometry)
    kind: np.ndarray  # (M,) int: 0 ball-ball, 1 ball-wall, 2 ball-part (geometry.CONTACT_CLASSES)
    normal_speed: np.ndarray  # (M,) [m/s] >= 0, closing speed along the normal at first touch
    position: np.ndarray  # (M, 2) [m], lab-frame contact point
    min_speed: float = 0.0  # [m/s]: 0 = every contact begun; inf = none recorded

    @classmethod
    def empty(cls, min_speed: float = 0.0) -> "Impacts":
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return cls(z, zi, zi.copy(), zi.copy(), z.copy(), np.zeros((0, 2)), min_speed)

    @classmethod
    def concatenate(cls, parts: list["Impacts"]) -> "Impacts":
        """The rows of ``parts`` in order; complete above the highest of their ``min_speed``."""
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in _ROWS),
                   min_speed=max(p.min_speed for p in parts))

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        above = "every contact" if self.min_speed == 0 else "none recorded" if self.min_speed == math.inf else \
            f">= {self.min_speed:.4g} m/s"
        return f"<Impacts: {len(self)} rows ({above})>"

    def select(self, keep: np.ndarray) -> "Impacts":
        """The rows where ``keep`` (a bool mask or indices)."""
        return Impacts(*(getattr(self, name)[keep] for name in _ROWS), min_speed=self.min_speed)

    def of_kind(self, name: str) -> "Impacts":
        """Only the rows of one contact class ('ball-ball', 'ball-wall', 'ball-part')."""
        code = {v: k for k, v in CONTACT_CLASSES.items()}[name]
        return self.select(self.kind == code)

    def above(self, speed: float) -> "Impacts":
        """The rows at least ``speed`` [m/s] fast (complete above max(speed, min_speed))."""
        out = self.select(self.normal_speed >= speed)
        out.min_speed = max(self.min_speed, float(speed))
        return out

    def energies(self, masses: np.ndarray) -> np.ndarray:
        """(M,) [J] normal impact energy 1/2 m* v_n^2 of each row; m* from
        :func:`~drumsim.effects.contact.effective_mass` (a wall or part has infinite mass).
        ``masses``: (N,) [kg] of the balls."""
        if not len(self):
            return np.zeros(0)
        m1 = masses[self.i]
        m2 = np.where(self.kind == 0, masses[np.where(self.kind == 0, self.j, 0)], 0.0)
        return 0.5 * np.vectorize(effective_mass, otypes=[float])(m1, m2) * self.normal_speed ** 2


@dataclass
class ContactForces:
    """Contacts as they end (one row per finished contact), C rows; recorded by the hertz backend
    with ``options={"record_contact_forces": True}``. Contacts still open at the end of the run
    are not in it. Impulses are sums of F(t) dt over the steps in contact (what the integrator
    gave the balls)."""

    start: np.ndarray  # (C,) [s], first step in contact
    end: np.ndarray  # (C,) [s], first step out of contact: end - start is the contact duration
    i: np.ndarray  # (C,) int, ball
    j: np.ndarray  # (C,) int, other ball (kind 0) or surface id (kinds 1, 2)
    kind: np.ndarray  # (C,) int: 0 ball-ball, 1 ball-wall, 2 ball-part
    peak_normal_force: np.ndarray  # (C,) [N]
    normal_impulse: np.ndarray  # (C,) [N s], >= 0
    tangential_impulse: np.ndarray  # (C,) [N s], signed, along t = (-n_y, n_x), n from j (or the wall) into i

    @classmethod
    def empty(cls) -> "ContactForces":
        z, zi = np.zeros(0), np.zeros(0, dtype=np.int64)
        return cls(z, z.copy(), zi, zi.copy(), zi.copy(), z.copy(), z.copy(), z.copy())

    @classmethod
    def concatenate(cls, parts: list["ContactForces"]) -> "ContactForces":
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))

    @property
    def duration(self) -> np.ndarray:
        """(C,) [s] contact durations (to within a time step)."""
        return self.end - self.start

    def __len__(self) -> int:
        return len(self.start)


def reference_impact_speed(radii: np.ndarray, gravity) -> float:
    """sqrt(2 g r) [m/s], r the mean radius (N,) [m], g = |gravity| (2,) [m/s^2]: the speed of a ball
    dropped through its own radius. Contacts that begin slower are the chatter of resting and
    sliding neighbours, not collisions; a run keeps impact rows above it by default (inf without balls)."""
    if not len(radii):
        return math.inf
    return math.sqrt(2 * float(np.linalg.norm(gravity)) * float(np.mean(radii)))


@dataclass(repr=False)
class ImpactHistogram:
    """Every contact begun, counted per frame, contact class and normal-speed bin: the whole
    spectrum at a few hundred bytes a frame, where rows (``Result.impacts``) cost 56 bytes a contact.

    Bins: 0 holds speeds below ``speed_edges[0]`` (resting contacts at 0 m/s too), b = 1..S the
    interval [edges[b-1], edges[b]), S+1 speeds at or above ``edges[-1]``. Row k counts the contacts
    taken at frame k, i.e. begun in (t_{k-1}, t_k] (row 0: during the first step, t <= t_0).
    """

    speed_edges: np.ndarray  # (S+1,) [m/s], increasing
    counts: np.ndarray  # (F, 3, S+2) int32: frame, contact class (CONTACT_CLASSES), speed bin
    energy: np.ndarray  # (F, 3) [J]: sum of 1/2 m* v_n^2 of those contacts

    @classmethod
    def zeros(cls, n_frames: int, speed_edges: np.ndarray | None = None) -> "ImpactHistogram":
        edges = DEFAULT_SPEED_EDGES.copy() if speed_edges is None else np.asarray(speed_edges, float)
        return cls(edges, np.zeros((n_frames, len(CONTACT_CLASSES), len(edges) + 1), np.int32),
                   np.zeros((n_frames, len(CONTACT_CLASSES))))

    def add(self, k: int, impacts: Impacts, energies: np.ndarray) -> None:
        """Count ``impacts`` (with their ``energies`` [J]) in frame ``k``."""
        bins = np.searchsorted(self.speed_edges, impacts.normal_speed, side="right")
        np.add.at(self.counts[k], (impacts.kind, bins), 1)
        np.add.at(self.energy[k], impacts.kind, energies)

    @classmethod
    def from_impacts(cls, impacts: Impacts, times: np.ndarray, masses: np.ndarray,
                     speed_edges: np.ndarray | None = None) -> "ImpactHistogram":
        """The histogram of complete impact rows (``min_speed`` 0), each counted in the frame
        interval (t_{k-1}, t_k] it began in; rows after the last frame are left out."""
        if impacts.min_speed > 0:
            raise DrumsimError(f"impacts: the rows hold only contacts >= {impacts.min_speed:.4g} m/s "
                               "(allowed for a histogram of every contact: min_speed 0)")
        hist = cls.zeros(len(times), speed_edges)
        frame = np.searchsorted(np.asarray(times), impacts.time, side="left")
        keep = frame < len(times)
        rows, frame = impacts.select(keep), frame[keep]
        bins = np.searchsorted(hist.speed_edges, rows.normal_speed, side="right")
        np.add.at(hist.counts, (frame, rows.kind, bins), 1)
        np.add.at(hist.energy, (frame, rows.kind), rows.energies(masses))
        return hist

    def __repr__(self) -> str:
        return (f"<ImpactHistogram: {self.count()} contacts, {len(self.counts)} frames x {self.counts.shape[2]} "
                f"speed bins ({self.speed_edges[0]:.3g}..{self.speed_edges[-1]:.3g} m/s)>")

    def total(self, frames: np.ndarray | slice = slice(None)) -> np.ndarray:
        """(3, S+2) counts summed over ``frames`` (a (F,) bool mask or a slice)."""
        return self.counts[frames].sum(axis=0)

    def count(self, name: str | None = None, frames: np.ndarray | slice = slice(None)) -> int:
        """Contacts begun of class ``name`` ('ball-ball', 'ball-wall', 'ball-part'; None: all)."""
        t = self.total(frames)
        if name is None:
            return int(t.sum())
        return int(t[{v: k for k, v in CONTACT_CLASSES.items()}[name]].sum())


@dataclass(repr=False)
class PartTallies:
    """What the balls did to each part (today: each obstacle of the chamber), per frame interval
    (t_{k-1}, t_k], P parts; keyed by part, whatever surfaces a part is made of."""

    names: tuple[str, ...]  # (P,)
    contacts: np.ndarray  # (F, P) int64: contacts begun on the part
    impacts: np.ndarray  # (F, P) int64: those at least min_speed fast
    impact_energy: np.ndarray  # (F, P) [J]: sum of 1/2 m v_n^2 of every contact begun
    max_speed: np.ndarray  # (F, P) [m/s]: fastest normal speed; NaN where no contact began
    min_speed: float  # [m/s]

    @classmethod
    def zeros(cls, n_frames: int, names: tuple[str, ...], min_speed: float) -> "PartTallies":
        p = len(names)
        zi = np.zeros((n_frames, p), np.int64)
        return cls(tuple(names), zi, zi.copy(), np.zeros((n_frames, p)), np.full((n_frames, p), np.nan),
                   float(min_speed))

    def __repr__(self) -> str:
        return f"<PartTallies: {', '.join(self.names) or 'no parts'}; {len(self.contacts)} frames>"

    def totals(self, frames: np.ndarray | slice = slice(None)) -> dict[str, dict[str, float]]:
        """Per part name: contacts, impacts, impact_energy [J], max_speed [m/s] over ``frames``."""
        out = {}
        for p, name in enumerate(self.names):
            top = self.max_speed[frames, p]
            out[name] = {"contacts": int(self.contacts[frames, p].sum()), "impacts": int(self.impacts[frames, p].sum()),
                         "impact_energy": float(self.impact_energy[frames, p].sum()),
                         "max_speed": float(np.nanmax(top)) if np.isfinite(top).any() else math.nan}
        return out


#: Classes of part contacts (:class:`PartContacts`, ``PartRecord`` cells).
PART_CLASSES = {0: "media-part", 1: "part-part", 2: "part-wall"}
_PART_ROWS = ("time", "part", "other", "kind", "cell", "s", "normal_speed", "tangential_speed", "effective_mass",
              "position")


@dataclass(repr=False)
class PartContacts:
    """Contacts with rigid parts as they begin, one row per part touched, M rows (a part-part contact
    is a row for each part: count those with ``part < other`` for the contacts themselves); every
    contact begun at least ``min_speed`` fast (a low threshold: the tail that finishes is resolved)."""

    time: np.ndarray  # (M,) [s]
    part: np.ndarray  # (M,) int, index into Scene.parts
    other: np.ndarray  # (M,) int: ball (media-part), part (part-part) or surface id (part-wall)
    kind: np.ndarray  # (M,) int, PART_CLASSES
    cell: np.ndarray  # (M,) int, perimeter cell of ``part`` (PartRecord.cell_*)
    s: np.ndarray  # (M,) [m], arc length along the part's perimeter from the start of face 0
    normal_speed: np.ndarray  # (M,) [m/s], closing speed along the normal at first touch
    tangential_speed: np.ndarray  # (M,) [m/s], |slip speed| at first touch
    effective_mass: np.ndarray  # (M,) [kg], m1 m2 / (m1 + m2), a fixed part or wall infinite
    position: np.ndarray  # (M, 2) [m], lab-frame contact point
    min_speed: float = 0.0  # [m/s]

    @classmethod
    def empty(cls, min_speed: float = 0.0) -> "PartContacts":
        z, zi = np.zeros(0), np.zeros(0, np.int64)
        return cls(z, zi, zi.copy(), zi.copy(), zi.copy(), z.copy(), z.copy(), z.copy(), z.copy(), np.zeros((0, 2)),
                   min_speed)

    @classmethod
    def from_rows(cls, rows: np.ndarray) -> "PartContacts":
        """From (M, 11) rows of drumsim.backends.part_kernels.ROW_COLUMNS (both backends write them)."""
        i = rows[:, 1:5].astype(np.int64)
        return cls(rows[:, 0].copy(), i[:, 0], i[:, 1], i[:, 2], i[:, 3], rows[:, 5].copy(), rows[:, 6].copy(),
                   rows[:, 7].copy(), rows[:, 8].copy(), rows[:, 9:11].copy())

    @classmethod
    def concatenate(cls, parts: list["PartContacts"]) -> "PartContacts":
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in _PART_ROWS),
                   min_speed=max(p.min_speed for p in parts))

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        return f"<PartContacts: {len(self)} rows (>= {self.min_speed:.4g} m/s)>"

    def select(self, keep: np.ndarray) -> "PartContacts":
        return PartContacts(*(getattr(self, name)[keep] for name in _PART_ROWS), min_speed=self.min_speed)

    def of_kind(self, name: str) -> "PartContacts":
        """Rows of one class ('media-part', 'part-part', 'part-wall')."""
        return self.select(self.kind == {v: k for k, v in PART_CLASSES.items()}[name])

    @property
    def energies(self) -> np.ndarray:
        """(M,) [J] normal impact energy 1/2 m* v_n^2."""
        return 0.5 * self.effective_mass * self.normal_speed ** 2

    @property
    def total_energies(self) -> np.ndarray:
        """(M,) [J] 1/2 m* (v_n^2 + v_t^2): the normal energy and that of the slip at first touch."""
        return 0.5 * self.effective_mass * (self.normal_speed ** 2 + self.tangential_speed ** 2)


@dataclass(repr=False)
class PartRecord:
    """What a run kept of its rigid parts (P parts, F frames, C perimeter cells of all parts): their
    motion, and per frame interval (t_{k-1}, t_k] the normal impulse and sliding work sum F_n |v_t| dt
    the contacts of each class (PART_CLASSES) gave each cell of their perimeters."""

    names: tuple[str, ...]  # (P,)
    free: np.ndarray  # (P,) bool
    masses: np.ndarray  # (P,) [kg]
    inertias: np.ndarray  # (P,) [kg m^2]
    positions: np.ndarray  # (F, P, 2) [m], centroids, lab frame
    angles: np.ndarray  # (F, P) [rad]
    velocities: np.ndarray  # (F, P, 2) [m/s]
    spins: np.ndarray  # (F, P) [rad/s]
    impulse: np.ndarray  # (F, 3, C) [N s]
    sliding_work: np.ndarray  # (F, 3, C) [J]
    cell_part: np.ndarray  # (C,) int
    cell_kind: np.ndarray  # (C,) int: 0 face, 1 edge (drumsim.parts.FACE, EDGE)
    cell_s0: np.ndarray  # (C,) [m], start along its part's perimeter
    cell_length: np.ndarray  # (C,) [m], 0 for a sharp corner
    gravity: np.ndarray  # (2,) [m/s^2] acting on the parts (zero without the 'gravity' effect)

    def __repr__(self) -> str:
        return f"<PartRecord: {', '.join(self.names)}; {len(self.positions)} frames, {len(self.cell_part)} cells>"

    def energies(self) -> np.ndarray:
        """(F,) [J] kinetic (translational + rotational) + gravitational potential energy of the free
        parts (a fixed part is the chamber's), potential 0 at the chamber centre's height."""
        m = np.where(self.free, self.masses, 0.0)
        i = np.where(self.free, self.inertias, 0.0)
        g = np.asarray(self.gravity, float)
        return (0.5 * np.einsum("p,fpk,fpk->f", m, self.velocities, self.velocities)
                + 0.5 * np.einsum("p,fp,fp->f", i, self.spins, self.spins)
                - np.einsum("p,fpk,k->f", m, self.positions, g))


def ball_energies(masses: np.ndarray, inertias: np.ndarray, gravity: np.ndarray | None,
                  positions: np.ndarray | None, velocities: np.ndarray | None, spins: np.ndarray | None
                  ) -> tuple[Any, Any, Any]:
    """Translational and rotational kinetic and gravitational potential energy [J] of the balls,
    for one frame ((N, 2), (N,) arrays) or F frames ((F, N, 2), (F, N)); NaN for what is not given.
    Potential energy -m g.x is 0 at the chamber centre's height at rest."""
    given = positions if positions is not None else velocities
    lead = np.shape(given)[:-2] if given is not None else np.shape(spins)[:-1] if spins is not None else ()
    nan = np.full(lead, math.nan) if lead else math.nan
    ke_t = nan if velocities is None else 0.5 * np.einsum("n,...nk,...nk->...", masses, velocities, velocities)
    ke_r = nan if spins is None else 0.5 * np.einsum("n,...n,...n->...", inertias, spins, spins)
    pe = nan if positions is None or gravity is None else -np.einsum("n,...nk,k->...", masses, positions,
                                                                     np.asarray(gravity, float))
    return ke_t, ke_r, pe


def mechanical_energy(ke_t, ke_r, pe, elastic):
    """Kinetic + potential + elastic energy [J], the elastic term counted where it is given (not
    NaN). A backend that provides no elastic energy has rigid contacts, which store none: its total
    is kinetic + potential, exact for it. For another code's data without elastic energy the total
    (and the dissipated energy from it) is off by the energy stored in contacts, ~1e-5 M g R in a
    settled bed of the bundled media."""
    elastic = np.asarray(elastic, float)
    return ke_t + ke_r + pe + np.where(np.isnan(elastic), 0.0, elastic)


@dataclass(repr=False)
class Result:
    """A run, F frames of N balls. Lab frame, SI units, radians; energies of the slice of balls
    (spheres), in J; see ``meta['scene']`` for the scene it ran. A per-ball field the run did not
    record is ``None``; a quantity the backend does not provide is NaN."""

    times: np.ndarray  # (F,) [s]
    positions: np.ndarray | None  # (F, N, 2) [m]
    velocities: np.ndarray | None  # (F, N, 2) [m/s]
    angles: np.ndarray | None  # (F, N) [rad], each ball's rotation since the start
    spins: np.ndarray | None  # (F, N) [rad/s]
    radii: np.ndarray  # (N,) [m]
    species: np.ndarray  # (N,) int, index into the scene's species
    masses: np.ndarray  # (N,) [kg]
    inertias: np.ndarray  # (N,) [kg m^2]
    chamber_angle: np.ndarray  # (F,) [rad]
    chamber_offset: np.ndarray  # (F, 2) [m]
    chamber_angular_velocity: np.ndarray  # (F,) [rad/s]
    chamber_velocity: np.ndarray  # (F, 2) [m/s]
    kinetic_energy_translational: np.ndarray  # (F,) [J]
    kinetic_energy_rotational: np.ndarray  # (F,) [J]
    potential_energy: np.ndarray  # (F,) [J], gravity, 0 at the chamber centre's height at rest
    elastic_energy: np.ndarray  # (F,) [J], stored in contacts; NaN if the backend provides none
    chamber_work: np.ndarray  # (F,) [J], cumulative work done by the chamber on the balls
    dissipated_energy: np.ndarray  # (F,) [J], cumulative: chamber_work + effect_work - change of total energy
    chamber_torque: np.ndarray  # (F,) [N m], torque of the balls on the chamber about its centre,
    #                              mean over the interval before each frame (0 at frame 0)
    impacts: Impacts = field(default_factory=Impacts.empty)
    impact_histogram: ImpactHistogram | None = None  # every contact begun, binned (None: not recorded)
    parts: PartTallies | None = None  # per-part tallies (None: not recorded, or no parts)
    meta: dict[str, Any] = field(default_factory=dict)
    contact_forces: ContactForces | None = None  # with the hertz option record_contact_forces
    #: (F,) [J], cumulative work of the fluid and the fields (drag, electrostatic, magnetic) on the
    #: balls; NaN without those effects (None: a result saved before it existed)
    effect_work: np.ndarray | None = None
    part_record: PartRecord | None = None  # rigid parts: motion, impulse and sliding work per cell
    part_contacts: PartContacts | None = None  # rigid parts: every contact begun above a low speed

    @classmethod
    def from_trajectory(
        cls, times, positions=None, velocities=None, angles=None, spins=None, *, radii, masses=None,
        inertias=None, density=None, species=None, scene=None, gravity=None, chamber_angle=None,
        chamber_offset=None, chamber_angular_velocity=None, chamber_velocity=None, elastic_energy=None,
        chamber_work=None, chamber_angular_impulse=None, chamber_torque=None,
        kinetic_energy_translational=None, kinetic_energy_rotational=None, potential_energy=None,
        dissipated_energy=None, impacts=None, impact_histogram=None, parts=None, meta=None,
        contact_forces=None, effect_work=None, part_record=None, part_contacts=None,
    ) -> "Result":
        """A Result from arrays: a run's records, a test's construction, another code's dump.

        times (F,) [s]; positions, velocities (F, N, 2) [m, m/s]; angles, spins (F, N) [rad, rad/s];
        radii (N,) [m]. What is not given is derived where that is exact and NaN (or None)
        where it is not:

        * masses: ``masses`` (N,) [kg], else spheres of ``density`` [kg/m^3], else of the density
          of each ball's species' material in ``scene`` (``species`` (N,) indices, default 0);
          inertias: 2/5 m r^2 (spheres);
        * the chamber's pose and velocities: from ``scene.motion`` at ``times``, else NaN;
        * energies (F,) [J]: kinetic and potential from the frames (:func:`ball_energies`; gravity
          ``gravity`` (2,) [m/s^2], else the scene's if it has the 'gravity' effect, else none);
          elastic NaN; chamber work NaN; effect work (F,) [J] (of drag, electrostatic, magnetic forces)
          NaN; dissipated = chamber work + effect work (where given) - change of
          :func:`mechanical_energy` (with the free parts' energy of ``part_record``): the energy lost
          in contacts (with drag, the fluid's share of the losses is in the effect work, negative);
        * chamber torque (F,) [N m]: the mean over each frame interval of the cumulative
          ``chamber_angular_impulse`` (F,) [N m s] (0 at frame 0), else NaN;
        * impacts: none recorded (``Impacts.empty(min_speed=inf)``); the impact histogram is
          built from impact rows that are complete (``min_speed`` 0).

        ``scene`` is stored as ``meta['scene']`` (metrics need it) unless meta has one.
        """
        from .initial import sphere_inertia, sphere_mass

        times = np.asarray(times, float)
        f = len(times)
        radii = np.asarray(radii, float)
        n = len(radii)
        meta = dict(meta or {})
        if scene is not None:
            meta.setdefault("scene", scene.to_dict())
        species = np.zeros(n, np.int64) if species is None else np.asarray(species, np.int64)
        if masses is None:
            if density is None and scene is None:
                raise DrumsimError("Result.from_trajectory: give masses (N,) [kg], a density [kg/m^3] or the scene")
            if density is None:
                density = np.array([scene.material(scene.species[k].material).density for k in species])
            masses = sphere_mass(radii, density)
        masses = np.asarray(masses, float)
        inertias = sphere_inertia(masses, radii) if inertias is None else np.asarray(inertias, float)

        def frames(a, shape):
            return None if a is None else np.asanyarray(a, float).reshape((f,) + shape)  # a memmap stays one

        positions, velocities = frames(positions, (n, 2)), frames(velocities, (n, 2))
        angles, spins = frames(angles, (n,)), frames(spins, (n,))

        def series(a, shape=(), motion=None):
            if a is None and motion is not None:
                a = np.broadcast_to(np.asarray(motion(times), float), (f,) + shape)
            if a is None:
                return np.full((f,) + shape, math.nan)
            return np.array(a, float).reshape((f,) + shape)

        mo = scene.motion if scene is not None else None
        chamber_angle = series(chamber_angle, (), None if mo is None else mo.angle)
        chamber_offset = series(chamber_offset, (2,), None if mo is None else mo.offset)
        chamber_angular_velocity = series(chamber_angular_velocity, (), None if mo is None else mo.angular_velocity)
        chamber_velocity = series(chamber_velocity, (2,), None if mo is None else mo.velocity)
        if gravity is None and scene is not None:
            gravity = scene.gravity if "gravity" in scene.effects else (0.0, 0.0)
        if kinetic_energy_translational is None or kinetic_energy_rotational is None or potential_energy is None:
            ke_t, ke_r, pe = ball_energies(masses, inertias, gravity, positions, velocities, spins)
            kinetic_energy_translational = ke_t if kinetic_energy_translational is None else kinetic_energy_translational
            kinetic_energy_rotational = ke_r if kinetic_energy_rotational is None else kinetic_energy_rotational
            potential_energy = pe if potential_energy is None else potential_energy
        ke_t, ke_r, pe = (series(a) for a in (kinetic_energy_translational, kinetic_energy_rotational,
                                             potential_energy))
        elastic, work, fields_work = series(elastic_energy), series(chamber_work), series(effect_work)
        if dissipated_energy is None:
            total = mechanical_energy(ke_t, ke_r, pe, elastic)
            if part_record is not None:
                total = total + part_record.energies()
            dissipated_energy = work + np.where(np.isnan(fields_work), 0.0, fields_work) - (total - (total[0] if f else 0.0))
        if chamber_torque is None:
            chamber_torque = np.full(f, math.nan)
            if chamber_angular_impulse is not None:
                impulse = series(chamber_angular_impulse)
                chamber_torque[:1] = np.where(np.isfinite(impulse[:1]), 0.0, math.nan)
                chamber_torque[1:] = np.diff(impulse) / np.maximum(np.diff(times), 1e-300)
        impacts = Impacts.empty(min_speed=math.inf) if impacts is None else impacts
        if impact_histogram is None and impacts.min_speed == 0.0:
            impact_histogram = ImpactHistogram.from_impacts(impacts, times, masses)
        return cls(times=times, positions=positions, velocities=velocities, angles=angles, spins=spins,
                   radii=radii, species=species, masses=masses, inertias=inertias, chamber_angle=chamber_angle,
                   chamber_offset=chamber_offset, chamber_angular_velocity=chamber_angular_velocity,
                   chamber_velocity=chamber_velocity, kinetic_energy_translational=ke_t,
                   kinetic_energy_rotational=ke_r, potential_energy=pe, elastic_energy=elastic,
                   chamber_work=work, dissipated_energy=series(dissipated_energy),
                   chamber_torque=series(chamber_torque), impacts=impacts, impact_histogram=impact_histogram,
                   parts=parts, meta=meta, contact_forces=contact_forces, effect_work=fields_work,
                   part_record=part_record, part_contacts=part_contacts)

    @property
    def n_frames(self) -> int:
        return len(self.times)

    @property
    def n_balls(self) -> int:
        return len(self.radii)

    @property
    def total_energy(self) -> np.ndarray:
        """(F,) [J] kinetic + potential + elastic (where provided, see :func:`mechanical_energy`), and
        the free parts' kinetic and potential energy (:meth:`PartRecord.energies`) where recorded."""
        total = mechanical_energy(self.kinetic_energy_translational, self.kinetic_energy_rotational,
                                  self.potential_energy, self.elastic_energy)
        if self.part_record is not None:
            total = total + self.part_record.energies()
        return total

    @property
    def scene(self):
        """The :class:`~drumsim.scene.Scene` this result ran (rebuilt from ``meta`` once)."""
        from .scene import Scene

        data = self.meta["scene"]
        cached = self.__dict__.get("_scene_cache")
        if cached is None or cached[0] is not data:
            cached = (data, Scene.from_dict(data))
            self.__dict__["_scene_cache"] = cached
        return cached[1]

    def __repr__(self) -> str:
        m = self.meta
        name = m.get("scene", {}).get("name", "?") if isinstance(m.get("scene"), dict) else "?"
        span = f"{self.times[0]:.4g}-{self.times[-1]:.4g} s" if self.n_frames else "no frames"
        imp = self.impacts
        rows = "impacts not recorded" if imp.min_speed == math.inf else f"{len(imp)} impacts" + (
            f" >= {imp.min_speed:.3g} m/s" if imp.min_speed > 0 else "")
        state = "complete" if m.get("complete", True) else "interrupted" if m.get("interrupted") else "partial"
        return (f"<Result {name!r} {m.get('backend', '?')} seed {m.get('seed', '?')}: {self.n_balls} balls, "
                f"{self.n_frames} frames {span}, {rows}, {state}>")

    def summary(self) -> str:
        """What ``drumsim run`` prints: the run, its energies, impacts and what the load did.

        One line (or a few) per entry of :data:`SUMMARY_SECTIONS`; add a function there to add a line.
        """
        lines = []
        for section in SUMMARY_SECTIONS:
            for label, text in section(self):
                lines.append(f"{label:10s} {text}".rstrip())
        return "\n".join(lines)

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz): every array, plus ``meta`` as a JSON string. No pickle. Frames
        streamed to ``.npy`` files during the run stay there: the .npz names them (relative to its
        folder) and :func:`load_result` maps them. Written atomically (:func:`write_npz`): a kill
        during the write leaves the previous file, never a truncated one."""
        path = Path(path)
        write_npz(path, self.to_arrays(path.parent))
        return path

    def to_arrays(self, folder: str | Path) -> dict[str, np.ndarray]:
        """The arrays :meth:`save` writes, streamed files named relative to ``folder``."""
        meta = dict(self.meta)
        streamed = dict(meta.get("streamed", {}))
        arrays: dict[str, np.ndarray] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _RECORDS + ("meta",) or value is None:
                continue
            if f.name in streamed:
                if isinstance(value, np.memmap):
                    value.flush()
                streamed[f.name] = os.path.relpath(os.path.abspath(streamed[f.name]), Path(folder).resolve())
                continue
            arrays[f.name] = value
        if streamed:
            meta["streamed"] = streamed
        arrays.update(_record_arrays("impacts", self.impacts))
        for name in _RECORDS[1:]:
            if getattr(self, name) is not None:
                arrays.update(_record_arrays(name, getattr(self, name)))
        arrays["meta_json"] = np.array(json.dumps(meta, default=_json_default))
        return arrays

    # --- for other tools: thin doors to drumsim.export, drumsim.plots and drumsim.render --------

    def to_vtk(self, folder: str | Path, *, name: str = "result", every: int = 1) -> Path:
        """VTK files for ParaView, one per frame plus a .pvd (:func:`drumsim.export.to_vtk`)."""
        from .export import to_vtk

        return to_vtk(self, folder, name=name, every=every)

    def to_dataframe(self, what: str = "frames"):
        """'frames' (per-frame scalars), 'impacts' or 'balls' as a pandas DataFrame
        (:mod:`drumsim.export`; ``pip install "drumsim[tables]"``)."""
        from .export import to_dataframe

        return to_dataframe(self, what)

    def to_csv(self, path: str | Path, what: str = "frames") -> Path:
        """The same tables as CSV (:func:`drumsim.export.to_csv`)."""
        from .export import to_csv

        return to_csv(self, path, what)

    def plot(self, path: str | Path | None = None):
        """Energies, angle of repose and the regime's signature over time, a matplotlib Figure
        (:func:`drumsim.plots.plot_result`)."""
        from .plots import plot_result

        return plot_result(self, path)

    def _repr_png_(self) -> bytes | None:
        """The last frame, for a notebook (None where it cannot be drawn)."""
        from .render import frame_png

        try:
            return frame_png(self)
        except DrumsimError:
            return None

    def _repr_html_(self) -> str:
        """The summary beside the last frame, for a notebook."""
        from .render import frame_html

        return frame_html(self)


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` to the .npz ``path`` atomically: into a temporary file beside it, flushed
    to disk (fsync), then renamed over ``path`` (and the folder synced), so that a crash or kill at
    any moment leaves either the old file or the new one, whole. Raises ResultFileError if the
    folder cannot be written."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ResultFileError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    for stale in path.parent.glob(f".{path.name}.*.tmp"):  # left by a writer killed mid-write
        stale.unlink(missing_ok=True)
    try:
        fd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:  # some file systems cannot sync a folder; the rename is done either way
        pass
    return path


def load_result(path: str | Path) -> Result:
    """Read a result written by :meth:`Result.save` (``allow_pickle=False``); streamed frames are
    opened memory-mapped (read-only) from the ``.npy`` files the .npz names. A missing, truncated,
    corrupted or foreign file raises :class:`~drumsim.errors.ResultFileError`."""
    path = Path(path)
    if not path.exists():
        raise ResultFileError(f"{path}: no such result file")
    if not path.is_file():
        raise ResultFileError(f"{path} is not a file (a result is one .npz file)")
    try:
        return _load_result(path)
    except ResultFileError:
        raise
    except (OSError, EOFError, ValueError, KeyError, TypeError, IndexError, zipfile.BadZipFile, zlib.error,
            json.JSONDecodeError, UnicodeDecodeError, RecursionError, MemoryError) as exc:
        raise ResultFileError(f"{path} is not a readable drumsim result (truncated, corrupted or not written "
                              f"by Result.save): {type(exc).__name__}: {exc}") from None


def _load_result(path: Path) -> Result:
    with np.load(path, allow_pickle=False) as data:
        files = set(data.files)
        if "meta_json" not in files or "times" not in files:
            raise ResultFileError(f"{path} is an .npz file but not a drumsim result (no meta_json or times)")
        meta = json.loads(str(data["meta_json"]))
        if not isinstance(meta, dict):
            raise ResultFileError(f"{path}: its meta_json is not a table")
        impacts = Impacts(**{name: data[f"impacts.{name}"] for name in _ROWS},
                          min_speed=float(data["impacts.min_speed"]) if "impacts.min_speed" in files else 0.0)
        hist = _read_record(ImpactHistogram, "impact_histogram", data)
        parts = _read_record(PartTallies, "parts", data)
        contacts = _read_record(ContactForces, "contact_forces", data)
        part_record = _read_record(PartRecord, "part_record", data)
        part_contacts = _read_record(PartContacts, "part_contacts", data)
        kw = {f.name: data[f.name] if f.name in files else None for f in fields(Result)
              if f.name not in _RECORDS + ("meta",)}
    n_frames = len(kw["times"])
    for name, rel in meta.get("streamed", {}).items():
        file = path.parent / rel
        if not file.exists():
            raise ResultFileError(f"{path}: its {name} were streamed to {file}, which is missing")
        meta["streamed"][name] = str(file)
        kw[name] = np.load(file, mmap_mode="r", allow_pickle=False)[:n_frames]
    _check_shapes(path, kw)
    return Result(**kw, impacts=impacts, impact_histogram=hist, parts=parts, meta=meta, contact_forces=contacts,
                  part_record=part_record, part_contacts=part_contacts)


#: Result fields saved as records of arrays (prefix.field), not as one array
_RECORDS = ("impacts", "impact_histogram", "parts", "contact_forces", "part_record", "part_contacts")


def _check_shapes(path: Path, kw: dict[str, Any]) -> None:
    """Refuse a file whose arrays do not fit together (F frames, N balls)."""
    f = len(kw["times"])
    radii = kw.get("radii")
    if radii is None or np.ndim(radii) != 1:
        raise ResultFileError(f"{path}: no radii (N,) in it")
    n = len(radii)
    shapes = {"positions": (f, n, 2), "velocities": (f, n, 2), "angles": (f, n), "spins": (f, n),
              "species": (n,), "masses": (n,), "inertias": (n,), "chamber_angle": (f,), "chamber_offset": (f, 2),
              "kinetic_energy_translational": (f,), "potential_energy": (f,), "chamber_work": (f,),
              "dissipated_energy": (f,), "chamber_torque": (f,)}
    for name, shape in shapes.items():
        a = kw.get(name)
        if a is not None and tuple(np.shape(a)) != shape:
            raise ResultFileError(f"{path}: {name} has shape {tuple(np.shape(a))}, expected {shape} "
                                  f"for {f} frames of {n} balls (a truncated or corrupted file?)")


def _record_arrays(prefix: str, record: Any) -> dict[str, np.ndarray]:
    out = {}
    for f in fields(record):
        value = getattr(record, f.name)
        out[f"{prefix}.{f.name}"] = np.asarray(value, dtype=str if f.name == "names" else None)
    return out


def _read_record(cls: type, prefix: str, data) -> Any:
    if f"{prefix}.{fields(cls)[0].name}" not in data.files:
        return None
    kw = {f.name: data[f"{prefix}.{f.name}"] for f in fields(cls)}
    for f in fields(cls):
        if f.name == "names":
            kw[f.name] = tuple(str(s) for s in kw[f.name])
        elif kw[f.name].ndim == 0:
            kw[f.name] = kw[f.name].item()
    return cls(**kw)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


# --- the run summary -------------------------------------------------------------------------------
# Each section reads a Result and returns (label, text) lines; Result.summary() prints them in order.


def _summary_run(r: Result) -> list[tuple[str, str]]:
    m = r.meta
    name = m.get("scene", {}).get("name", "?")
    lines = [("scene", f"{name}  ({r.n_balls} balls, backend {m.get('backend', '?')}, seed {m.get('seed', '?')})")]
    if m.get("effects"):
        lines.append(("effects", ", ".join(m["effects"])))
    if r.n_frames and "steps" in m:
        run_wall = m["wall_time"] - m.get("settle_wall_time", 0.0)
        lines.append(("time", f"{r.times[-1]:.4g} s simulated in {m['steps']} steps of dt = {m['dt']:.4g} s, "
                              f"{run_wall:.2f} s wall ({r.n_balls * m['steps'] / max(run_wall, 1e-9):.3g} "
                              f"particle-steps/s) after {m.get('settle_wall_time', 0.0):.2f} s of start-up and settling"))
    return lines


def _summary_energy(r: Result) -> list[tuple[str, str]]:
    if not r.n_frames:
        return []
    e = r.total_energy
    elastic = "" if np.isfinite(r.elastic_energy).any() else " (elastic energy not provided)"
    return [("energy", f"kinetic {r.kinetic_energy_translational[-1]:.4g} J (translational) + "
                       f"{r.kinetic_energy_rotational[-1]:.4g} J (rotational); total change {e[-1] - e[0]:+.4g} J"
                       f"{elastic}"),
            ("", f"chamber work {r.chamber_work[-1]:.4g} J, dissipated {r.dissipated_energy[-1]:.4g} J")]


def _summary_impacts(r: Result) -> list[tuple[str, str]]:
    imp, hist = r.impacts, r.impact_histogram
    if imp.min_speed == math.inf and hist is None:
        return [("impacts", "not recorded")]
    if hist is None:
        return [("impacts", f"{len(imp)} contacts begun")]
    total = hist.count()
    if imp.min_speed == 0.0:
        return [("impacts", f"{total} contacts begun, all kept")]
    return [("impacts", f"{total} contacts begun; {len(imp)} kept as rows (>= {imp.min_speed:.3g} m/s), "
                        "the rest counted by speed")]


def _summary_parts(r: Result) -> list[tuple[str, str]]:
    if r.parts is None:
        return []
    span = (r.times[-1] - r.times[0]) if r.n_frames > 1 else math.nan
    out = []
    for name, t in r.parts.totals().items():
        out.append(("part" if not out else "", f"{name}: {t['contacts']} contacts, {t['impacts']} impacts "
                    f">= {r.parts.min_speed:.3g} m/s ({t['impacts'] / span:.3g}/s), impact energy "
                    f"{t['impact_energy']:.3g} J, fastest {t['max_speed']:.3g} m/s"))
    return out


def _summary_load(r: Result) -> list[tuple[str, str]]:
    """What the load did, in the machine's terms (drumsim.engineering: rpm, % critical, fill,
    window in drum turns, regime, repose, power per kg, impacts per second; drum scenes only;
    short runs read the transient). The one place result.py reads metrics, lazily: they read results."""
    if "scene" not in r.meta or r.positions is None or r.velocities is None:
        return []
    scene = r.scene
    if scene.chamber.shape == "open" or scene.motion.is_static:
        return []
    from . import engineering

    try:
        return engineering.summary(r).labelled()
    except Exception as exc:  # a metric that cannot read this run must not hide the run's summary
        return [("load", f"(metrics unavailable: {exc})")]


def _summary_health(r: Result) -> list[tuple[str, str]]:
    """The run-health monitor's worst figures (drumsim.health)."""
    h = r.meta.get("health")
    if not h:
        return []
    parts = [f"largest overlap {100 * h.get('max_overlap', math.nan):.3g} % of a radius",
             f"energy made from nothing {100 * h.get('energy_error', math.nan):.3g} % of the scale"]
    if h.get("escaped"):
        parts.append(f"{h['escaped']} ball(s) outside the chamber")
    if h.get("non_finite"):
        parts.append("non-finite values")
    if h.get("breach"):
        parts.append(f"breach: {h['breach']}")
    return [("health", ", ".join(parts))]


def _summary_state(r: Result) -> list[tuple[str, str]]:
    if r.meta.get("interrupted"):
        return [("note", "interrupted: the result holds the frames simulated so far")]
    return []


#: The sections of :meth:`Result.summary`, in order: functions Result -> [(label, text)].
SUMMARY_SECTIONS: list[Callable[[Result], list[tuple[str, str]]]] = [
    _summary_run, _summary_energy, _summary_impacts, _summary_parts, _summary_load, _summary_health, _summary_state,
]
