"""What a run keeps: recorders, in the manner of HOOMD's writers and OpenMM's reporters.

:func:`drumsim.run` takes a list of recorders. At each frame time t_k = k frame_dt it hands every
recorder the backend's :class:`~drumsim.backends.base.Frame` and, if the backend provides them,
the contacts begun since the last frame; each keeps what it was asked to keep and, at the end,
gives the :class:`~drumsim.result.Result` fields it fills. Each declares what it needs from a
backend (``needs``: names of :data:`drumsim.backends.base.OUTPUTS`; the run refuses a backend that
lacks one before the first step) and what it costs (``bytes_per_frame``).

============================  ==================================================  =======================
recorder                      keeps                                               memory
============================  ==================================================  =======================
:class:`FrameRecorder`        the chosen per-ball fields and, always, the         8 B x (2+2+1+1) = 48 B
                              series: times, the chamber's pose, energies, work,  per ball per frame for
                              torque. In memory, or streamed to ``.npy`` files    the four fields, +104 B
                              (``path``) for long runs                            per frame; streamed: 104 B
:class:`ImpactRecorder`       rows of the contacts at least ``min_speed`` fast    408 B per frame, + 56 B
                              (default sqrt(2 g r)); every contact in a           per kept row
                              histogram per frame, class and speed bin
:class:`PartTally`            per part: contacts, impacts, impact energy,         32 B per part per frame
                              fastest contact
============================  ==================================================  =======================

Between two frames the backend buffers the contacts begun (hertz and pymunk: 56 B each); the
loop drains that buffer every frame, so it is bounded by the contacts of one frame interval. Kept
impact rows grow with the rate of fast impacts: 0.006, 2 and 25 rows per ball per simulated second
in the bundled rolling, cascading and cataracting drums (pymunk, 1 s), i.e. at most ~28 B per ball
per frame at frame_dt = 0.02 s; raise ``min_speed`` where that matters.

Default (:func:`default_recorders`): every field at the scene's frame interval, impact rows above
sqrt(2 g r) with the rest binned, a tally per part if the scene has parts, and with rigid parts
(``Scene.parts``) a :class:`PartRecorder` (motion, impulse and sliding work along each perimeter,
every part contact above a low speed).
"""
from __future__ import annotations

import dataclasses
import math
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.lib import format as npy

from .errors import BackendError, RecorderError
from .geometry import PART
from .result import (BALL_FIELDS, ImpactHistogram, Impacts, PartContacts, PartRecord, PartTallies, Result,
                     ball_energies, reference_impact_speed)

if TYPE_CHECKING:
    from .backends.base import Backend, Frame
    from .initial import InitialBalls
    from .scene import Scene


@dataclass(frozen=True)
class RunContext:
    """What a recorder learns when the run starts."""

    scene: "Scene"
    balls: "InitialBalls"
    n_frames: int  # frames the run will record if it completes (frames 0 .. n_frames - 1)
    frame_dt: float  # s
    gravity: np.ndarray  # (2,) [m/s^2] acting on the balls (zero without the 'gravity' effect)
    previous: Result | None  # the checkpoint a resumed run continues (its frames come first)


class Recorder(ABC):
    """Base of every recorder: it is started once, given every frame, and asked for its fields."""

    #: outputs (drumsim.backends.base.OUTPUTS) it needs the backend to provide
    needs: ClassVar[frozenset[str]] = frozenset()

    @abstractmethod
    def start(self, ctx: RunContext) -> None:
        """Prepare for ``ctx.n_frames`` frames; take over ``ctx.previous``'s frames on resume."""

    @abstractmethod
    def record(self, k: int, frame: "Frame", impacts: Impacts | None) -> None:
        """Frame ``k`` and the contacts begun since frame k-1 (None if no recorder needs them)."""

    @abstractmethod
    def fields(self, n: int) -> dict[str, Any]:
        """Keyword arguments of :meth:`Result.from_trajectory` for the first ``n`` frames."""

    @abstractmethod
    def bytes_per_frame(self, n_balls: int) -> int:
        """Memory [B] one frame costs this recorder (in RAM, not counting streamed files)."""

    def close(self, n: int) -> None:
        """The run has ended after ``n`` frames: finish any files."""

    def config(self) -> dict[str, Any]:
        """JSON that rebuilds this recorder (:func:`recorder_from_config`), kept in ``meta``."""
        return {"type": type(self).__name__}


