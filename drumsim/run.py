"""The one time loop: a scene, a backend, recorders, progress, health, interrupt, checkpoint.

Order of operations in :func:`run`:

1. resolve the scene (a :class:`Scene`, a bundled name or a path), the backend class and the
   recorders (:mod:`drumsim.recorders`); on resume, refuse values that conflict with the checkpoint;
2. refuse effects the backend cannot simulate, recorders needing outputs it does not provide,
   bad durations, seeds, options, a too-large ``dt``, output paths that cannot be written, and a
   plan past the budget (:data:`drumsim.plan.BUDGET`: balls before placing them, then steps and
   memory) unless ``allow_long``;
3. place the balls (seeded) and let the backend settle them with the chamber at rest;
4. for each frame time t_k = k frame_dt <= duration, k = 0..F-1: advance the backend to t_k,
   hand its frame and the contacts begun since the last frame to every recorder, then to the
   health monitor (:mod:`drumsim.health`), which stops the run on a breach;
5. assemble the recorders' fields with :meth:`Result.from_trajectory` (energies there, once, for
   every backend); ``meta['health']`` holds the monitor's worst figures.

Ctrl-C (while settling too) stops the loop and returns what was simulated so far
(``meta['interrupted']``); an error inside the backend, or a health breach, is raised with the
frames so far attached as ``error.partial_result``. With ``checkpoint=PATH`` the result so far and
the backend's state (where it can give one) are written every ``checkpoint_every`` simulated
seconds, as ONE file, atomically (temporary file, fsync, rename: a kill at any moment leaves the
previous checkpoint whole), and ``run(resume=PATH)`` continues it (give ``duration`` to run on
past the original end). The state carries a fingerprint of the run (scene, backend, seed,
options, frame interval, step) and of the frames it pairs with; a resume checks both, and that the
restored backend gives back the checkpoint's last frame exactly, before the first step. A
checkpoint always ends at a recorded frame: on Ctrl-C it holds the frames so far and the backend
state as it was at the last of them, never a state caught part-way through a step.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import time as _time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .backends import check_scene, get_backend
from .backends.base import Backend
from .errors import BackendError, HealthError, RecorderError, ResultFileError, RunError, SceneError, TimeStepError
from .health import HealthLimits, HealthMonitor
from .initial import initial_balls
from .recorders import (FrameRecorder, Recorder, RunContext, check_recorders, default_recorders,
                        recorder_from_config)
from .result import ContactForces, Result, _json_default, load_result, write_npz
from .scene import Scene, load_scene

#: The backend a run uses when none is given (and the run resumes nothing).
DEFAULT_BACKEND = "hertz"


def run(
    scene: Scene | str | Path | None = None,
    backend: str | type[Backend] | None = None,
    duration: float | None = None,
    frame_dt: float | None = None,
    dt: float | None = None,
    seed: int | None = None,
    progress: bool | None = None,
    options: dict[str, Any] | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_every: float | None = None,
    resume: str | Path | None = None,
    recorders: list[Recorder] | None = None,
    health: HealthLimits | bool | None = None,
    allow_long: bool = False,
) -> Result:
    """Simulate ``scene`` on ``backend`` (a registered name or a Backend subclass; default
    'hertz') and return the :class:`Result`.

    duration, frame_dt: simulated seconds to run and between recorded frames (default: the
    scene's; a FrameRecorder's ``every`` sets frame_dt too). dt: time step [s] (default: the
    backend's automatic, stable choice). seed: of the placement (default 0). progress: show a
    progress bar (default: when stderr is a terminal or this is a notebook kernel,
    :mod:`drumsim.progress`). options: backend knobs (see ``get_backend(name).options``).
    recorders: what to keep (:mod:`drumsim.recorders`; default
    :func:`~drumsim.recorders.default_recorders`; a FrameRecorder of every field is added if none is
    given). health: the limits of the health monitor (:class:`~drumsim.health.HealthLimits`;
    ``False`` records the figures but never stops). allow_long: run a plan past the budget.
    resume: a checkpoint to continue; scene, backend, seed, options, frame_dt, dt and the
    recorders are the checkpoint's (giving a different one is refused), ``duration`` too unless given.
    """
    previous: Result | None = None
    state: dict[str, np.ndarray] | None = None
    if resume is not None:
        previous, state = load_checkpoint(resume)
        _refuse_conflicts(resume, previous, scene=scene, backend=backend, seed=seed, options=options,
                          frame_dt=frame_dt, dt=dt)
        scene = previous.scene
        m = previous.meta
        backend, seed, options, frame_dt = m["backend"], m["seed"], m["options"], m["frame_dt"]
        dt = m["dt"] if m.get("dt_requested") else None  # else the backend chooses again, as it did
        if duration is None:
            duration = m["duration"]
        if recorders is None and "recorders" in m:
            recorders = [recorder_from_config(c) for c in m["recorders"]]
        if previous.n_frames == 0:  # interrupted while settling: start again with its settings
            previous, state = None, None
    backend = DEFAULT_BACKEND if backend is None else backend
    seed = _seed(0 if seed is None else seed)
    if scene is None:
        scene = "rolling"
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    cls = get_backend(backend)
    from .fidelity import resolve

    scene, options, fidelity = resolve(scene, cls.name, options)  # options={"fidelity": NAME}: a preset
    check_scene(scene, cls)
    if checkpoint is not None:
        check_output_path(checkpoint, "checkpoint")
    limits = _health_limits(health)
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
    from .plan import check_budget

    check_budget(cls.name, balls=scene.n_balls, allow_long=allow_long)
    balls = initial_balls(scene, seed)
    sim = cls(scene, balls, dt=dt, options=options)
    if frame_dt < sim.dt:
        raise TimeStepError(f"frame_dt {frame_dt:.4g} s is below the time step {sim.dt:.4g} s of backend "
                           f"'{cls.name}' (allowed: frame_dt >= dt); frames would repeat")
    n_frames = frame_count(duration, frame_dt)
    settle_time = scene.initial.settle_duration if previous is None else 0.0
    memory = n_frames * sum(r.bytes_per_frame(balls.n) for r in recorders) + 32.0 * balls.n
    check_budget(cls.name, balls=balls.n, steps=(settle_time + duration - (previous.times[-1] if previous else 0.0))
                 / sim.dt, dt=sim.dt, memory=memory, allow_long=allow_long, why_dt=_why_dt(sim),
                 memory_hint="stream them to disk (recorders=[FrameRecorder(path='run.frames')], drumsim run "
                             "--frames-to DIR), keep fewer fields or frames (frame_dt)")

    if previous is None:
        from .plan import warn_if_long

        warn_if_long(scene, cls.name, duration, frame_dt, dt, seed, options, balls.n, sim.dt)

    gravity = np.asarray(scene.gravity, float) if "gravity" in scene.effects else np.zeros(2)
    ctx = RunContext(scene=scene, balls=balls, n_frames=n_frames, frame_dt=frame_dt, gravity=gravity,
                     previous=previous)
    for rec in recorders:
        rec.start(ctx)
    sim.request(frozenset().union(*(r.needs for r in recorders)))
    monitor = HealthMonitor(scene, balls, sim, limits)
    take_impacts = "impacts" in cls.provides  # drained every frame, kept if a recorder reads them
    take_parts = "parts" in cls.provides and bool(scene.parts)  # likewise the part contacts
    can_checkpoint = "checkpoint" in cls.provides
    wall_start = _time.perf_counter()
    settle_wall = previous.meta.get("settle_wall_time", 0.0) if previous is not None else 0.0
    first = 0 if previous is None else previous.n_frames
    done = first  # frames recorded by every recorder
    # finished contacts, from a backend that records them (hertz option record_contact_forces)
    contacts = [previous.contact_forces] if previous is not None and previous.contact_forces is not None else []
    bar = None
    interrupted = False
    settling = previous is None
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
                "bytes_per_frame": {type(r).__name__: r.bytes_per_frame(balls.n) for r in recorders},
                "health": monitor.summary()}
        streamed = {name: file for r in recorders for name, file in getattr(r, "files", {}).items()}
        if streamed:
            meta["streamed"] = streamed
        return Result.from_trajectory(radii=balls.radii, species=balls.species, masses=balls.masses,
                                      inertias=balls.inertias, gravity=gravity, meta=meta, **kw)

    try:
        if previous is None:
            sim.settle(scene.initial.settle_duration)
            settle_wall = _time.perf_counter() - wall_start
        else:
            if state is None:
                raise BackendError(f"checkpoint {resume} has no backend state to continue from (backend "
                                   f"'{cls.name}' does not provide 'checkpoint')")
            sim.restore(state)
            _check_restored(resume, sim, previous)
            monitor.resume(previous.meta.get("health"), previous)
        settling = False
        bar = _progress_bar(progress, duration, first * frame_dt)
        for k in range(first, n_frames):
            sim.advance(k * frame_dt)
            frame = sim.frame()
            impacts = sim.take_impacts() if take_impacts else None
            if take_parts:
                frame.parts.contacts, frame.parts.cells = sim.take_part_contacts()
            for rec in recorders:
                rec.record(k, frame, impacts)
            _take_contact_forces(sim, contacts)
            done = k + 1
            monitor.check(frame)  # after recording: a breaching frame stays in the partial result
            if last_good:
                last_good[0] = _state_or_none(sim, can_checkpoint)
            if bar is not None:
                bar.update(frame_dt if k else 0.0)
            if checkpoint is not None and (k + 1) % every == 0 and k + 1 < n_frames:
                save_checkpoint(checkpoint, finish(False, final=False), last_good[0])
    except KeyboardInterrupt:
        interrupted = True
        when = "while settling, before t = 0" if settling else f"at t = {sim.time:.6g} s"
        warnings.warn(f"run interrupted {when}; returning the {done - first} frames so far"
                      + (f" (the checkpoint {checkpoint} restarts it)" if settling and checkpoint else ""),
                      stacklevel=2)
    except Exception as exc:
        if isinstance(exc, HealthError) and exc.breach is not None:
            monitor.record(exc.breach)  # a breach the backend's own guard found between frames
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
        if interrupted and (done > first or settling):
            save_checkpoint(checkpoint, result, last_good[0] if not settling else None)
        elif not interrupted:
            save_checkpoint(checkpoint, result, _state_or_none(sim, can_checkpoint))
    return result


def _health_limits(health: HealthLimits | bool | None) -> HealthLimits:
    if health is None or health is True:
        return HealthLimits()
    if health is False:
        return HealthLimits(stop=False)
    if isinstance(health, HealthLimits):
        return health
    raise RunError(f"health {health!r} must be a HealthLimits, True or False")


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
        raise RunError(f"seed {seed!r} must be a whole number in [0, 2^63)")
    return int(seed)


def _why_dt(sim: Backend) -> str:
    get = getattr(sim, "time_step_bounds", None)
    if get is None:
        return ""
    bounds, _ = get()
    return f"limited by {min(bounds, key=bounds.get)}" if bounds else ""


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
    except (TypeError, ValueError, OverflowError):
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
    from .progress import progress_bar

    return progress_bar(progress, duration, initial=start, unit="sim s", unit_scale=False, desc="drumsim",
                        bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}]")


# --- output paths ---------------------------------------------------------------------------------


def check_output_path(path: str | Path, what: str) -> Path:
    """Refuse, before a run, a ``path`` it could not write at the end: a folder, a missing or
    unwritable folder (probed by creating and removing a file there). Raises RunError."""
    path = Path(path)
    if path.is_dir():
        raise RunError(f"{what} {path} is a folder (give a file path)")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise RunError(f"{what} {path}: the folder {folder} does not exist")
    probe = folder / f".{path.name}.{os.getpid()}.probe"
    try:
        with open(probe, "wb"):
            pass
        probe.unlink()
    except OSError as exc:
        raise RunError(f"{what} {path}: cannot write in {folder} ({exc.strerror or exc})") from None
    return path


# --- checkpoints ----------------------------------------------------------------------------------


def _state_path(path: str | Path) -> Path:
    """Where drumsim before issue 17 wrote a checkpoint's backend state, beside its frames."""
    path = Path(path)
    return path.with_name(path.stem + ".state.npz")


def run_fingerprint(meta: dict[str, Any]) -> str:
    """SHA-256 of what makes a run this run: scene, backend, seed, options, frame interval and the
    requested step (an automatic step is the backend's, from these)."""
    ident = {k: meta.get(k) for k in ("scene", "backend", "seed", "options", "frame_dt", "dt_requested")}
    if meta.get("dt_requested"):
        ident["dt"] = meta.get("dt")
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=_json_default).encode()).hexdigest()


