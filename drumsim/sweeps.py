"""Sweeps: a grid of scene changes, run on an executor, each run summarised, kept in a store.

::

    import drumsim
    sw = drumsim.sweep("rolling", {"critical_percent": [10, 30, 60], "fill": [0.3, 0.5]},
                       backend="pymunk", seeds=(0, 1), turns=3, store="rolling-sweep")
    sw.to_dataframe()                               # one row per run (pandas)
    sw.regime_map("critical_percent", "fill", path="map.png")

**What can be varied.** Any value of the scene's TOML form (:func:`drumsim.scene_io.scene_to_dict`),
by dotted path (``motion.rotation.rpm``, ``species.0.fill`` or ``species[0].fill``,
``machine.drum_diameter``, ``chamber.lifters.0.height``), or by its name alone where the scene has
one place for it: ``critical_percent``, ``rpm``, ``froude``, ``fill``, ``fill_percent``, ``count``,
``mass``, ``media``, ``media_diameter``, ``duration`` ... A key replaces the keys that state the same
quantity in another unit (``critical_percent`` replaces a stated ``froude``; ``fill`` a ``count``),
and the changed table is read again by :func:`drumsim.scene_io.scene_from_dict`, so every grid point
is validated, in the user's units, and its balls placed once, before the first run starts.

**Runs and the store.** Each grid point and seed is one :func:`drumsim.run`, summarised by
:func:`run_summary` (the engineer's summary of :mod:`drumsim.engineering`) or a function of your
own. With ``store=FOLDER`` every finished run is written to ``FOLDER/runs/<key>.json`` (its row,
scene and settings) and ``FOLDER/index.csv`` lists them all; ``key`` hashes everything that
decides the run (scene, backend, duration, frame_dt, seed, options, summary), so calling the same
sweep again, after an interruption, or a larger grid over the same store, runs only what is not
there yet. A run that failed is stored with its error and tried again next time.

**Executors.** Nothing here schedules: the runs go to a :class:`concurrent.futures.Executor`.
``executor=None`` or ``"processes"``: a :class:`~concurrent.futures.ProcessPoolExecutor` with one
worker per core (``workers=N`` to choose); ``"serial"``: one after another in this process;
``"dask"``: a ``distributed.Client()`` (Dask's configuration picks the scheduler, e.g.
``DASK_SCHEDULER_ADDRESS``; without one, a ``LocalCluster`` on this machine; ``pip install
"drumsim[dask]"``); a ``distributed.Client`` you made (its ``get_executor()``); or any
``concurrent.futures.Executor``. A worker receives the scene as a plain dict and returns the row
(and, with ``keep_results``, the :class:`~drumsim.result.Result`, saved beside the row), so the
store need only be visible to the process that calls :func:`sweep`.
"""
from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .errors import DrumsimError, SceneError, import_extra
from .motion import ROTATION_SPEED_KEYS
from .scene import Scene

_SPEEDS = ("omega", *ROTATION_SPEED_KEYS)
#: Keys that state one quantity in different units, per table (``*``: any list index): setting
#: one drops the others from its table.
ALTERNATIVE_KEYS: dict[str, tuple[tuple[str, ...], ...]] = {
    "motion.rotation": (_SPEEDS,),
    "motion.revolution": (("omega", "rpm"),),
    "motion.vibration.*": (("amplitude", "gamma"),),
    "chamber": (("radius", "diameter"),),
    "species.*": (("count", "fill", "fill_percent", "mass"), ("radius", "diameter"), ("material", "media")),
    "machine": (("rpm", "critical_percent", "froude"), ("fill", "media_mass")),
}
#: Top-level keys of a scene file.
TOP_LEVEL = ("name", "description", "duration", "frame_dt", "effects", "gravity")
#: Names a machine preset takes in other units: name -> (its field, factor).
MACHINE_ALIASES = {"fill_percent": ("fill", 0.01)}
#: Columns every row has besides the swept variables and the summary.
RUN_COLUMNS = ("key", "seed", "backend", "duration", "status", "error", "wall_time", "cpu_time", "n_balls",
               "steps", "dt")


