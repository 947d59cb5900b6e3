"""What a run will do, before it runs: time step and what bounds it, steps, frames, memory, wall time.

    p = drumsim.plan("rolling", duration=10.0)
    print(p)                      # the table `drumsim run --plan` prints
    p.dt, p.bounds, p.steps, p.wall_time

:func:`plan` builds the backend exactly as :func:`drumsim.run` would (same scene, balls, seed,
options, dt), so its step and step counts are the run's. The wall time is an **estimate**: the
backend is timed over a short calibration run (about a second of stepping from the placed,
unsettled balls, after loading the compiled code) and that rate is applied to every step of the
run; a bed that settles into many more contacts than it starts with runs slower than that.

A run whose estimate exceeds :data:`LONG_RUN` seconds warns before it starts (:func:`warn_if_long`,
called by :func:`drumsim.run`), with the estimate; a plan is cheap enough to ask for first.
"""
from __future__ import annotations

import math
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: A run longer than this [s of wall time, estimated] warns before it starts.
LONG_RUN = 180.0

#: Rough throughput [particle-steps per wall second] of each built-in backend on one core, used
#: only to decide whether a run may be long enough to be worth calibrating (README: hertz does
#: 13-19 M; pymunk's steps are ~100x larger but several times dearer).
NOMINAL_THROUGHPUT = {"hertz": 20e6, "pymunk": 2e6}

_FRAME_SCALARS = 14  # time, chamber angle, offset (2), angular velocity, velocity (2), 7 energies/work/torque
_IMPACT_ROW = 7 * 8  # bytes: time, i, j, kind, normal speed, position (2)


@dataclass(frozen=True)
class Plan:
    """What :func:`drumsim.run` will do with these arguments (SI units)."""

    scene: str
    backend: str
    dt: float  # s, the time step the run will use
    dt_requested: bool  # True if dt was given, else the backend's automatic choice
    bounds: dict[str, float]  # name -> the largest step [s] that bound allows; dt = the smallest (automatic)
    limited_by: str  # the bound that sets dt (or "requested")
    impact_speed: float  # m/s, highest expected impact speed the bounds were taken at
    balls: int
    duration: float  # s simulated after settling
    settle_duration: float  # s simulated before t = 0, the chamber held still
    steps: int  # steps after t = 0 (Result.meta['steps'])
    settle_steps: int
    frames: int
    result_bytes: int  # size of the Result's frames in memory [bytes]; impact rows (56 B each) come on top
    wall_time: float  # s, ESTIMATED wall time of the run (settling included), from the calibration
    calibration: dict[str, float] = field(default_factory=dict)  # steps timed, wall seconds, s per step

    @property
    def seconds_per_step(self) -> float:
        return self.calibration.get("seconds_per_step", math.nan)

    def __str__(self) -> str:
        rows = [
            ("scene / backend", f"{self.scene} / {self.backend}"),
            ("balls", f"{self.balls}"),
            ("time step dt", f"{self.dt:.4g} s ({'requested' if self.dt_requested else 'automatic'}; "
                             f"limited by {self.limited_by})"),
        ]
        rows += [(f"  bound: {name}", f"{value:.4g} s") for name, value in self.bounds.items()]
        rows += [
            ("expected impact speed", f"{self.impact_speed:.3g} m/s"),
            ("simulated", f"{self.settle_duration:.4g} s settling + {self.duration:.4g} s"),
            ("steps", f"{self.settle_steps:,} settling + {self.steps:,}"),
            ("frames", f"{self.frames:,}"),
            ("result in memory", f"{_size(self.result_bytes)} of frames, + {_IMPACT_ROW} B per impact row "
                                 "(as many as contacts begin)"),
            ("wall time (estimate)", f"~{_duration(self.wall_time)} at {self.seconds_per_step * 1e6:.3g} us/step "
                                     f"(timed over {int(self.calibration.get('steps', 0)):,} steps)"),
        ]
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def plan(scene: Any = None, backend: str = "hertz", duration: float | None = None, frame_dt: float | None = None,
         dt: float | None = None, seed: int = 0, options: dict[str, Any] | None = None,
         calibrate: bool = True, calibration_seconds: float = 1.0) -> Plan:
    """The :class:`Plan` of ``drumsim.run(scene, backend, duration, frame_dt, dt, seed, options)``.

    Refuses what the run would refuse (bad scene, effect, option, dt), with the same errors.
    ``calibrate=False`` skips the timing (wall_time is then NaN).
    """
    from .backends import check_scene, get_backend
    from .errors import SceneError, TimeStepError
    from .initial import initial_balls
    from .run import frame_count
    from .scene import Scene, load_scene

    if scene is None:
        scene = "rolling"
    if not isinstance(scene, (Scene,)):
        scene = load_scene(scene if not isinstance(scene, Path) else str(scene))
    duration = scene.duration if duration is None else float(duration)
    frame_dt = scene.frame_dt if frame_dt is None else float(frame_dt)
    if not (duration > 0 and math.isfinite(duration)):
        raise SceneError(f"duration {duration} s must be > 0 and finite")
    if not (0 < frame_dt <= duration):
        raise SceneError(f"frame_dt {frame_dt} s must be in (0, duration = {duration} s]")
    if dt is not None and not (dt > 0 and math.isfinite(dt)):
        raise TimeStepError(f"dt {dt} s must be > 0 and finite (or None: the backend's stable choice)")
    cls = get_backend(backend)
    from .fidelity import resolve

    scene, options, _ = resolve(scene, cls.name, options)
    check_scene(scene, cls)
    balls = initial_balls(scene, seed)
    sim = cls(scene, balls, dt=dt, options=options)
    step = sim.dt
    bounds, speed = _bounds(sim)
    limited_by = "requested" if dt is not None else (min(bounds, key=bounds.get) if bounds else "backend")
    frames = frame_count(duration, frame_dt)
    settle = scene.initial.settle_duration
    steps = int(math.ceil((frames - 1) * frame_dt / step - 1e-9))
    settle_steps = int(math.ceil(settle / step - 1e-9)) if settle > 0 else 0
    cal = _calibrate(sim, settle_steps + steps, calibration_seconds) if calibrate else {}
    per_step = cal.get("seconds_per_step", math.nan)
    n = balls.n
    result_bytes = 8 * (frames * (6 * n + _FRAME_SCALARS) + 4 * n)
    return Plan(scene=scene.name, backend=cls.name, dt=step, dt_requested=dt is not None, bounds=bounds,
                limited_by=limited_by, impact_speed=speed, balls=n, duration=duration, settle_duration=settle,
                steps=steps, settle_steps=settle_steps, frames=frames, result_bytes=result_bytes, wall_time=per_step * (settle_steps + steps), calibration=cal)