class FrameRecorder(Recorder):
    """Frames: the chosen per-ball ``fields`` (of positions, velocities, angles, spins) and the
    series every Result has (times, the chamber's pose and velocities, energies, chamber work,
    torque), every ``every`` seconds (default: the run's ``frame_dt``, else the scene's).

    ``path``: a folder; the per-ball fields are then written as they come into ``<field>.npy``
    files there (numpy's ``open_memmap``: a long run never holds its frames in memory, and the
    files read with ``np.load(..., mmap_mode='r')``), and the Result maps them read-only.
    A later run into the same folder replaces the files: a Result still mapping the old ones keeps
    their data, but give each run that should be saved its own folder.
    Energies are computed at every frame, so they are kept even for fields that are not.
    """

    SERIES: ClassVar[dict[str, tuple[int, ...]]] = {
        "times": (), "chamber_angle": (), "chamber_offset": (2,), "chamber_angular_velocity": (),
        "chamber_velocity": (2,), "elastic_energy": (), "chamber_work": (), "chamber_angular_impulse": (),
        "kinetic_energy_translational": (), "kinetic_energy_rotational": (), "potential_energy": (),
        "effect_work": (),
    }

    def __init__(self, fields: tuple[str, ...] | list[str] = tuple(BALL_FIELDS), every: float | None = None,
                 path: str | Path | None = None) -> None:
        fields = tuple(fields)
        unknown = [f for f in fields if f not in BALL_FIELDS]
        if unknown:
            raise RecorderError(f"FrameRecorder: fields {unknown} are unknown (allowed: {', '.join(BALL_FIELDS)})")
        if every is not None and not (isinstance(every, (int, float)) and every > 0 and math.isfinite(every)):
            raise RecorderError(f"FrameRecorder: every {every!r} s must be > 0 and finite (or None: the run's frame_dt)")
        self.ball_fields = tuple(f for f in BALL_FIELDS if f in fields)
        self.every = None if every is None else float(every)
        self.path = None if path is None else Path(path)

    def start(self, ctx: RunContext) -> None:
        f, n = ctx.n_frames, ctx.balls.n
        self._masses, self._inertias, self._g = ctx.balls.masses, ctx.balls.inertias, ctx.gravity
        self._series = {k: np.full((f,) + s, math.nan) for k, s in self.SERIES.items()}
        self._ball: dict[str, np.ndarray] = {}
        self.files: dict[str, str] = {}
        prev = ctx.previous
        in_place = set()  # fields a resumed run continues in their own files: the frames so far are there
        for name in self.ball_fields:
            shape = (f, n) + BALL_FIELDS[name]
            if self.path is None:
                self._ball[name] = np.zeros(shape)
                continue
            self.path.mkdir(parents=True, exist_ok=True)
            file = str(self.path / f"{name}.npy")
            self.files[name] = file
            if prev is not None and _same_file(prev.meta.get("streamed", {}).get(name), file):
                _npy_set_rows(file, f)  # grows it: the checkpoint's map of the first frames stays valid
                self._ball[name] = np.load(file, mmap_mode="r+")
                in_place.add(name)
                continue
            if os.path.exists(file):  # unlinked, not truncated: a Result still mapping it keeps its data
                os.remove(file)
            self._ball[name] = npy.open_memmap(file, mode="w+", dtype=np.float64, shape=shape)
        if prev is None:
            return
        k0 = prev.n_frames
        for name, arr in self._ball.items():
            if name in in_place:
                continue
            old = getattr(prev, name)
            if old is None:
                raise RecorderError(f"FrameRecorder: the checkpoint has no {name} to continue")
            arr[:k0] = old
        for name in self.SERIES:
            if name != "chamber_angular_impulse" and getattr(prev, name) is not None:  # (effect_work: newer)
                self._series[name][:k0] = getattr(prev, name)
        # the earlier frames' cumulative angular impulse, from their mean torques
        self._series["chamber_angular_impulse"][:k0] = np.concatenate(
            [[0.0], np.cumsum(prev.chamber_torque[1:] * np.diff(prev.times))])[:k0]

    def record(self, k: int, frame: "Frame", impacts: Impacts | None) -> None:
        s = self._series
        s["times"][k] = frame.time
        s["chamber_angle"][k], s["chamber_offset"][k] = frame.chamber_angle, frame.chamber_offset
        s["chamber_angular_velocity"][k], s["chamber_velocity"][k] = frame.chamber_angular_velocity, frame.chamber_velocity
        s["elastic_energy"][k], s["chamber_work"][k] = frame.elastic_energy, frame.chamber_work
        s["chamber_angular_impulse"][k] = frame.chamber_angular_impulse
        s["effect_work"][k] = frame.effect_work
        (s["kinetic_energy_translational"][k], s["kinetic_energy_rotational"][k],
         s["potential_energy"][k]) = ball_energies(self._masses, self._inertias, self._g, frame.positions,
                                                   frame.velocities, frame.spins)
        for name, arr in self._ball.items():
            arr[k] = getattr(frame, name)

    def fields(self, n: int) -> dict[str, Any]:
        out = {name: arr[:n] for name, arr in self._series.items()}
        for name in BALL_FIELDS:
            out[name] = self._ball[name][:n] if name in self._ball else None
        for arr in self._ball.values():
            if isinstance(arr, np.memmap):
                arr.flush()
        return out

    def close(self, n: int) -> None:
        """Cut the streamed files to the ``n`` frames recorded and map them read-only."""
        for name, file in self.files.items():
            arr = self._ball.pop(name)
            arr.flush()
            del arr
            _npy_set_rows(file, n)
            self._ball[name] = np.load(file, mmap_mode="r")

    def bytes_per_frame(self, n_balls: int) -> int:
        series = 8 * sum(math.prod(s) for s in self.SERIES.values())
        if self.path is not None:
            return series
        return series + 8 * n_balls * sum(math.prod(BALL_FIELDS[f]) for f in self.ball_fields)

    def config(self) -> dict[str, Any]:
        return {"type": "FrameRecorder", "fields": list(self.ball_fields), "every": self.every,
                "path": None if self.path is None else str(self.path.resolve())}


