"""What accuracy costs: each backend's fidelity knobs swept on one scene, every setting's error in
the bulk quantities users ask about against a converged reference, its cost, and the advisor.

    study = drumsim.accuracy_cost("rolling", seeds=(0, 1, 2), duration=12.0, start=1.0, out="acc")
    print(study.reading())                    # the plain reading, quantity by quantity
    advice = drumsim.advise("rolling", {"angle_of_repose": 1.0, "impact_energy_p90": 0.10}, study="acc")
    print(advice)                             # the cheapest setting shown to meet every tolerance

**The settings** (:func:`default_settings`): hertz with its step as a fraction of the stable limit
min(0.2 t_c, 0.5 T_R) (both bounds named in each row, so that no two rows are one step), the usual
DEM rule (the contact time at 1 m/s over 20), and Young's modulus softened by 10, 100 and 1000
(:func:`drumsim.materials.soften`) with the overlap each lets the reference's fastest impacts reach;
pymunk over a grid of its step and solver iterations, a finer step, and coarser wall segments.
Settings that build to the same effective run (:func:`drumsim.fidelity.effective_key`: the same
step, softening and physical knobs) are kept once.

**The reference** (:data:`REFERENCE`): hertz with the real modulus at 0.02 of the contact time at
the expected impact speed (the default step before this study), the smallest step of the sweep;
it is converged where the rows at 2x and 4x its step differ from it by no more than the noise.

**Errors**: every setting runs on the reference's seeds (common random numbers: the same ball sizes
and start); each quantity of :data:`drumsim.comparison.QUANTITIES` is read from each run, and the
difference from the reference, its standard error (batch means for time-correlated means, a block
bootstrap for percentiles, seeds combined) and the reference's own standard error come from
:mod:`drumsim.comparison.statistics`, as in the cross-validation verdicts. A setting **meets** a
tolerance when the 90 % interval of its difference lies inside it and the run could detect a
difference that large (``statistics.verdict``); a percentile needs 30 events beyond it. Angles and
fractions take absolute tolerances (degrees, fractions), every other quantity a relative one (a
fraction of the reference's value): ``{"angle_of_repose": 1.0, "impact_energy_p90": 0.1}`` is 1
degree and 10 %. A per-class name without its class (``impact_energy_p90``) stands for every
contact class the scene has.

**Cost**: CPU seconds (``time.process_time``, so that other jobs on a shared machine do not count)
per simulated second, settling included, after the compiled kernels are loaded; and per ball.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DrumsimError
from .fidelity import REFERENCE, Setting, effective_key, hertz_step, pymunk_setting
from .plan import _duration as _dur
from .scene import Scene, load_scene


BULK = ("angle_of_repose", "com_lift_angle", "com_radius", "power_per_metre")
PER_CLASS = ("impact_rate", "impact_speed_p50", "impact_speed_p90", "impact_energy_p50", "impact_energy_p90")
#: What the study measures unless told: the bulk quantities, then per contact class ('_*'), the regime.
DEFAULT_QUANTITIES = BULK + tuple(f"{stem}_*" for stem in PER_CLASS) + ("regime",)
#: The tolerance of each quantity in the plain reading (absolute for angles, relative otherwise).
READING_TOLERANCE = {"angle_of_repose": 1.0, "com_lift_angle": 1.0, "com_radius": 0.02, "power_per_metre": 0.05,
                     "impact_rate": 0.10, "impact_speed": 0.10, "impact_energy": 0.10, "regime": 0.0}


def default_settings() -> list[Setting]:
    """The sweep of both backends' knobs (before equal effective settings are merged)."""
    hertz = [hertz_step(f) for f in (1.0, 0.5, 0.25)]
    hertz.append(Setting("hertz usual rule: t_c(1 m/s) / 20", "hertz",
                         {"impact_speed": 0.5, "dt_fraction": 0.05, "rayleigh_fraction": 0.5}, family="usual rule"))
    hertz += [hertz_step(0.5, soften=k) for k in (10.0, 100.0, 1000.0)]
    pym = [pymunk_setting(s, it) for s in (0.5, 0.25, 0.1) for it in (2, 5, 10)]
    pym.append(pymunk_setting(0.05, 10, family="step"))
    pym += [pymunk_setting(0.5, 2, sag, family="wall segments") for sag in (0.1, 0.5)]
    return hertz + pym


# --- quantities ----------------------------------------------------------------------------------


def _classes(scene: Scene) -> list[str]:
    from .comparison.quantities import CLASSES, _key

    return [_key(c) for c in CLASSES if c != "ball-part" or scene.chamber.obstacles]