class SweepError(DrumsimError, ValueError):
    """A sweep was asked for something it cannot do (an unknown variable, an empty grid, an
    unknown executor); the message names it and what is allowed."""


# ---------------------------------------------------------------------------------------------
# Scene changes by name


def _split(path: str) -> list[str | int]:
    """'species[0].fill' or 'species.0.fill' -> ['species', 0, 'fill']."""
    parts: list[str | int] = []
    for token in re.sub(r"\[(\d+)\]", r".\1", path).split("."):
        if not token:
            raise SweepError(f"variable {path!r}: empty part in the dotted path")
        parts.append(int(token) if token.isdigit() else token)
    return parts


def _alternatives(path: Sequence, key: str) -> tuple[str, ...]:
    """The keys of the table at ``path`` that state what ``key`` states (``key`` alone if none)."""
    pattern = ".".join("*" if isinstance(p, int) else str(p) for p in path)
    for group in ALTERNATIVE_KEYS.get(pattern, ()):
        if key in group:
            return group
    return (key,)


def _tables(data: Any, prefix: tuple = ()) -> Iterable[tuple[tuple, dict]]:
    """Every table of a scene dict with its path; lists of tables by index."""
    if isinstance(data, dict):
        yield prefix, data
        for k, v in data.items():
            yield from _tables(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _tables(v, prefix + (i,))


def _dotted(path: Sequence) -> str:
    return ".".join(str(p) for p in path)


def resolve(data: dict[str, Any], name: str) -> tuple[Any, ...]:
    """The path (keys and list indices) in the scene dict ``data`` that the variable ``name``
    sets: a dotted path as given, or a bare name looked up (see the module docstring)."""
    if "." in name or "[" in name:
        return tuple(_split(name))
    if name in TOP_LEVEL:
        return (name,)
    if "machine" in data:
        from .machines import MACHINES

        cls = MACHINES.get(data["machine"].get("type"))
        allowed = sorted(f.name for f in dataclasses.fields(cls)) if cls else []
        if name in allowed or name in MACHINE_ALIASES:
            return ("machine", name)
        raise SweepError(f"variable {name!r} is not a field of the scene's machine '{data['machine'].get('type')}' "
                         f"(allowed: {', '.join(allowed + list(MACHINE_ALIASES) + list(TOP_LEVEL))})")
    found = [path for path, table in _tables(data)
             if path[:1] != ("materials",) and any(k in table for k in _alternatives(path, name))]
    if len(found) == 1:
        return found[0] + (name,)
    if not found and name in _SPEEDS:
        return ("motion", "rotation", name)  # a still scene set turning
    if not found:
        leaves = sorted(_dotted(p + (k,)) for p, t in _tables(data) for k, v in t.items()
                        if not isinstance(v, (dict, list)) or (isinstance(v, list) and v and not isinstance(v[0], dict)))
        raise SweepError(f"variable {name!r} is not a key of this scene; give a dotted path "
                         f"(the scene has: {', '.join(leaves)})")
    raise SweepError(f"variable {name!r} is ambiguous in this scene; give one of "
                     f"{', '.join(_dotted(p + (name,)) for p in found)}")


def _set(data: dict[str, Any], path: tuple, value: Any, name: str) -> None:
    table: Any = data
    for i, part in enumerate(path[:-1]):
        here = _dotted(path[:i + 1])
        if isinstance(table, list):
            if not isinstance(part, int) or not -len(table) <= part < len(table):
                raise SweepError(f"variable {name!r}: {here} is not an index of a list of {len(table)}")
            table = table[part]
        elif isinstance(table, dict):
            if part not in table:
                table[part] = {}
            table = table[part]
        else:
            raise SweepError(f"variable {name!r}: {_dotted(path[:i])} is a value, not a table")
    key = path[-1]
    if not isinstance(table, dict) or isinstance(key, int):
        raise SweepError(f"variable {name!r}: {_dotted(path)} does not name a key of a table")
    if path[:1] == ("machine",) and key in MACHINE_ALIASES:
        key, factor = MACHINE_ALIASES[key]
        value = value * factor
    for other in _alternatives(path[:-1], key):
        if other != key:
            table.pop(other, None)
    table[key] = value


def vary(scene: Scene | str | Path, changes: Mapping[str, Any]) -> Scene:
    """``scene`` with ``changes`` (variable -> value, see the module docstring) made in its TOML
    form and read back, so the new scene is validated and keeps the units it states."""
    from .scene_io import _plain, scene_from_dict, scene_to_dict

    data = copy.deepcopy(scene_to_dict(_scene(scene)))
    for name, value in changes.items():
        _set(data, resolve(data, name), _plain(value), name)
    where = ", ".join(f"{k} = {v!r}" for k, v in changes.items())
    try:
        return scene_from_dict(data)
    except SceneError as exc:
        raise SceneError(f"sweep point {where}: {exc}") from None


def _scene(scene: Scene | str | Path) -> Scene:
    from .scene_io import load_scene

    return scene if isinstance(scene, Scene) else load_scene(scene)


def parse_values(spec: str) -> list[Any]:
    """Values of one ``--vary`` option: ``START:STOP:NUM`` (NUM values from START to STOP, both
    included, as numpy.linspace), ``a,b,c``, or one value. Each value is read as JSON (numbers,
    true/false, "quoted strings"), else kept as text (``media=ceramic,plastic``)."""
    def value(text: str) -> Any:
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return text.strip()

    spec = spec.strip()
    if re.fullmatch(r"[^:,]+:[^:,]+:\d+", spec):
        start, stop, num = spec.split(":")
        lo, hi = value(start), value(stop)
        if not all(isinstance(v, (int, float)) for v in (lo, hi)) or int(num) < 1:
            raise SweepError(f"--vary range {spec!r} must be START:STOP:NUM with numbers and NUM >= 1")
        return [float(f"{v:.12g}") for v in np.linspace(lo, hi, int(num))]
    values = [value(t) for t in spec.split(",") if t.strip()]
    if not values:
        raise SweepError(f"--vary values {spec!r}: give START:STOP:NUM, a,b,c or one value")
    return values


def parse_vary(option: str) -> tuple[str, list[Any]]:
    """``NAME=VALUES`` (see :func:`parse_values`) -> (name, values)."""
    name, sep, spec = option.partition("=")
    if not sep or not name.strip():
        raise SweepError(f"--vary {option!r} must be NAME=VALUES (e.g. critical_percent=10:100:10, fill=0.3,0.5)")
    return name.strip(), parse_values(spec)


def grid_points(grid: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> tuple[tuple[str, ...], list[dict]]:
    """(variables, points): the cartesian product of a {name: values} grid (a single value is a
    one-value axis), or a list of points as given."""
    if isinstance(grid, Mapping):
        names = tuple(grid)
        axes = []
        for name in names:
            values = grid[name]
            values = list(values) if isinstance(values, (list, tuple, np.ndarray, range)) else [values]
            if not values:
                raise SweepError(f"grid: variable {name!r} has no values")
            axes.append([v.item() if isinstance(v, np.generic) else v for v in values])
        return names, [dict(zip(names, combo)) for combo in itertools.product(*axes)]
    points = [dict(p) for p in grid]
    if not points:
        raise SweepError("grid: no points given")
    names = tuple(dict.fromkeys(k for p in points for k in p))
    return names, points


# ---------------------------------------------------------------------------------------------
# One run


def run_summary(result) -> dict[str, Any]:
    """The row of one run: the engineer's summary (:func:`drumsim.engineering.summary`) of a
    drum, flattened to numbers and words:

    rpm, critical_percent [%], froude, fill_percent [%], window_turns, regime, regime_reason,
    angle_of_repose and angle_of_repose_spread [deg], power_per_metre [W/m], power_per_kg [W/kg],
    impact_speed [m/s] (the speed impacts are counted above), impacts_per_second [1/s],
    impact_mean_energy [J], impact_power [W], and impacts_per_second_<class> per contact class;
    plus kinetic_energy [J], the mean translational kinetic energy over the steady window. A scene
    that is not a turning drum (an open chamber, a still one) gives kinetic_energy only."""
    from . import metrics

    out: dict[str, Any] = {}
    scene = result.scene
    if result.positions is None or result.velocities is None:
        return out
    out["kinetic_energy"] = metrics.kinetic_energy(result).mean_translational
    if scene.chamber.shape == "open" or scene.motion.is_static:
        return out
    from .engineering import summary

    s = summary(result)
    for name in ("rpm", "critical_percent", "froude", "fill_percent", "window_turns", "regime", "regime_reason",
                 "angle_of_repose", "angle_of_repose_spread", "power_per_metre", "power_per_kg", "impact_speed"):
        out[name] = getattr(s, name)
    if s.impacts:
        a = s.impacts["all"]
        out.update(impacts_per_second=a.per_second, impact_mean_energy=a.mean_energy, impact_power=a.power)
        for k, v in s.impacts.items():
            if k != "all":
                out[f"impacts_per_second_{k.replace('-', '_')}"] = v.per_second
    return out


@dataclass(frozen=True)
class Job:
    """One run of a sweep, as a worker receives it (plain data, picklable)."""

    key: str
    point: dict[str, Any]  # variable -> value
    seed: int
    scene: dict[str, Any]  # the scene's TOML form
    backend: str
    duration: float  # s
    frame_dt: float | None  # s
    options: dict[str, Any]
    summary: Callable[[Any], dict[str, Any]]
    keep_result: bool


def _one_thread(job: Job) -> dict[str, Any]:
    """The job's options, with ``threads=1`` where its backend has that option and the job does not
    set it: a sweep already runs one job per core (and its CPU time is the job's thread's), and
    results do not depend on the thread count."""
    from .backends import get_backend

    if "threads" in job.options or "threads" not in get_backend(job.backend).options:
        return job.options
    return {**job.options, "threads": 1}


def execute(job: Job) -> dict[str, Any]:
    """Run ``job`` and return ``{"row": ..., "result": Result or None}``; the worker's function.
    An error becomes a row with status 'error' and the message; Ctrl-C, status 'interrupted'."""
    import drumsim

    from .scene_io import scene_from_dict

    row: dict[str, Any] = {"key": job.key, **job.point, "seed": job.seed, "backend": job.backend,
                           "duration": job.duration, "status": "done", "error": ""}
    wall, cpu = time.perf_counter(), time.thread_time()  # thread: a Dask worker may run others beside
    result = None
    try:
        result = drumsim.run(scene_from_dict(job.scene), backend=job.backend, duration=job.duration,
                             frame_dt=job.frame_dt, seed=job.seed, options=_one_thread(job), progress=False)
        if result.meta.get("interrupted"):
            row["status"] = "interrupted"
        row.update(n_balls=result.n_balls, steps=result.meta.get("steps"), dt=result.meta.get("dt"))
        for name, value in job.summary(result).items():  # a measured value beside the one asked for
            row[f"{name}_measured" if name in job.point or name in RUN_COLUMNS else name] = value
    except Exception as exc:  # a failed run is a row; the sweep goes on (and retries it next time)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        result = None
    row.update(wall_time=time.perf_counter() - wall, cpu_time=time.thread_time() - cpu)
    return {"row": row, "result": result if job.keep_result else None}


def _turns_duration(scene: Scene, turns: float, where: str) -> float:
    """s: the spin-up ramp plus ``turns`` turns of the chamber (a planetary barrel's relative to
    its turret, as :mod:`drumsim.engineering` counts them)."""
    m = scene.motion
    omega = m.rotation.omega + (m.revolution.ratio * m.revolution.omega if m.revolution is not None else 0.0)
    if omega == 0.0:
        raise SweepError(f"sweep point {where}: turns = {turns} needs a turning chamber (its rotation is 0 rad/s); "
                         "give duration (s) instead")
    return m.rotation.ramp_time + turns * 2 * math.pi / abs(omega)


def _key(job_fields: dict[str, Any]) -> str:
    text = json.dumps(job_fields, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------------------------
# The store


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class Store:
    """A sweep's folder: ``runs/<key>.json`` per run (row, scene, settings; ``<key>.npz`` with
    ``keep_results``) and ``index.csv``, one row per run, rebuilt from the run files."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.runs = self.folder / "runs"
        self.runs.mkdir(parents=True, exist_ok=True)

    def load(self) -> dict[str, dict[str, Any]]:
        """key -> the stored run (a dict with 'row', 'variables', 'scene', ...)."""
        out = {}
        for file in sorted(self.runs.glob("*.json")):
            try:
                data = json.loads(file.read_text())
            except (OSError, json.JSONDecodeError):  # a half-written file from a crash: run it again
                continue
            out[data["row"]["key"]] = data
        return out

    def save(self, job: Job, variables: tuple[str, ...], row: dict[str, Any], result=None) -> None:
        from . import __version__
        from .result import _json_default

        if result is not None:
            result.save(self.runs / f"{job.key}.npz")
        data = {"row": row, "variables": list(variables), "finished": time.time(), "drumsim_version": __version__,
                "backend": job.backend, "duration": job.duration, "frame_dt": job.frame_dt, "options": job.options,
                "summary": _qualname(job.summary), "scene": job.scene}
        _write_atomic(self.runs / f"{job.key}.json", json.dumps(data, indent=1, default=_json_default))

    def write_index(self) -> Path:
        runs = sorted(self.load().values(), key=lambda d: d.get("finished", 0.0))
        path = self.folder / "index.csv"
        _write_atomic(path, _csv_text([d["row"] for d in runs]))
        return path


def _qualname(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for r in rows for k in r))


def _csv_text(rows: Sequence[dict[str, Any]]) -> str:
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(rows), restval="", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------
# Executors


def default_workers() -> int:
    """Cores this process may use."""
    if hasattr(os, "process_cpu_count"):
        return os.process_cpu_count() or 1
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _executor(executor: Any, workers: int | None, n_jobs: int) -> tuple[cf.Executor | None, Callable[[], None]]:
    """(executor or None for serial, what to call when done)."""
    def nothing() -> None:
        pass

    if executor == "serial":
        return None, nothing
    if executor is None or executor == "processes":
        if workers is not None and workers < 1:
            raise SweepError(f"workers {workers} must be >= 1")
        ex = cf.ProcessPoolExecutor(max_workers=max(1, min(workers or default_workers(), n_jobs)))
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    if executor == "dask":
        distributed = import_extra("distributed", "dask", "executor='dask'")
        client = distributed.Client()  # Dask's configuration names the scheduler, else a LocalCluster
        return client.get_executor(pure=False), client.close
    if hasattr(executor, "get_executor") and type(executor).__name__ == "Client":  # a distributed.Client
        return executor.get_executor(pure=False), nothing
    if isinstance(executor, cf.Executor):
        return executor, nothing
    raise SweepError(f"executor {executor!r} is unknown (allowed: None or 'processes' (default), 'serial', 'dask', "
                     "a distributed.Client, a concurrent.futures.Executor)")


# ---------------------------------------------------------------------------------------------
# The sweep


@dataclass
class Sweep:
    """The runs of a sweep, one row (dict) each, in grid order (point by point, seeds inside)."""

    variables: tuple[str, ...]
    rows: list[dict[str, Any]]
    store: Path | None = None
    complete: bool = True
    ran: int = 0  # runs made by this call (the rest came from the store)
    wall_time: float = math.nan  # s, of this call
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        failed = sum(r.get("status") != "done" for r in self.rows)
        return (f"<Sweep over {', '.join(self.variables)}: {len(self.rows)} runs ({self.ran} run now"
                f"{f', {failed} failed' if failed else ''}){'' if self.complete else ', interrupted'}>")

    @property
    def columns(self) -> list[str]:
        return _columns(self.rows)

    def column(self, name: str) -> np.ndarray:
        """(R,) values of one column (floats where they are numbers, NaN where missing)."""
        if name not in self.columns:
            raise SweepError(f"column {name!r} is not in the sweep (columns: {', '.join(self.columns)})")
        values = [r.get(name) for r in self.rows]
        try:
            return np.array([math.nan if v is None or v == "" else float(v) for v in values])
        except (TypeError, ValueError):
            return np.array(["" if v is None else v for v in values], dtype=object)

    def to_dataframe(self):
        """The rows as a pandas DataFrame (``pip install "drumsim[tables]"``)."""
        pd = import_extra("pandas", "tables", "Sweep.to_dataframe()")
        return pd.DataFrame(self.rows, columns=self.columns)

    def to_csv(self, path: str | Path) -> Path:
        """The rows as CSV (standard library; no pandas needed)."""
        path = Path(path)
        path.write_text(_csv_text(self.rows))
        return path

    def regime_map(self, x: str | None = None, y: str | None = None, **kwargs):
        """The regime over two swept variables (:func:`drumsim.plots.regime_map`)."""
        from .plots import regime_map

        if x is None or y is None:
            if len(self.variables) < 2:
                raise SweepError(f"regime_map needs two variables; the sweep has {', '.join(self.variables)}")
            x, y = self.variables[:2]
        return regime_map(self, x, y, **kwargs)

    def plot(self, x: str | None = None, metric: str = "power_per_kg", **kwargs):
        """A metric against one variable, mean and spread over the seeds (:func:`drumsim.plots.line_plot`)."""
        from .plots import line_plot

        return line_plot(self, x or self.variables[0], metric, **kwargs)


def sweep(scene: Scene | str | Path, grid: Mapping[str, Any] | Sequence[Mapping[str, Any]], *,
          backend: str = "hertz", seeds: int | Sequence[int] = (0,), duration: float | None = None,
          turns: float | None = None, frame_dt: float | None = None, options: dict[str, Any] | None = None,
          executor: Any = None, workers: int | None = None, store: str | Path | None = None,
          progress: bool | None = None, summary: Callable[[Any], dict[str, Any]] = run_summary,
          keep_results: bool = False) -> Sweep:
    """Run ``scene`` at every point of ``grid`` and every seed; return the :class:`Sweep`.

    grid: {variable: values} (cartesian product) or a list of {variable: value} points; a
    variable is a dotted path or a name (module docstring). seeds: a count or the seeds.
    duration: simulated s per run (default: the scene's), or turns: chamber turns after the
    spin-up ramp (each point's own speed). frame_dt, options: as :func:`drumsim.run` takes them
    (the backend a registered name, so that workers can look it up). executor, workers: where the
    runs go (module docstring). store: a folder that keeps every run and lets a sweep resume
    (None: nothing written). progress: a bar over the runs (default: in a terminal or notebook).
    summary: result -> {column: value} (a module-level function, so that workers can import it;
    default :func:`run_summary`). keep_results: also save each run's Result (``runs/<key>.npz``).

    Ctrl-C stops the sweep: the runs finished are in the store, and the Sweep returned holds them
    (``complete`` False); calling again runs only the rest.
    """
    from .backends import check_scene, get_backend
    from .initial import initial_balls

    if duration is not None and turns is not None:
        raise SweepError(f"give duration ({duration} s) or turns ({turns}), not both")
    if turns is not None and not turns > 0:
        raise SweepError(f"turns {turns} must be > 0")
    if not isinstance(backend, str):
        raise SweepError(f"backend {backend!r} must be a registered backend's name (workers look it up)")
    cls = get_backend(backend)  # refuse an unknown backend before anything runs
    seeds = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seeds:
        raise SweepError("seeds: none given")
    base = _scene(scene)
    variables, points = grid_points(grid)
    options = dict(options or {})
    jobs: list[Job] = []
    for point in points:
        changed = vary(base, point)
        check_scene(changed, cls)
        where = ", ".join(f"{k} = {v!r}" for k, v in point.items())
        try:  # the balls must fit: a point that cannot be placed is refused now, not after hours
            initial_balls(changed, seeds[0])
        except SceneError as exc:
            raise SceneError(f"sweep point {where}: {exc}") from None
        length = (_turns_duration(changed, turns, where) if turns is not None else
                  float(duration) if duration is not None else changed.duration)
        data = changed.to_dict()
        for seed in seeds:
            fields_ = dict(scene=data, backend=backend, duration=length, frame_dt=frame_dt, seed=seed,
                           options=options, summary=_qualname(summary))
            jobs.append(Job(_key(fields_), dict(point), seed, data, backend, length, frame_dt, options, summary,
                            keep_results))
    box = Store(store) if store is not None else None
    stored = box.load() if box is not None else {}
    rows: dict[str, dict[str, Any]] = {j.key: stored[j.key]["row"] for j in jobs
                                       if j.key in stored and stored[j.key]["row"].get("status") == "done"}
    todo = [j for j in jobs if j.key not in rows]
    start = time.perf_counter()
    complete = _run_jobs(todo, rows, box, variables, executor, workers, progress, len(jobs))
    if box is not None:
        box.write_index()
    ordered = [rows[j.key] for j in jobs if j.key in rows]
    failed = [r for r in ordered if r.get("status") == "error"]
    if failed:
        warnings.warn(f"{len(failed)} of {len(ordered)} runs failed (kept with their errors, tried again next "
                      f"time); the first: {failed[0]['error']}", stacklevel=2)
    return Sweep(variables, ordered, store=box.folder if box is not None else None, complete=complete,
                 ran=sum(j.key in rows for j in todo), wall_time=time.perf_counter() - start,
                 meta={"backend": backend, "seeds": seeds, "scene": base.name, "executor": repr(executor)})


def _run_jobs(todo: list[Job], rows: dict[str, dict[str, Any]], box: Store | None, variables: tuple[str, ...],
              executor: Any, workers: int | None, progress: bool | None, total: int) -> bool:
    """Run ``todo``, filling ``rows`` and the store as each finishes; False if interrupted."""
    from .progress import progress_bar

    if not todo:
        return True
    ex, close = _executor(executor, workers, len(todo))
    bar = progress_bar(progress, total, initial=total - len(todo), unit="run", desc="sweep")

    def take(job: Job, out: dict[str, Any]) -> bool:
        row = out["row"]
        if row["status"] == "interrupted":
            return False
        rows[job.key] = row
        if box is not None:
            box.save(job, variables, row, out["result"])
        if bar is not None:
            bar.update(1)
        return True

    try:
        if ex is None:
            for job in todo:
                if not take(job, execute(job)):
                    raise KeyboardInterrupt
            return True
        futures = {ex.submit(execute, job): job for job in todo}
        for fut in cf.as_completed(futures):
            if not take(futures[fut], fut.result()):
                raise KeyboardInterrupt
        return True
    except KeyboardInterrupt:
        warnings.warn(f"sweep interrupted: {len(rows)} of {total} runs finished"
                      f"{' and stored; call again to run the rest' if box is not None else ''}", stacklevel=3)
        return False
    finally:
        if bar is not None:
            bar.close()
        close()


def load_sweep(store: str | Path) -> Sweep:
    """Every run kept in a sweep's ``store`` folder, in the order they finished."""
    folder = Path(store)
    if not (folder / "runs").is_dir():
        raise SweepError(f"store {folder} holds no sweep (no runs/ folder)")
    runs = sorted(Store(folder).load().values(), key=lambda d: d.get("finished", 0.0))
    variables = tuple(dict.fromkeys(v for d in runs for v in d.get("variables", ())))
    return Sweep(variables, [d["row"] for d in runs], store=folder)