class ImpactRecorder(Recorder):
    """Impacts: a row for every contact begun at least ``min_speed`` [m/s] fast (default
    sqrt(2 g r), r the mean radius: :func:`~drumsim.result.reference_impact_speed`; 0 keeps every
    contact), and every contact, fast or slow, counted per frame, contact class and speed bin
    (:class:`~drumsim.result.ImpactHistogram`, bins ``speed_edges`` [m/s])."""

    needs: ClassVar[frozenset[str]] = frozenset({"impacts"})

    def __init__(self, min_speed: float | None = None, speed_edges: np.ndarray | None = None) -> None:
        if min_speed is not None and not (isinstance(min_speed, (int, float)) and min_speed >= 0):
            raise RecorderError(f"ImpactRecorder: min_speed {min_speed!r} m/s must be >= 0 (or None: sqrt(2 g r))")
        if speed_edges is not None:
            speed_edges = np.asarray(speed_edges, float)
            if speed_edges.ndim != 1 or len(speed_edges) < 2 or np.any(np.diff(speed_edges) <= 0):
                raise RecorderError(f"ImpactRecorder: speed_edges {speed_edges} must be increasing, at least two")
        self.min_speed = None if min_speed is None else float(min_speed)
        self.speed_edges = speed_edges

    def start(self, ctx: RunContext) -> None:
        self.speed = reference_impact_speed(ctx.balls.radii, ctx.gravity) if self.min_speed is None else self.min_speed
        self._masses = ctx.balls.masses
        self.histogram = ImpactHistogram.zeros(ctx.n_frames, self.speed_edges)
        self._rows: list[tuple[int, Impacts]] = []
        prev = ctx.previous
        if prev is None:
            return
        k0 = prev.n_frames
        if prev.impacts.min_speed > self.speed:
            raise RecorderError(f"ImpactRecorder: min_speed {self.speed:.4g} m/s is below the "
                                f"{prev.impacts.min_speed:.4g} m/s the checkpoint kept rows above")
        hist = prev.impact_histogram
        if hist is None:
            hist = ImpactHistogram.from_impacts(prev.impacts, prev.times, prev.masses, self.histogram.speed_edges)
        if not np.array_equal(hist.speed_edges, self.histogram.speed_edges):
            raise RecorderError("ImpactRecorder: speed_edges differ from the checkpoint's")
        self.histogram.counts[:k0], self.histogram.energy[:k0] = hist.counts, hist.energy
        self._rows.append((-1, prev.impacts.above(self.speed)))

    def record(self, k: int, frame: "Frame", impacts: Impacts | None) -> None:
        self.histogram.add(k, impacts, impacts.energies(self._masses))
        self._rows.append((k, impacts.select(impacts.normal_speed >= self.speed)))

    def fields(self, n: int) -> dict[str, Any]:
        rows = Impacts.concatenate([r for k, r in self._rows if k < n])
        rows.min_speed = self.speed
        h = self.histogram
        return {"impacts": rows, "impact_histogram": ImpactHistogram(h.speed_edges, h.counts[:n], h.energy[:n])}

    def bytes_per_frame(self, n_balls: int) -> int:
        one = ImpactHistogram.zeros(1, self.speed_edges)
        return one.counts.nbytes + one.energy.nbytes

    def config(self) -> dict[str, Any]:
        return {"type": "ImpactRecorder", "min_speed": getattr(self, "speed", self.min_speed),
                "speed_edges": None if self.speed_edges is None else self.speed_edges.tolist()}