def expand_quantities(names, scene: Scene) -> list[str]:
    """Quantity names of :data:`drumsim.comparison.QUANTITY`; a per-class stem (``impact_energy_p90``,
    or ``impact_rate_*`` where the stem alone is the all-class quantity) stands for each contact
    class of the scene; unknown names are refused with the known ones."""
    from .comparison.quantities import QUANTITY

    out: list[str] = []
    for name in names:
        stem = name[:-2] if name.endswith("_*") else name
        if name in QUANTITY:
            found = [name]
        else:
            found = [f"{stem}_{k}" for k in _classes(scene) if f"{stem}_{k}" in QUANTITY]
        if not found:
            stems = sorted({q.rsplit("_ball_", 1)[0] for q in QUANTITY if "_ball_" in q})
            raise DrumsimError(f"quantity {name!r} is unknown (quantities: {', '.join(QUANTITY)}; per contact "
                               f"class: {', '.join(stems)})")
        out += [f for f in found if f not in out]
    return out


def is_relative(name: str) -> bool:
    """Whether a tolerance on ``name`` is a fraction of the reference's value (dimensional
    quantities) rather than absolute (angles in degrees, dimensionless fractions, the regime)."""
    from .comparison.quantities import QUANTITY

    q = QUANTITY[name]
    return q.kind != "category" and q.unit not in ("deg", "")


def _reading_tolerance(name: str) -> float:
    for stem, tol in READING_TOLERANCE.items():
        if name == stem or name.startswith(stem + "_"):
            return tol
    return 0.1 if is_relative(name) else 1.0


# --- what a row holds ----------------------------------------------------------------------------