def frames_fingerprint(result: Result) -> dict[str, Any]:
    """The frames a state pairs with: their count, last time, and a SHA-256 of the last frame."""
    h = hashlib.sha256()
    if result.n_frames:
        for name in ("positions", "velocities", "spins", "chamber_work", "times"):
            a = getattr(result, name)
            if a is not None:
                h.update(np.ascontiguousarray(a[-1], dtype=np.float64).tobytes())
    return {"frames": result.n_frames, "time": float(result.times[-1]) if result.n_frames else None,
            "last_frame": h.hexdigest()}


def save_checkpoint(path: str | Path, result: Result, state: dict[str, np.ndarray] | None) -> Path:
    """Write the result so far and, if the backend gave one, its state at the result's last frame,
    with their fingerprints, as one file written atomically (:func:`drumsim.result.write_npz`)."""
    path = Path(path)
    arrays = result.to_arrays(path.parent)
    if state is not None:
        arrays.update({f"state.{k}": np.asarray(v) for k, v in state.items()})
        arrays["state_json"] = np.array(json.dumps({"run": run_fingerprint(result.meta), **frames_fingerprint(result)}))
    write_npz(path, arrays)
    _state_path(path).unlink(missing_ok=True)  # an older drumsim's state beside it would pair wrongly
    return path