def scene_parts(scene: "Scene") -> tuple[tuple[str, ...], np.ndarray]:
    """The scene's parts and the part each surface id belongs to: (names (P,), (S + R,) int, -1 for a
    surface of no part). The parts are the chamber's obstacles (round surfaces of class PART), then
    the rigid parts of ``scene.parts``, whose ball contacts carry the surface id S + their index."""
    from .initial import scene_geometry

    geom = scene_geometry(scene)
    names = [o.name for o in scene.chamber.obstacles] + [p.name for p in scene.parts]
    names = tuple(n if names.count(n) == 1 else f"{n}#{k}" for k, n in enumerate(names))
    n_obstacles = len(scene.chamber.obstacles)
    owner = np.full(geom.n_surfaces + len(scene.parts), -1, np.int64)
    first = len(geom.segments) + len(geom.concave)  # obstacles are the convex surfaces, in order
    owner[first:first + n_obstacles] = np.arange(n_obstacles)
    owner[:geom.n_surfaces][geom.surface_class != PART] = -1
    owner[geom.n_surfaces:] = n_obstacles + np.arange(len(scene.parts))
    return names, owner


class PartTally(Recorder):
    """Per part and frame interval: contacts begun on it, those at least ``min_speed`` fast
    (default sqrt(2 g r)), their impact energy 1/2 m v_n^2 [J] and the fastest (see
    :class:`~drumsim.result.PartTallies`)."""

    needs: ClassVar[frozenset[str]] = frozenset({"impacts"})

    def __init__(self, min_speed: float | None = None) -> None:
        if min_speed is not None and not (isinstance(min_speed, (int, float)) and min_speed >= 0):
            raise RecorderError(f"PartTally: min_speed {min_speed!r} m/s must be >= 0 (or None: sqrt(2 g r))")
        self.min_speed = None if min_speed is None else float(min_speed)

    def start(self, ctx: RunContext) -> None:
        self.speed = reference_impact_speed(ctx.balls.radii, ctx.gravity) if self.min_speed is None else self.min_speed
        names, self._owner = scene_parts(ctx.scene)
        self._masses = ctx.balls.masses
        self.tallies = PartTallies.zeros(ctx.n_frames, names, self.speed)
        prev = ctx.previous
        if prev is not None:
            if prev.parts is None or prev.parts.names != names:
                raise RecorderError("PartTally: the checkpoint has no tallies of these parts to continue")
            k0 = prev.n_frames
            for name in ("contacts", "impacts", "impact_energy", "max_speed"):
                getattr(self.tallies, name)[:k0] = getattr(prev.parts, name)

    def record(self, k: int, frame: "Frame", impacts: Impacts | None) -> None:
        part = self._owner[impacts.j[impacts.kind == PART]] if len(impacts) else np.zeros(0, np.int64)
        rows = impacts.select(impacts.kind == PART).select(part >= 0)
        part = part[part >= 0]
        t = self.tallies
        np.add.at(t.contacts[k], part, 1)
        np.add.at(t.impacts[k], part[rows.normal_speed >= self.speed], 1)
        np.add.at(t.impact_energy[k], part, rows.energies(self._masses))
        np.fmax.at(t.max_speed[k], part, rows.normal_speed)

    def fields(self, n: int) -> dict[str, Any]:
        t = self.tallies
        return {"parts": PartTallies(t.names, t.contacts[:n], t.impacts[:n], t.impact_energy[:n], t.max_speed[:n],
                                     t.min_speed)}

    def bytes_per_frame(self, n_balls: int) -> int:
        return 32 * len(self.tallies.names) if hasattr(self, "tallies") else 0

    def config(self) -> dict[str, Any]:
        return {"type": "PartTally", "min_speed": getattr(self, "speed", self.min_speed)}