@dataclass
class QuantityError:
    """One quantity of one setting against the reference (SI units, angles in degrees)."""

    name: str
    unit: str
    relative: bool  # tolerances are fractions of the reference's value
    reference: float  # the reference's mean over seeds
    reference_se: float  # its standard error: the floor below which an error means nothing
    value: float  # this setting's mean over seeds
    difference: float  # value - reference
    se: float  # standard error of the difference
    dof: float
    tail: float = math.inf  # events beyond the percentile on its nearer side (the fewer side); inf if not a percentile
    paired: bool = False
    method: str = ""
    verdict: str = ""  # for the regime: the cross-validation verdict (same regime seed by seed)

    @property
    def scale(self) -> float:
        """What a tolerance is a multiple of: |reference| for relative quantities, else 1."""
        return abs(self.reference) if self.relative else 1.0

    @property
    def error(self) -> float:
        """|difference|, relative to |reference| where tolerances are relative."""
        return abs(self.difference) / self.scale if self.scale > 0 else math.nan

    @property
    def error_se(self) -> float:
        return self.se / self.scale if self.scale > 0 else math.nan

    @property
    def floor(self) -> float:
        """The reference's own standard error on the error's scale."""
        return self.reference_se / self.scale if self.scale > 0 else math.nan

    @property
    def bound(self) -> float:
        """One-sided 95 % upper bound of the error, |d| + t_0.95 SE, on the error's scale (the
        tolerance a setting can be shown to meet, if the run could also detect it)."""
        from .comparison import statistics as st

        if self.name == "regime":
            return self.error
        if not (math.isfinite(self.error) and math.isfinite(self.error_se)):
            return math.nan
        return self.error + st.t_quantile(1 - st.ALPHA, self.dof) * self.error_se

    def meets(self, tolerance: float):
        """The verdict (drumsim.comparison.statistics.Verdict) of this error on ``tolerance`` (on
        the error's scale: degrees, or a fraction of the reference)."""
        from .comparison import statistics as st
        from .comparison.quantities import MIN_TAIL_EVENTS

        band = tolerance * self.scale
        if self.name == "regime":
            v = self.verdict or st.UNDETERMINED
            return st.Verdict(v, self.difference, math.nan, math.nan, tolerance, math.nan,
                              1.0 if v != st.UNDETERMINED else math.nan, "the regime seed by seed")
        est = st.Estimate(self.difference, self.se, self.dof)
        if self.tail < MIN_TAIL_EVENTS:
            return st.Verdict(st.UNDETERMINED, self.difference, self.se, self.dof, band,
                              st.detectable_difference(self.se, self.dof),
                              MIN_TAIL_EVENTS / self.tail if self.tail > 0 else math.nan,
                              f"{self.tail:.3g} events beyond the percentile, fewer than {MIN_TAIL_EVENTS}")
        return st.verdict(est, band)

    def to_dict(self) -> dict[str, Any]:
        return dict(vars(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "QuantityError":
        nan = math.nan
        return cls(**{k: (nan if v is None and k not in ("name", "unit", "method", "verdict") else v)
                      for k, v in d.items()})


@dataclass
class Row:
    """One setting of the study: what it ran, what it cost and its error in each quantity."""

    setting: Setting
    effective: str  # the step as fractions of the named bounds, the knobs that matter
    dt: float  # s
    cpu: list[float]  # CPU seconds per run (one per seed), settling included
    simulated: float  # s simulated per run, settling included
    balls: int
    errors: dict[str, QuantityError] = field(default_factory=dict)
    failed: str = ""  # why the setting could not be run (then no errors)
    overlap: dict[str, float] = field(default_factory=dict)  # softened: class -> largest overlap / radius
    regimes: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        return self.setting.label

    @property
    def cost(self) -> float:
        """CPU seconds per simulated second (mean over seeds)."""
        return float(np.mean(self.cpu)) / self.simulated if self.cpu else math.nan

    @property
    def cost_per_ball(self) -> float:
        return self.cost / self.balls if self.balls else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {"setting": self.setting.to_dict(), "effective": self.effective, "dt": self.dt, "cpu": self.cpu,
                "simulated": self.simulated, "balls": self.balls, "cost": self.cost,
                "cost_per_ball": self.cost_per_ball, "failed": self.failed, "overlap": self.overlap,
                "regimes": self.regimes, "errors": {k: e.to_dict() for k, e in self.errors.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Row":
        return cls(Setting.from_dict(d["setting"]), d["effective"], d["dt"], list(d["cpu"]), d["simulated"],
                   d["balls"], {k: QuantityError.from_dict(e) for k, e in d.get("errors", {}).items()},
                   d.get("failed", ""), d.get("overlap", {}), d.get("regimes", []))


# --- the study -----------------------------------------------------------------------------------


@dataclass
class AccuracyStudy:
    """The outcome of :func:`accuracy_cost`: the reference and one :class:`Row` per setting."""

    scene: str
    quantities: list[str]
    seeds: list[int]
    duration: float  # s simulated per run after settling
    start: float  # s, start of the steady window
    reference: Row
    rows: list[Row]
    merged: dict[str, str] = field(default_factory=dict)  # label dropped -> the label it equals
    machine: dict[str, Any] = field(default_factory=dict)
    command: str = ""
    cpu_total: float = 0.0  # CPU seconds the study took (its runs and their reading)
    files: list[str] = field(default_factory=list)

    def row(self, label: str) -> Row:
        for r in [self.reference, *self.rows]:
            if r.label == label:
                return r
        raise KeyError(label)

    def find(self, setting: Setting) -> Row | None:
        """The row that ran ``setting`` (by label, following merges), or None."""
        label = self.merged.get(setting.label, setting.label)
        try:
            return self.row(label)
        except KeyError:
            return None

    def expand(self, tolerances: dict[str, float]) -> dict[str, float]:
        """Tolerances by quantity name: a per-class stem stands for each class the study measured."""
        out = {}
        for stem, t in tolerances.items():
            stem = stem[:-2] if stem.endswith("_*") else stem
            for n in self.quantities:
                if n == stem or (n.startswith(stem + "_ball_") and stem not in self.quantities):
                    out[n] = float(t)
        return out

    def pareto(self, name: str) -> list[Row]:
        """The rows on the front of cost against the error bound in ``name``, cheapest first: each
        is cheaper than every row with a smaller bound (so along it, more cost always buys less error)."""
        pts = sorted((r for r in self.rows if name in r.errors and math.isfinite(r.errors[name].bound)
                      and math.isfinite(r.cost)), key=lambda r: (r.cost, r.errors[name].bound))
        front, best = [], math.inf
        for r in pts:
            b = r.errors[name].bound
            if b < best:
                front.append(r)
                best = b
        return front

    def cheapest(self, tolerances: dict[str, float]) -> tuple[Row | None, list[tuple[Row, dict[str, Any]]]]:
        """The cheapest row that meets every tolerance (name -> tolerance on the error's scale), and
        every row cheaper than the reference with its verdicts, cheapest first."""
        from .comparison import statistics as st

        table = []
        for r in sorted((r for r in self.rows if not r.failed), key=lambda r: r.cost):
            table.append((r, {n: r.errors[n].meets(t) if n in r.errors else None for n, t in tolerances.items()}))
        for r, verdicts in table:
            if all(v is not None and v.verdict == st.GOOD for v in verdicts.values()):
                return r, table
        return None, table

    # -- text ----------------------------------------------------------------------------------

    def reading(self) -> str:
        """A plain reading: per quantity, at :data:`READING_TOLERANCE`, the cheapest setting shown
        to meet it and how much cheaper it is than the reference."""
        from .comparison import statistics as st

        lines = []
        for name in self.quantities:
            tol = _reading_tolerance(name)
            pick, table = self.cheapest({name: tol})
            what = _tolerance_text(name, tol, self.reference.errors.get(name))
            if pick is not None:
                e = pick.errors[name]
                lines.append(f"- {what}: **{pick.label}** is the cheapest shown to meet it, "
                             f"{self.reference.cost / pick.cost:.3g}x cheaper than the reference ({_err_text(e)}).")
                continue
            near = [(r, v[name]) for r, v in table if v[name] is not None and v[name].verdict == st.UNDETERMINED
                    and r.errors[name].error <= tol]
            shown_not = [r for r, v in table if v[name] is not None and v[name].verdict == st.NOT_GOOD]
            text = f"- {what}: no setting is shown to meet it at this run length"
            if near:
                r, v = near[0]
                more = v.more_data
                text += (f"; the cheapest whose error is within it, undecided, is {r.label} ({_err_text(r.errors[name])}"
                         + (f"; ~{more:.2g}x the data would decide it" if math.isfinite(more) else "") + ")")
            if shown_not:
                text += f"; {len(shown_not)} setting(s) shown not to meet it"
            lines.append(text + ".")
        return "\n".join(lines)

    def summary(self) -> str:
        lines = [f"scene      {self.scene}: {len(self.seeds)} seed(s) x {self.duration:.3g} s, window from "
                 f"{self.start:.3g} s; {len(self.rows)} settings against {self.reference.label}; "
                 f"{self.cpu_total / 3600:.2f} CPU-hours"]
        for r in [self.reference, *self.rows]:
            lines.append(f"  {r.label:40s} {r.cost:9.3g} CPU-s/s  dt {r.dt:.3g} s  "
                         + (f"FAILED: {r.failed}" if r.failed else r.effective))
        return "\n".join(lines) + "\n" + self.reading()

    def to_dict(self) -> dict[str, Any]:
        from .comparison.report import clean

        return clean({"scene": self.scene, "quantities": self.quantities, "seeds": self.seeds,
                      "duration": self.duration, "start": self.start, "reference": self.reference.to_dict(),
                      "rows": [r.to_dict() for r in self.rows], "merged": self.merged, "machine": self.machine,
                      "command": self.command, "cpu_total": self.cpu_total})

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AccuracyStudy":
        return cls(d["scene"], list(d["quantities"]), list(d["seeds"]), d["duration"], d["start"],
                   Row.from_dict(d["reference"]), [Row.from_dict(r) for r in d["rows"]], d.get("merged", {}),
                   d.get("machine", {}), d.get("command", ""), d.get("cpu_total", 0.0))

    def to_markdown(self) -> str:
        from .accuracy_report import markdown

        return markdown(self)

    def write(self, out: str | Path) -> list[Path]:
        """Write report.md, report.json and accuracy_cost.png into folder ``out``."""
        from .accuracy_report import plot

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        png = plot(self, out / "accuracy_cost.png")
        self.files = [str(png), str(out / "report.md"), str(out / "report.json")]
        (out / "report.json").write_text(json.dumps(self.to_dict(), indent=1))
        (out / "report.md").write_text(self.to_markdown())
        return [Path(f) for f in self.files]


def load_study(path: str | Path) -> AccuracyStudy:
    """A study saved by :meth:`AccuracyStudy.write` (its folder or its report.json)."""
    path = Path(path)
    if path.is_dir():
        path = path / "report.json"
    if not path.exists():
        raise DrumsimError(f"accuracy study {path} does not exist (write one with drumsim.accuracy_cost(..., out=DIR) "
                           "or `drumsim accuracy SCENE --out DIR`)")
    return AccuracyStudy.from_dict(json.loads(path.read_text()))


def _tolerance_text(name: str, tol: float, ref: QuantityError | None) -> str:
    if name == "regime":
        return "the regime, seed by seed"
    if ref is not None and ref.relative:
        return f"{name} within {tol:.0%}"
    unit = ref.unit if ref is not None else ""
    return f"{name} within {tol:g}{' ' + unit if unit else ''}"


def _err_text(e: QuantityError) -> str:
    if e.name == "regime":
        return f"{e.difference:.0%} of seeds in another regime"
    if e.relative:
        return f"error {e.error:.1%} +- {e.error_se:.1%}; the reference's own SE {e.floor:.1%}"
    return f"error {e.error:.3g} +- {e.error_se:.2g} {e.unit}; the reference's own SE {e.floor:.2g} {e.unit}"


# --- running it ----------------------------------------------------------------------------------


def describe_effective(setting: Setting, sim) -> str:
    """The step a built backend takes, as fractions of its named bounds, and the knobs that matter."""
    dt = sim.dt
    if setting.backend == "hertz":
        lim = sim.limits
        tc, tr = lim["contact_time"], lim["rayleigh_time"]
        from .backends.hertz import STABLE_CONTACT_FRACTION, STABLE_RAYLEIGH_FRACTION

        stable = {"0.2 t_c": STABLE_CONTACT_FRACTION * tc, "0.5 T_R": STABLE_RAYLEIGH_FRACTION * tr}
        bound = min(stable, key=stable.get)
        text = (f"dt = {dt / tc:.3g} t_c = {dt / tr:.3g} T_R = {dt / stable[bound]:.3g} of the stable limit "
                f"{bound} (t_c at {lim['impact_speed']:.3g} m/s)")
        return text + (f"; E / {setting.soften:g}" if setting.soften != 1 else "")
    if setting.backend == "pymunk":
        meta = sim.meta()
        r_min = float(np.min(sim.r))
        return (f"dt: travel {dt * meta['top_speed'] / r_min:.3g} r_min at {meta['top_speed']:.3g} m/s; "
                f"{meta['iterations']} iterations; {meta['wall_segments']} wall segments")
    return f"dt = {dt:.3g} s"


def softening_overlap(scene: Scene, speeds: dict[str, float]) -> dict[str, float]:
    """Largest overlap / radius of an elastic Hertz impact (Johnson 11.23) at the given speed per
    contact class ('ball-ball': closing speed, 'ball-wall' and 'ball-part': normal speed), for the
    scene's smallest mean-sized ball of each species against each other and each surface material
    (surfaces taken flat: a concave drum wall overlaps r / R more, a few per cent)."""
    from .effects.contact import effective_mass, hertz_max_overlap, hertz_stiffness
    from .initial import initial_balls

    balls = initial_balls(scene, 0)
    out: dict[str, float] = {}
    ch = scene.chamber
    surfaces = {"ball-wall": {ch.material} | {w.material or ch.material for w in ch.walls},
                "ball-part": {o.material or ch.material for o in ch.obstacles}}
    for sp in scene.species:
        r = sp.radius.average
        m = float(np.mean(balls.masses[balls.species == scene.species.index(sp)]))
        for other in scene.species:
            v = speeds.get("ball-ball", math.nan)
            p = scene.pair(sp.material, other.material)
            d = hertz_max_overlap(effective_mass(m, m), hertz_stiffness(p.effective_modulus, r / 2), v)
            out["ball-ball"] = max(out.get("ball-ball", 0.0), d / r)
        for cls, mats in surfaces.items():
            v = speeds.get(cls, math.nan)
            for name in mats:
                if not math.isfinite(v):
                    continue
                p = scene.pair(sp.material, name)
                d = hertz_max_overlap(m, hertz_stiffness(p.effective_modulus, r), v)
                out[cls] = max(out.get(cls, 0.0), d / r)
    return out


def machine() -> dict[str, Any]:
    """The machine a study ran on (its CPU seconds mean little without it)."""
    model = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    from . import __version__

    return {"cpu": model, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "drumsim": __version__,
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else []}


def _fastest_impacts(results) -> dict[str, float]:
    """Fastest recorded normal impact speed [m/s] per contact class over some runs."""
    from .geometry import CONTACT_CLASSES

    out: dict[str, float] = {}
    for res in results:
        imp = res.impacts
        for code, cls in CONTACT_CLASSES.items():
            sel = imp.kind == code
            if np.any(sel):
                out[cls] = max(out.get(cls, 0.0), float(np.max(imp.normal_speed[sel])))
    return out


def estimate_cpu(scene: Scene, settings: list[Setting], seeds: int, duration: float, seconds: float = 0.3
                 ) -> dict[str, float]:
    """Estimated CPU seconds of each setting's runs (label -> s), from :func:`drumsim.plan`'s
    short calibration of each (wall time of a loose bed: on a loaded machine an over-estimate,
    for a dense bed an under-estimate of up to ~1.5x); NaN for a setting that cannot run the scene."""
    from .plan import plan

    out = {}
    for s in settings:
        try:
            p = plan(s.scene(scene), backend=s.backend, duration=duration, options=s.options,
                     calibration_seconds=seconds)
        except DrumsimError:  # a setting that cannot run the scene (too soft): the study records why
            out[s.label] = math.nan
            continue
        out[s.label] = seeds * p.wall_time
    return out


def accuracy_cost(scene: Scene | str | Path, quantities=None, budget: float | None = None, *,
                  seeds=(0, 1, 2), duration: float | None = None, start: float | None = None,
                  frame_dt: float | None = None, settings: list[Setting] | None = None,
                  reference: Setting | None = None, out: str | Path | None = None, runs: str | Path | None = None,
                  progress: bool = False, command: str = "") -> AccuracyStudy:
    """Sweep both backends' fidelity knobs on ``scene`` and measure each setting's error and cost.

    quantities: names (default :data:`DEFAULT_QUANTITIES`; see :func:`expand_quantities`).
    budget: CPU seconds the study may take; without ``duration`` the runs are made as long as the
    estimate (:func:`estimate_cpu`) allows, and a budget too small for ``start`` + 1 s of window is
    refused with the estimate. seeds: at least two (the reference's seed-to-seed error needs them).
    duration, start, frame_dt: simulated seconds per run after settling, the start of the steady
    window (default :func:`drumsim.metrics.steady_window`'s), seconds between frames. settings:
    default :func:`default_settings`; reference: default :data:`REFERENCE`. runs: a folder that keeps each run (.npz) and is read
    instead of simulating again. out: write the report there.
    """
    from .comparison.quantities import QUANTITY
    from .comparison.runner import summarise
    from .comparison.verdicts import compare_quantity
    from .result import load_result
    from .run import run

    cpu0 = time.process_time()
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    seeds = [int(s) for s in seeds]
    if len(seeds) < 2:
        raise DrumsimError(f"accuracy_cost: seeds {seeds} must hold at least two (the reference's seed-to-seed "
                           "standard error needs them)")
    names = expand_quantities(quantities or DEFAULT_QUANTITIES, scene)
    settings = list(default_settings() if settings is None else settings)
    reference = REFERENCE if reference is None else reference
    labels = [s.label for s in [reference, *settings]]
    if len(set(labels)) != len(labels):
        raise DrumsimError(f"accuracy_cost: setting labels must be unique (got {labels})")

    # merge settings that build to the same run, and describe each
    from .backends import get_backend
    from .initial import initial_balls

    built: dict[tuple, str] = {}
    merged: dict[str, str] = {}
    kept: list[tuple[Setting, str, float]] = []
    for s in [reference, *settings]:
        sc = s.scene(scene)
        sim = get_backend(s.backend)(sc, initial_balls(sc, seeds[0]), options=s.options)
        key = effective_key(s, sim)
        if key in built:
            merged[s.label] = built[key]
            continue
        built[key] = s.label
        kept.append((s, describe_effective(s, sim), sim.dt))
        del sim

    if duration is None:
        duration = scene.duration
        if budget is not None:
            per_second = estimate_cpu(scene, [s for s, _, _ in kept], len(seeds), 1.0)
            settle = scene.initial.settle_duration
            rate = float(np.nansum(list(per_second.values()))) / (1.0 + settle)  # CPU s per simulated s, all runs
            duration = budget / rate - settle
            shortest = (start if start is not None else 0.0) + 1.0
            if duration < shortest:
                raise DrumsimError(f"accuracy_cost: budget {budget:.4g} CPU-s buys {max(duration, 0):.3g} s per run "
                                   f"(estimate: {rate:.3g} CPU-s per simulated second over {len(kept)} settings x "
                                   f"{len(seeds)} seeds); the shortest useful run is {shortest:.3g} s, "
                                   f"~{rate * (shortest + settle):.3g} CPU-s")
    elif budget is not None:
        est = float(np.nansum(list(estimate_cpu(scene, [s for s, _, _ in kept], len(seeds), duration).values())))
        if est > budget:
            raise DrumsimError(f"accuracy_cost: the study would take ~{est:.4g} CPU-s (estimate), over the budget "
                               f"{budget:.4g} CPU-s: shorten duration {duration:g} s or give fewer seeds or settings")
    duration = float(duration)
    simulated = duration + scene.initial.settle_duration
    folder = Path(runs) if runs is not None else None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(kept) * len(seeds), unit="run", desc=f"accuracy {scene.name}")
    warmed: set[str] = set()

    def one(s: Setting, seed: int):
        path = (folder / f"{_slug(s.label)}-{duration:g}s-{frame_dt or scene.frame_dt:g}-seed{seed}.npz"
                if folder is not None else None)
        if path is not None and path.exists():
            res = load_result(path)
        else:
            sc = s.scene(scene)
            if s.backend not in warmed:  # load the compiled kernels outside the timing (no settling)
                brief = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, settle_time=0.0))
                run(brief, backend=s.backend, options=s.options, duration=2 * (frame_dt or scene.frame_dt),
                    seed=seed, progress=False)
                warmed.add(s.backend)
            c0 = time.process_time()
            res = run(sc, backend=s.backend, options=s.options, duration=duration, frame_dt=frame_dt, seed=seed,
                      progress=False)
            res.meta["cpu_time"] = time.process_time() - c0
            if path is not None:
                res.save(path)
        if bar is not None:
            bar.update(1)
        return res

    def rows_of(s: Setting, effective: str, dt: float):
        results, summaries = [], []
        for seed in seeds:
            res = one(s, seed)
            results.append(res)
            summaries.append(summarise(res, s.label, start))
        return Row(s, effective, dt, [float(r.meta["cpu_time"]) for r in results], simulated, results[0].n_balls,
                   regimes=[x.regime for x in summaries]), results, summaries

    ref_row, ref_results, ref_runs = rows_of(*kept[0])
    fastest = _fastest_impacts(ref_results)
    window_start = float(np.mean([r.window_start for r in ref_runs]))
    applies = {n: QUANTITY[n].applies(scene) for n in names}
    for n in names:
        mc = compare_quantity(QUANTITY[n], "reference", "reference#", ref_runs, ref_runs, ref_results[0], applies[n])
        ref_row.errors[n] = _error(n, mc, ref_runs, ref_runs)
    rows = []
    for s, effective, dt in kept[1:]:
        overlap = softening_overlap(s.scene(scene), fastest) if s.soften != 1 else {}
        limit = float(get_backend("hertz").options["max_overlap"].default)
        if s.backend == "hertz" and overlap and max(overlap.values()) > s.options.get("max_overlap", limit):
            cls = max(overlap, key=overlap.get)
            rows.append(Row(s, effective, dt, [], simulated, ref_row.balls, failed=(
                f"E / {s.soften:g} lets the reference's fastest {cls} impact ({fastest[cls]:.3g} m/s) overlap "
                f"{overlap[cls]:.0%} of a radius, above max_overlap {limit:.0%}: not run"), overlap=overlap))
            if bar is not None:
                bar.update(len(seeds))
            continue
        try:
            row, results, summaries = rows_of(s, effective, dt)
        except DrumsimError as exc:
            rows.append(Row(s, effective, dt, [], simulated, ref_row.balls, failed=str(exc), overlap=overlap))
            continue
        row.overlap = overlap
        for n in names:
            mc = compare_quantity(QUANTITY[n], "reference", s.label, ref_runs, summaries, ref_results[0], applies[n])
            row.errors[n] = _error(n, mc, ref_runs, summaries)
        rows.append(row)
        del results
    if bar is not None:
        bar.close()
    names = [n for n in names if applies[n]]
    study = AccuracyStudy(scene.name, names, seeds, duration, window_start, ref_row, rows, merged, machine(),
                          command, time.process_time() - cpu0)
    if out is not None:
        study.write(out)
    return study


def _error(name: str, mc, ref_runs, runs) -> QuantityError:
    """A QuantityError from the cross-validation comparison ``mc`` of one quantity."""
    from .comparison.quantities import Items

    tail = math.inf
    if isinstance(ref_runs[0].readings.get(name), Items) and ref_runs[0].readings[name].events >= 0:
        tail = min(sum(r.readings[name].tail for r in ref_runs), sum(r.readings[name].tail for r in runs))
    ref, other = mc.reference, mc.other
    return QuantityError(name, mc.unit, is_relative(name), _num(mc.mean[ref]), _num(mc.side_se.get(ref)),
                         _num(mc.mean[other]), _num(mc.difference), _num(mc.standard_error), _num(mc.dof), tail,
                         mc.paired, mc.method, mc.verdict if name == "regime" else "")


def _num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in label).strip("_")