def load_checkpoint(path: str | Path) -> tuple[Result, dict[str, np.ndarray] | None]:
    """The result and backend state of a checkpoint, checked against each other (ResultFileError,
    RunError). A checkpoint written before issue 17 keeps its state beside it (``.state.npz``,
    no fingerprint): that state is checked when restored (:func:`_check_restored`)."""
    result = load_result(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            state = {k[len("state."):]: data[k] for k in data.files if k.startswith("state.")}
            stamp = json.loads(str(data["state_json"])) if "state_json" in data.files else None
    except (OSError, ValueError, KeyError, EOFError, json.JSONDecodeError) as exc:
        raise ResultFileError(f"checkpoint {path}: its backend state cannot be read ({type(exc).__name__}: {exc})") from None
    if state:
        if stamp is None:
            raise RunError(f"checkpoint {path}: its backend state has no fingerprint; it cannot be checked "
                           "against the frames")
        _check_fingerprint(path, result, stamp)
        return result, state
    sp = _state_path(path)
    if not sp.exists():
        return result, None
    try:
        with np.load(sp, allow_pickle=False) as data:
            return result, {k: data[k] for k in data.files}
    except (OSError, ValueError, KeyError, EOFError, Exception) as exc:
        raise ResultFileError(f"checkpoint state {sp} is not readable (truncated or corrupted?): "
                              f"{type(exc).__name__}: {exc}") from None


def _check_fingerprint(path, result: Result, stamp: dict[str, Any]) -> None:
    if stamp.get("run") != run_fingerprint(result.meta):
        raise RunError(f"checkpoint {path}: its backend state belongs to another run (scene, backend, seed or "
                       "options differ from its frames'); it cannot be resumed")
    now = frames_fingerprint(result)
    if stamp.get("frames") != now["frames"] or stamp.get("last_frame") != now["last_frame"]:
        raise RunError(f"checkpoint {path}: its backend state is of frame {stamp.get('frames')} "
                       f"(t = {stamp.get('time')} s), its frames end at frame {now['frames']} (t = {now['time']} s); "
                       "a stale state would repeat or skip steps, so it is refused")


def _check_restored(path, sim: Backend, previous: Result) -> None:
    """The restored backend must give back the checkpoint's last frame exactly, else its state is
    another run's or another frame's."""
    f = sim.frame()
    k = previous.n_frames - 1
    same = f.time == previous.times[k]
    for name in ("positions", "velocities", "spins"):
        rec = getattr(previous, name)
        if rec is not None:
            same = same and np.array_equal(np.asarray(getattr(f, name)), rec[k])
    if np.isfinite(previous.chamber_work[k]):
        same = same and f.chamber_work == previous.chamber_work[k]
    if not same:
        raise RunError(f"checkpoint {path}: the backend state does not give back its last frame (t = "
                       f"{previous.times[k]:.6g} s; restored: t = {f.time:.6g} s): it belongs to another run or "
                       "another frame of this one, so it is refused")


def _refuse_conflicts(path, previous: Result, **given: Any) -> None:
    """Refuse values given beside ``resume`` that are not the checkpoint's."""
    m = previous.meta
    bad = []
    if given["scene"] is not None:
        scene = given["scene"] if isinstance(given["scene"], Scene) else load_scene(given["scene"])
        if scene != previous.scene:
            bad.append(f"scene '{scene.name}' (the checkpoint's is '{previous.scene.name}'"
                       f"{', with other values' if scene.name == previous.scene.name else ''})")
    if given["backend"] is not None:
        name = given["backend"] if isinstance(given["backend"], str) else getattr(given["backend"], "name", "")
        if name != m["backend"]:
            bad.append(f"backend '{name}' (the checkpoint's is '{m['backend']}')")
    if given["seed"] is not None and given["seed"] != m["seed"]:
        bad.append(f"seed {given['seed']!r} (the checkpoint's is {m['seed']})")
    if given["options"] is not None:
        try:
            resolved = get_backend(m["backend"]).resolve_options(given["options"])
        except BackendError as exc:
            raise RunError(f"resume {path}: {exc}") from None
        if json.loads(json.dumps(resolved, default=_json_default)) != m["options"]:
            bad.append(f"options {given['options']!r} (the checkpoint's are {m['options']!r})")
    if given["frame_dt"] is not None and _seconds(given["frame_dt"], "frame_dt") != m["frame_dt"]:
        bad.append(f"frame_dt {given['frame_dt']} s (the checkpoint's is {m['frame_dt']} s)")
    if given["dt"] is not None and not (m.get("dt_requested") and _seconds(given["dt"], "dt") == m["dt"]):
        bad.append(f"dt {given['dt']} s (the checkpoint's is {m['dt']:.6g} s, "
                   f"{'requested' if m.get('dt_requested') else 'automatic'})")
    if bad:
        raise RunError(f"resume {path}: " + "; ".join(bad) + ". A resumed run continues the checkpoint's scene, "
                       "backend, seed, options, frame_dt and dt; give none of them, or the same")