def warn_if_long(scene: Any, backend: str, duration: float, frame_dt: float, dt: float | None, seed: int,
                 options: dict[str, Any] | None, n_balls: int, step: float) -> Plan | None:
    """Warn (UserWarning) before a run that will take more than :data:`LONG_RUN` s, with the
    estimate. Runs that are short by a generous nominal throughput are not calibrated (free)."""
    steps = (duration + scene.initial.settle_duration) / step
    nominal = steps * max(n_balls, 1) / NOMINAL_THROUGHPUT.get(backend, 2e6)
    if nominal < LONG_RUN / 4:
        return None
    p = plan(scene, backend, duration=duration, frame_dt=frame_dt, dt=dt, seed=seed, options=options,
             calibration_seconds=0.5)
    if p.wall_time > LONG_RUN:
        warnings.warn(f"this run will take about {_duration(p.wall_time)} of wall time (an estimate from a short "
                      f"calibration: {p.steps + p.settle_steps:,} steps of {p.balls} balls at "
                      f"{p.seconds_per_step * 1e6:.3g} us/step); drumsim.plan() or `drumsim run --plan` "
                      "tells before running", stacklevel=3)
    return p


def _bounds(sim) -> tuple[dict[str, float], float]:
    """The backend's named step bounds [s] and the impact speed they were taken at."""
    get = getattr(sim, "time_step_bounds", None)
    if get is None:
        return {"backend's choice": sim.dt}, math.nan
    return get()


def _calibrate(sim, total_steps: int, seconds: float) -> dict[str, float]:
    """Time the backend stepping from its initial state (chamber held, as in settling): a first
    short call loads (or compiles) the kernel and is not counted."""
    dt = sim.dt
    sim.settle(dt)  # load the compiled code, build the lists
    budget = max(1, total_steps)
    n, spent, done = 16, 0.0, 0
    while spent < seconds and done < budget:
        n = min(n, budget - done)
        t0 = _time.perf_counter()
        sim.settle(n * dt)
        spent += _time.perf_counter() - t0
        done += n
        n *= 2
    return {"steps": float(done), "seconds": spent, "seconds_per_step": spent / max(done, 1)}


def _size(nbytes: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if nbytes < 1000 or unit == "GB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1000
    return f"{nbytes:.3g} GB"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "unknown"
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    return f"{seconds / 3600:.3g} h"