# --- the advisor ---------------------------------------------------------------------------------


@dataclass
class Advice:
    """The cheapest setting a study shows to meet every tolerance, and why."""

    scene: str
    tolerances: dict[str, float]  # expanded quantity name -> tolerance (degrees, or a fraction)
    pick: Row | None  # None: no setting cheaper than the reference is shown to meet them all
    reference: Row
    evidence: dict[str, dict[str, Any]]  # quantity -> error, its SE, the reference's SE, verdict, reason
    duration: float  # s simulated the wall time is expected for
    settle: float  # s of settling before it
    undecided: list[tuple[str, dict[str, str]]] = field(default_factory=list)  # cheaper rows not decided
    study: str = ""  # where the study came from
    study_duration: float = math.nan  # s per run of the study, after settling
    study_start: float = math.nan  # s, start of the study's steady window

    @property
    def setting(self) -> Setting:
        """The setting to run: the pick, or the reference when nothing cheaper is shown to do."""
        return (self.pick or self.reference).setting

    @property
    def expected_cpu_time(self) -> float:
        """CPU seconds a run of ``duration`` takes with the setting, on the study's machine (the
        wall time on one idle core of it)."""
        return (self.pick or self.reference).cost * (self.duration + self.settle)

    @property
    def speedup(self) -> float:
        """The reference's cost over the pick's (1 when the pick is the reference)."""
        return self.reference.cost / (self.pick or self.reference).cost

    def __str__(self) -> str:
        tol = ", ".join(f"{k} {_tol_value(v, self.evidence[k])}" for k, v in self.tolerances.items())
        chosen = self.pick or self.reference
        head = (f"{self.scene}: for {tol}, the cheapest setting shown to meet every tolerance is "
                f"{chosen.setting.describe()} ({chosen.label}): {chosen.cost:.3g} CPU-s per simulated second, "
                f"{self.speedup:.3g}x cheaper than the reference; a {self.duration:g} s run takes "
                f"~{_dur(self.expected_cpu_time)} of CPU (the wall time on an idle core of the study's machine)")
        if self.pick is None:
            head = (f"{self.scene}: for {tol}, no setting cheaper than the reference is shown to meet every "
                    f"tolerance; run the reference, {chosen.setting.describe()}: {chosen.cost:.3g} CPU-s per "
                    f"simulated second, ~{_dur(self.expected_cpu_time)} for {self.duration:g} s")
        lines = [head, f"evidence ({self.study or 'study run now'}):"]
        for k, e in self.evidence.items():
            lines.append(f"  {k:30s} {e['verdict']:16s} {e['text']}")
        for label, verdicts in self.undecided[:3]:
            lines.append(f"  cheaper but undecided: {label}: " + "; ".join(f"{k} {v}" for k, v in verdicts.items()))
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        from .comparison.report import clean

        return clean({"scene": self.scene, "tolerances": self.tolerances,
                      "setting": self.setting.to_dict(), "pick": self.pick.label if self.pick else None,
                      "cost": (self.pick or self.reference).cost, "reference_cost": self.reference.cost,
                      "speedup": self.speedup, "duration": self.duration, "expected_cpu_time": self.expected_cpu_time,
                      "evidence": self.evidence, "undecided": self.undecided, "study": self.study})

    def check(self, scene: Scene | str | Path, seeds=(100, 101, 102), duration: float | None = None,
              start: float | None = None) -> dict[str, dict[str, Any]]:
        """Run the chosen setting again on other ``seeds`` (for the study's duration and window unless
        given) and compare each quantity with the study's reference: ``within`` when |difference| <=
        tolerance + t_0.975 SE, SE of the difference of the fresh runs' mean and the reference's (the
        stated errors); the regime must be the reference's on every fresh seed. Returns quantity ->
        the fresh mean and SE, the reference's, the difference, its SE, the error and ``within``."""
        from .comparison import statistics as st
        from .comparison.quantities import QUANTITY
        from .comparison.runner import summarise
        from .comparison.verdicts import compare_quantity
        from .run import run

        if not isinstance(scene, Scene):
            scene = load_scene(scene)
        s = self.setting
        duration = self.study_duration if duration is None else duration
        start = self.study_start if start is None and math.isfinite(self.study_start) else start
        runs, first = [], None
        for seed in seeds:
            res = run(s.scene(scene), backend=s.backend, options=s.options, duration=duration, seed=seed,
                      progress=False)
            first = first or res
            runs.append(summarise(res, s.label, start))
        out = {}
        for name, tol in self.tolerances.items():
            ref = self.reference.errors[name]
            if name == "regime":
                usual = max(set(self.reference.regimes), key=self.reference.regimes.count)
                regimes = [r.regime for r in runs]
                out[name] = {"regimes": regimes, "reference": usual, "within": all(x == usual for x in regimes)}
                continue
            # the fresh runs' own mean and standard error (the comparison's one-side estimate)
            mc = compare_quantity(QUANTITY[name], "fresh", "fresh#", runs, runs, first)
            mean, se_new = mc.mean["fresh"], mc.side_se["fresh"]
            d = mean - ref.reference
            se = math.hypot(se_new, ref.reference_se)
            dof = st.satterthwaite([se_new, ref.reference_se], [max(len(seeds) - 1, 1), ref.dof])
            limit = tol * ref.scale + st.t_quantile(1 - st.ALPHA / 2, dof) * se
            out[name] = {"mean": mean, "se": se_new, "reference": ref.reference, "reference_se": ref.reference_se,
                         "difference": d, "difference_se": se, "error": abs(d) / ref.scale,
                         "tolerance": tol, "within": bool(abs(d) <= limit)}
        return out