class PartRecorder(Recorder):
    """Rigid parts (``Scene.parts``): their motion at every frame, the normal impulse and sliding work
    sum F_n |v_t| dt per perimeter cell, contact class and frame interval (:class:`PartRecord`), and a
    row for every part contact begun at least ``min_speed`` fast (:class:`PartContacts`; default a
    tenth of sqrt(2 g r), so that the high-energy tail is resolved from every event that can be in it).

    Memory: 48 B per part per frame (motion) + 48 B per perimeter cell per frame (two sums of three
    classes; a rectangle with rounded corners has 120 cells) + 88 B per kept row."""

    needs: ClassVar[frozenset[str]] = frozenset({"parts"})
    DEFAULT_FRACTION = 0.1

    def __init__(self, min_speed: float | None = None) -> None:
        if min_speed is not None and not (isinstance(min_speed, (int, float)) and min_speed >= 0):
            raise RecorderError(f"PartRecorder: min_speed {min_speed!r} m/s must be >= 0 (or None: 0.1 sqrt(2 g r))")
        self.min_speed = None if min_speed is None else float(min_speed)

    def start(self, ctx: RunContext) -> None:
        from .parts import scene_parts_arrays

        sp = scene_parts_arrays(ctx.scene)
        if self.min_speed is not None:
            self.speed = self.min_speed
        elif ctx.balls.n:
            self.speed = self.DEFAULT_FRACTION * reference_impact_speed(ctx.balls.radii, ctx.gravity)
        else:
            self.speed = 0.0
        f, p, c = ctx.n_frames, sp.n, sp.n_cells
        cells = [(cl.kind, cl.s0, cl.length) for cl in sp.cells]
        self.record_ = PartRecord(
            sp.names, sp.free.copy(), sp.mass.copy(), sp.inertia.copy(), np.full((f, p, 2), np.nan),
            np.full((f, p), np.nan), np.full((f, p, 2), np.nan), np.full((f, p), np.nan), np.zeros((f, 3, c)),
            np.zeros((f, 3, c)), sp.cell_part.copy(), np.concatenate([k for k, _, _ in cells]).astype(np.int64),
            np.concatenate([s for _, s, _ in cells]), np.concatenate([ln for _, _, ln in cells]),
            np.asarray(ctx.gravity, float).copy())
        self._rows: list[tuple[int, PartContacts]] = []
        prev = ctx.previous
        if prev is not None:
            if prev.part_record is None or prev.part_record.names != sp.names:
                raise RecorderError("PartRecorder: the checkpoint has no record of these parts to continue")
            k0 = prev.n_frames
            for name in ("positions", "angles", "velocities", "spins", "impulse", "sliding_work"):
                getattr(self.record_, name)[:k0] = getattr(prev.part_record, name)
            self._rows.append((-1, prev.part_contacts))

    def record(self, k: int, frame: "Frame", impacts: Impacts | None) -> None:
        pf, rec = frame.parts, self.record_
        rec.positions[k], rec.angles[k], rec.velocities[k], rec.spins[k] = (pf.positions, pf.angles, pf.velocities,
                                                                             pf.spins)
        if pf.cells is not None:
            rec.impulse[k], rec.sliding_work[k] = pf.cells[:, :, 0], pf.cells[:, :, 1]
        if pf.contacts is not None:
            self._rows.append((k, pf.contacts.select(pf.contacts.normal_speed >= self.speed)))

    def fields(self, n: int) -> dict[str, Any]:
        r = self.record_
        rows = PartContacts.concatenate([x for k, x in self._rows if k < n])
        rows.min_speed = self.speed
        cut = {name: getattr(r, name)[:n] for name in ("positions", "angles", "velocities", "spins", "impulse",
                                                        "sliding_work")}
        return {"part_record": dataclasses.replace(r, **cut), "part_contacts": rows}

    def bytes_per_frame(self, n_balls: int) -> int:
        if not hasattr(self, "record_"):
            return 0
        return 48 * len(self.record_.names) + 48 * len(self.record_.cell_part)

    def config(self) -> dict[str, Any]:
        return {"type": "PartRecorder", "min_speed": getattr(self, "speed", self.min_speed)}


