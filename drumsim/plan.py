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

**The budget.** A run whose plan asks for more than :data:`BUDGET` (balls, steps, particle-steps,
memory held by the result) is refused with a :class:`~drumsim.errors.BudgetError` that gives the
estimate and what sets it, before anything is allocated or stepped, unless it is asked for with
``allow_long=True`` (``drumsim run --allow-long``). :func:`check_budget` is that check; ``run`` and
``plan`` call it (``plan`` refuses only what it cannot plan cheaply: more balls than the budget).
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

@dataclass(frozen=True)
class Budget:
    """What a run may ask for without ``allow_long=True``. The defaults allow every bundled scene
    and study many times over; each bound stops a different runaway: ``balls`` (a radius typed in
    mm as m), ``steps`` (a speed or stiffness that drives the time step to nothing), ``particle_steps``
    (balls x steps: about 1.5 h of hertz at its nominal 2e7 particle-steps/s, 14 h of pymunk at
    2e6), ``memory`` [bytes] (frames held in memory; streamed frames do not count)."""

    balls: int = 100_000
    steps: float = 1e8
    particle_steps: float = 1e11
    memory: float = 4e9


#: The default budget of a run (see :class:`Budget`).
BUDGET = Budget()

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
    over_budget: tuple[str, ...] = ()  # what goes past BUDGET (then run() needs allow_long=True)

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
        rows.append(("budget", "over: " + "; ".join(self.over_budget) + " (run with allow_long=True)"
                     if self.over_budget else "within (balls, steps, particle-steps, memory)"))
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def plan(scene: Any = None, backend: str = "hertz", duration: float | None = None, frame_dt: float | None = None,
         dt: float | None = None, seed: int = 0, options: dict[str, Any] | None = None,
         calibrate: bool = True, calibration_seconds: float = 1.0, allow_long: bool = False) -> Plan:
    """The :class:`Plan` of ``drumsim.run(scene, backend, duration, frame_dt, dt, seed, options)``.

    Refuses what the run would refuse (bad scene, effect, option, dt), with the same errors, and a
    scene with more balls than :data:`BUDGET` allows (placing them is the runaway) unless
    ``allow_long``; steps and memory past the budget are reported in ``over_budget``.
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
    check_budget(cls.name, balls=scene.n_balls, allow_long=allow_long)
    balls = initial_balls(scene, seed)
    sim = cls(scene, balls, dt=dt, options=options)
    step = sim.dt
    if frame_dt < step:
        raise TimeStepError(f"frame_dt {frame_dt:.4g} s is below the time step {step:.4g} s of backend "
                            f"'{cls.name}' (allowed: frame_dt >= dt); frames would repeat")
    bounds, speed = _bounds(sim)
    limited_by = "requested" if dt is not None else (min(bounds, key=bounds.get) if bounds else "backend")
    frames = frame_count(duration, frame_dt)
    settle = scene.initial.settle_duration
    steps = int(math.ceil((frames - 1) * frame_dt / step - 1e-9))
    settle_steps = int(math.ceil(settle / step - 1e-9)) if settle > 0 else 0
    n = balls.n
    result_bytes = 8 * (frames * (6 * n + _FRAME_SCALARS) + 4 * n)
    over = check_budget(cls.name, balls=n, steps=float(steps + settle_steps), dt=step, memory=float(result_bytes),
                        allow_long=True, why_dt=limited_by)
    cal = _calibrate(sim, settle_steps + steps, calibration_seconds) if calibrate else {}
    per_step = cal.get("seconds_per_step", math.nan)
    return Plan(scene=scene.name, backend=cls.name, dt=step, dt_requested=dt is not None, bounds=bounds,
                limited_by=limited_by, impact_speed=speed, balls=n, duration=duration, settle_duration=settle,
                steps=steps, settle_steps=settle_steps, frames=frames, result_bytes=result_bytes,
                wall_time=per_step * (settle_steps + steps), calibration=cal, over_budget=tuple(over))


def check_budget(backend: str, *, balls: int, steps: float | None = None, dt: float | None = None,
                 memory: float | None = None, allow_long: bool = False, why_dt: str = "",
                 memory_hint: str = "", budget: Budget | None = None) -> list[str]:
    """What of ``balls``, ``steps`` (settling included; time step ``dt`` [s]) and ``memory`` [bytes]
    goes past ``budget`` (default :data:`BUDGET`), as sentences with the estimate. Raises BudgetError
    naming them unless ``allow_long``; returns them (empty if none)."""
    from .errors import BudgetError

    budget = BUDGET if budget is None else budget
    over = []
    rate = NOMINAL_THROUGHPUT.get(backend, 2e6)
    if balls > budget.balls:
        over.append(f"{balls:,} balls (budget {budget.balls:,}; placing them alone takes a lattice of as many sites)")
    if steps is not None:
        work = steps * max(balls, 1)
        when = f"dt = {dt:.3g} s{(': ' + why_dt) if why_dt else ''}" if dt else ""
        if steps > budget.steps:
            over.append(f"{steps:.3g} steps ({when}; budget {budget.steps:.3g})")
        if work > budget.particle_steps:
            over.append(f"{work:.3g} particle-steps (budget {budget.particle_steps:.3g}), about "
                        f"{_duration(work / rate)} at the nominal {rate:.3g} particle-steps/s of '{backend}'")
    if memory is not None and memory > budget.memory:
        over.append(f"{_size(memory)} of frames in memory (budget {_size(budget.memory)})"
                    f"{('; ' + memory_hint) if memory_hint else ''}")
    if over and not allow_long:
        raise BudgetError("this run asks for more than its budget: " + "; ".join(over) +
                          ". Check the scene's values, or pass allow_long=True (drumsim run --allow-long) "
                          "to run it anyway")
    return over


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
