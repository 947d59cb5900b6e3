"""The one time loop: a scene, a backend, recorders, progress, interrupt, checkpoint.

Order of operations in :func:`run`:

1. resolve the scene (a :class:`Scene`, a bundled name or a path), the backend class and the
   recorders (:mod:`drumsim.recorders`);
2. refuse effects the backend cannot simulate, recorders needing outputs it does not provide,
   bad durations, bad options, a too-large ``dt``;
3. place the balls (seeded) and let the backend settle them with the chamber at rest;
4. for each frame time t_k = k frame_dt <= duration, k = 0..F-1: advance the backend to t_k,
   hand its frame and the contacts begun since the last frame to every recorder;
5. assemble the recorders' fields with :meth:`Result.from_trajectory` (energies there, once, for
   every backend).

Ctrl-C stops the loop and returns what was simulated so far (``meta['interrupted']``); an error
inside the backend is raised with the frames so far attached as ``error.partial_result``. With
``checkpoint=PATH`` the result so far (and the backend's state, where it can give one) is written
every ``checkpoint_every`` simulated seconds, and ``run(resume=PATH)`` continues from it (give
``duration`` to run on past the original end). A checkpoint always ends at a recorded frame: on
Ctrl-C it holds the frames so far and the backend state as it was at the last of them, never a
state caught part-way through a step.
"""
from __future__ import annotations

import math
import platform
import sys
import time as _time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .backends import check_scene, get_backend
from .backends.base import Backend
from .errors import BackendError, RecorderError, SceneError, TimeStepError
from .initial import initial_balls
from .recorders import (FrameRecorder, Recorder, RunContext, check_recorders, default_recorders,
                        recorder_from_config)
from .result import ContactForces, Result, load_result
from .scene import Scene, load_scene