RECORDERS: dict[str, type[Recorder]] = {c.__name__: c for c in (FrameRecorder, ImpactRecorder, PartTally,
                                                                 PartRecorder)}


def default_recorders(scene: "Scene", backend: type["Backend"]) -> list[Recorder]:
    """Every field at the frame interval; impact rows above sqrt(2 g r) and the rest binned, and a
    tally per part if the scene has parts (both only if the backend provides impacts)."""
    out: list[Recorder] = [FrameRecorder()]
    if "impacts" in backend.provides:
        out.append(ImpactRecorder())
        if scene.chamber.obstacles or scene.parts:
            out.append(PartTally())
    if scene.parts and "parts" in backend.provides:
        out.append(PartRecorder())
    return out


def recorder_from_config(config: dict[str, Any]) -> Recorder:
    """The recorder :meth:`Recorder.config` describes."""
    kw = dict(config)
    kind = kw.pop("type", None)
    if kind not in RECORDERS:
        raise RecorderError(f"recorder type {kind!r} is unknown (known: {', '.join(RECORDERS)})")
    return RECORDERS[kind](**kw)


def check_recorders(recorders: list[Recorder], backend: type["Backend"]) -> None:
    """Refuse, before the first step, a recorder that needs an output the backend lacks."""
    from .backends import available_backends, get_backend

    for rec in recorders:
        missing = sorted(rec.needs - backend.provides)
        if not missing:
            continue
        others = []
        for name in available_backends():
            try:
                if name != backend.name and rec.needs <= get_backend(name).provides:
                    others.append(name)
            except Exception:  # an unimportable third-party backend does not block the message
                continue
        hint = f"; use backend={others[0]!r}" if others else ""
        raise BackendError(f"backend '{backend.name}' does not provide {', '.join(missing)}, which "
                           f"{type(rec).__name__} needs (provides: {', '.join(sorted(backend.provides)) or 'none'})"
                           f"{hint}")


def _npy_set_rows(path: str, rows: int) -> None:
    """Set the first dimension of the ``.npy`` file ``path`` to ``rows``, in place: numpy leaves
    room in the header for the growing axis, so the data does not move; the file is cut or
    extended (with zeros) to match."""
    read, write = {(1, 0): (npy.read_array_header_1_0, npy.write_array_header_1_0),
                   (2, 0): (npy.read_array_header_2_0, npy.write_array_header_2_0)}[version_of(path)]
    with open(path, "r+b") as fh:
        npy.read_magic(fh)
        shape, fortran, dtype = read(fh)
        offset = fh.tell()
        fh.seek(0)
        write(fh, {"descr": npy.dtype_to_descr(dtype), "fortran_order": fortran, "shape": (rows,) + tuple(shape[1:])})
        if fh.tell() != offset:
            raise RecorderError(f"{path}: the .npy header cannot be rewritten in place")
        fh.truncate(offset + rows * dtype.itemsize * math.prod(shape[1:]))


def version_of(path: str) -> tuple[int, int]:
    """The format version of the ``.npy`` file ``path``."""
    with open(path, "rb") as fh:
        return npy.read_magic(fh)


def _same_file(a: str | None, b: str) -> bool:
    return a is not None and os.path.exists(a) and os.path.samefile(a, b)