def _tol_value(tol: float, e: dict[str, Any]) -> str:
    if e.get("relative"):
        return f"within {tol:.0%}"
    if e.get("unit"):
        return f"within {tol:g} {e['unit']}"
    return "the same" if e.get("name") == "regime" else f"within {tol:g}"


def advise(scene: Scene | str | Path, tolerances: dict[str, float], study: AccuracyStudy | str | Path | None = None,
           for_duration: float | None = None, **study_options) -> Advice:
    """The cheapest backend and setting that meets every tolerance on ``scene``, by a study of it.

    tolerances: quantity -> tolerance, absolute for angles (degrees) and fractions, relative for
    the rest (``{"angle_of_repose": 1.0, "impact_energy_p90": 0.10}``: 1 degree, 10 %); a per-class
    stem stands for every class. study: an :class:`AccuracyStudy`, a saved one (folder or
    report.json), or None to run :func:`accuracy_cost` now with ``study_options`` (and the
    tolerances' quantities). for_duration: the simulated seconds of the run whose wall time is
    expected (default: the scene's duration).
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if not tolerances:
        raise DrumsimError("advise: tolerances must name at least one quantity (e.g. {'angle_of_repose': 1.0})")
    for k, v in tolerances.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise DrumsimError(f"advise: tolerance {k} = {v!r} must be a number >= 0 (degrees for angles, "
                               "a fraction such as 0.1 for the rest)")
    where = ""
    if study is None:
        study = accuracy_cost(scene, quantities=list(tolerances), **study_options)
    elif not isinstance(study, AccuracyStudy):
        where = str(study)
        study = load_study(study)
    if study.scene != scene.name:
        raise DrumsimError(f"advise: the study is of scene '{study.scene}', not '{scene.name}'")
    tol: dict[str, float] = {}
    for name, value in tolerances.items():
        for n in expand_quantities([name], scene):
            tol[n] = float(value)
    missing = [n for n in tol if n not in study.quantities]
    if missing:
        raise DrumsimError(f"advise: the study did not measure {', '.join(missing)} (it has: "
                           f"{', '.join(study.quantities)})")
    pick, table = study.cheapest(tol)
    chosen = pick or study.reference
    evidence = {}
    for n, t in tol.items():
        e = chosen.errors[n]
        v = e.meets(t) if pick is not None else None
        evidence[n] = {"name": n, "unit": e.unit, "relative": e.relative, "tolerance": t,
                       "error": e.error, "error_se": e.error_se, "bound": e.bound, "reference_se": e.floor,
                       "verdict": v.verdict if v is not None else "the reference",
                       "reason": v.reason if v is not None else "",
                       "text": _err_text(e) if pick is not None else f"the reference's own SE {_floor_text(e)}"}
    from .comparison import statistics as st

    undecided = [(r.label, {n: v.verdict for n, v in vs.items() if v is not None and v.verdict != st.GOOD})
                 for r, vs in table if (pick is None or r.cost < pick.cost)
                 and all(v is not None and v.verdict != st.NOT_GOOD for v in vs.values())]
    settle = scene.initial.settle_duration
    return Advice(scene.name, tol, pick, study.reference, evidence,
                  scene.duration if for_duration is None else float(for_duration), settle, undecided, where,
                  study.duration, study.start)


def _floor_text(e: QuantityError) -> str:
    return f"{e.floor:.1%}" if e.relative else f"{e.floor:.2g} {e.unit}"