def run(
    scene: Scene | str | Path | None = None,
    backend: str | type[Backend] = "hertz",
    duration: float | None = None,
    frame_dt: float | None = None,
    dt: float | None = None,
    seed: int = 0,
    progress: bool | None = None,
    options: dict[str, Any] | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_every: float | None = None,
    resume: str | Path | None = None,
    recorders: list[Recorder] | None = None,
) -> Result:
    """Simulate ``scene`` on ``backend`` (a registered name or a Backend subclass) and return the
    :class:`Result`.

    duration, frame_dt: simulated seconds to run and between recorded frames (default: the
    scene's; a FrameRecorder's ``every`` sets frame_dt too). dt: time step [s] (default: the
    backend's automatic, stable choice). progress: show a progress bar (default: when stderr is a
    terminal). options: backend knobs (see ``get_backend(name).options``). recorders: what to keep
    (:mod:`drumsim.recorders`; default :func:`~drumsim.recorders.default_recorders`; a FrameRecorder
    of every field is added if none is given). resume: a checkpoint to continue; backend, seed,
    options, frame_dt, dt and the recorders are taken from it, ``duration`` too unless given.
    """
    previous: Result | None = None
    state: dict[str, np.ndarray] | None = None
    if resume is not None:
        previous, state = _load_checkpoint(resume)
        scene = previous.scene
        m = previous.meta
        backend, seed, options, frame_dt = m["backend"], m["seed"], m["options"], m["frame_dt"]
        dt = m["dt"] if m.get("dt_requested") else None  # else the backend chooses again, as it did
        if duration is None:
            duration = m["duration"]
        if recorders is None and "recorders" in m:
            recorders = [recorder_from_config(c) for c in m["recorders"]]
    if scene is None:
        scene = "rolling"
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    cls = get_backend(backend)
    from .fidelity import resolve

    scene, options, fidelity = resolve(scene, cls.name, options)  # options={"fidelity": NAME}: a preset
    check_scene(scene, cls)
    recorders = default_recorders(scene, cls) if recorders is None else list(recorders)
    frames_rec = [r for r in recorders if isinstance(r, FrameRecorder)]
    if len(frames_rec) > 1:
        raise RecorderError(f"recorders: {len(frames_rec)} FrameRecorders given (allowed: one; it sets the frames)")
    if not frames_rec:
        recorders.insert(0, FrameRecorder())
    elif frames_rec[0].every is not None:
        if frame_dt is not None and previous is None and _seconds(frame_dt, "frame_dt") != frames_rec[0].every:
            raise RecorderError(f"frame_dt {frame_dt} s and FrameRecorder(every={frames_rec[0].every}) differ "
                                "(allowed: one of them, or both equal)")
        frame_dt = frames_rec[0].every
    check_recorders(recorders, cls)
    duration = scene.duration if duration is None else _seconds(duration, "duration")
    frame_dt = scene.frame_dt if frame_dt is None else _seconds(frame_dt, "frame_dt")
    if not (duration > 0 and math.isfinite(duration)):
        raise SceneError(f"duration {duration} s must be > 0 and finite")
    if not (0 < frame_dt <= duration):
        raise SceneError(f"frame_dt {frame_dt} s must be in (0, duration = {duration} s]")
    dt = None if dt is None else _seconds(dt, "dt")
    if dt is not None and not (dt > 0 and math.isfinite(dt)):
        raise TimeStepError(f"dt {dt} s must be > 0 and finite (or None: the backend's stable choice)")
    if previous is not None and frame_count(duration, frame_dt) < previous.n_frames:
        # compare frame counts, not times: backends land a frame up to one step past its time
        raise SceneError(f"duration {duration} s is shorter than the {previous.times[-1]:.6g} s the "
                         f"checkpoint {resume} already holds")
    balls = initial_balls(scene, seed)
    sim = cls(scene, balls, dt=dt, options=options)
    if frame_dt < sim.dt:
        raise TimeStepError(f"frame_dt {frame_dt:.4g} s is below the time step {sim.dt:.4g} s of backend "
                           f"'{cls.name}' (allowed: frame_dt >= dt); frames would repeat")

    if previous is None:
        from .plan import warn_if_long

        warn_if_long(scene, cls.name, duration, frame_dt, dt, seed, options, balls.n, sim.dt)

    n_frames = frame_count(duration, frame_dt)
    gravity = np.asarray(scene.gravity, float) if "gravity" in scene.effects else np.zeros(2)
    ctx = RunContext(scene=scene, balls=balls, n_frames=n_frames, frame_dt=frame_dt, gravity=gravity,
                     previous=previous)
    for rec in recorders:
        rec.start(ctx)
    sim.request(frozenset().union(*(r.needs for r in recorders)))
    take_impacts = "impacts" in cls.provides  # drained every frame, kept if a recorder reads them
    can_checkpoint = "checkpoint" in cls.provides
    wall_start = _time.perf_counter()
    settle_wall = previous.meta.get("settle_wall_time", 0.0) if previous is not None else 0.0
    if previous is None:
        sim.settle(scene.initial.settle_duration)
        settle_wall = _time.perf_counter() - wall_start
        first = 0
    else:
        if state is None:
            raise BackendError(f"checkpoint {resume} has no backend state to continue from")
        sim.restore(state)
        first = previous.n_frames
    done = first  # frames recorded by every recorder
    # finished contacts, from a backend that records them (hertz option record_contact_forces)
    contacts = [previous.contact_forces] if previous is not None and previous.contact_forces is not None else []
    bar = _progress_bar(progress, duration, first * frame_dt)
    interrupted = False
    # With a checkpoint, the backend state at the last recorded frame, so that a checkpoint written
    # on Ctrl-C pairs the frames so far with the state they end in (an interrupt inside advance()
    # can leave the backend part-way through a step).
    last_good: list = [None] if checkpoint is not None else []
    every = max(1, int(round((checkpoint_every or max(duration / 10, frame_dt)) / frame_dt)))
    meta_base = dict(backend=cls.name, seed=seed, duration=duration, frame_dt=frame_dt,
                     dt_requested=dt is not None, options=sim.option_values,
                     fidelity=fidelity or (previous.meta.get("fidelity") if previous is not None else None))

    def finish(complete: bool, final: bool = True) -> Result:
        if final:
            for rec in recorders:
                rec.close(done)
        kw: dict[str, Any] = {}
        for rec in recorders:
            kw.update(rec.fields(done))
        if contacts:
            kw["contact_forces"] = ContactForces.concatenate(contacts)
        meta = {**meta_base, **_backend_meta(sim), "steps": sim.steps,
                "wall_time": _time.perf_counter() - wall_start + (previous.meta["wall_time"] if previous else 0.0),
                "settle_wall_time": settle_wall,  # s of wall_time before t = 0: loading compiled code, settling
                "complete": complete, "interrupted": interrupted,
                "provides": sorted(cls.provides), "recorders": [r.config() for r in recorders],
                "bytes_per_frame": {type(r).__name__: r.bytes_per_frame(balls.n) for r in recorders}}
        streamed = {name: file for r in recorders for name, file in getattr(r, "files", {}).items()}
        if streamed:
            meta["streamed"] = streamed
        return Result.from_trajectory(radii=balls.radii, species=balls.species, masses=balls.masses,
                                      inertias=balls.inertias, gravity=gravity, meta=meta, **kw)

    try:
        for k in range(first, n_frames):
            sim.advance(k * frame_dt)
            frame = sim.frame()
            impacts = sim.take_impacts() if take_impacts else None
            for rec in recorders:
                rec.record(k, frame, impacts)
            _take_contact_forces(sim, contacts)
            done = k + 1
            if last_good:
                last_good[0] = _state_or_none(sim, can_checkpoint)
            if bar is not None:
                bar.update(frame_dt if k else 0.0)
            if checkpoint is not None and (k + 1) % every == 0 and k + 1 < n_frames:
                _save_checkpoint(checkpoint, finish(False, final=False), last_good[0])
    except KeyboardInterrupt:
        interrupted = True
        warnings.warn(f"run interrupted at t = {sim.time:.6g} s; returning the {done - first} frames so far",
                      stacklevel=2)
    except Exception as exc:
        try:
            exc.partial_result = finish(False)  # type: ignore[attr-defined]
        except Exception:  # a failing backend may not give its meta; the first error is what matters
            pass
        raise
    finally:
        if bar is not None:
            bar.close()
    result = finish(not interrupted)
    if checkpoint is not None:
        if interrupted and done > first:
            _save_checkpoint(checkpoint, result, last_good[0])
        elif not interrupted:
            _save_checkpoint(checkpoint, result, _state_or_none(sim, can_checkpoint))
    return result


def _take_contact_forces(sim: Backend, into: list[ContactForces]) -> None:
    take = getattr(sim, "take_contact_forces", None)
    table = take() if take is not None else None
    if table is not None:
        into.append(table)


def frame_count(duration: float, frame_dt: float) -> int:
    """Number of frames at t_k = k frame_dt, k = 0, 1, ..., with t_k <= duration (to a relative
    1e-9, so that 1.0 s in frames of 0.1 s gives 11 frames despite rounding)."""
    return int(math.floor(duration / frame_dt * (1.0 + 1e-9))) + 1


def _seconds(value: Any, name: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{name} {value!r} must be a number of seconds") from None


def _state_or_none(sim: Backend, can_checkpoint: bool) -> dict[str, np.ndarray] | None:
    if not can_checkpoint:
        return None
    return {k: np.array(v, copy=True) for k, v in sim.state().items()}


def _backend_meta(sim: Backend) -> dict[str, Any]:
    from . import __version__

    meta = sim.meta()
    meta.setdefault("effects", list(sim.scene.effects))
    meta.update(dt=sim.dt, drumsim_version=__version__, python=platform.python_version(),
                scene=sim.scene.to_dict())
    return meta


def _progress_bar(progress: bool | None, duration: float, start: float):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=duration, initial=start, unit="sim s", unit_scale=False, desc="drumsim",
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}]")


def _state_path(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.stem + ".state.npz")


def _save_checkpoint(path: str | Path, result: Result, state: dict[str, np.ndarray] | None) -> None:
    """Write the result so far and, if the backend gave one, its state at the result's last frame."""
    result.save(path)
    sp = _state_path(path)
    if state is None:
        sp.unlink(missing_ok=True)  # never pair these frames with an older run's state
        return
    with open(sp, "wb") as fh:
        np.savez(fh, **state)


def _load_checkpoint(path: str | Path) -> tuple[Result, dict[str, np.ndarray] | None]:
    result = load_result(path)
    sp = _state_path(path)
    if not sp.exists():
        return result, None
    with np.load(sp, allow_pickle=False) as data:
        return result, {k: data[k] for k in data.files}
