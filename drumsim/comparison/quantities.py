"""What a cross-validation compares: the quantities read from a run, and the band of each.

A :class:`Quantity` reads one run (through a :class:`drumsim.metrics.Analysis`, so the bed is
analysed once per run) into a :class:`Reading`: the run's value, and what its error is taken
from: a per-frame series over the steady window (the value is its weighted mean), per-frame items
for a statistic that is not a mean (a percentile of impacts, the active-layer thickness), or a
single value per run. A band is the largest difference that does not matter for the quantity,
stated with its source (a measurement resolution, a literature figure, a process-engineering
need); it never depends on the noise.

Impacts count only contacts that begin closing faster than sqrt(2 g r)
(:func:`drumsim.metrics.reference_impact_speed`), per contact class.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .. import metrics as M
from ..geometry import CONTACT_CLASSES
from ..metrics.surface import layer_thickness
from ..result import PART_CLASSES, Result

#: Where a band comes from.
RESOLUTION, LITERATURE, PROCESS = "measurement resolution", "literature", "process-engineering need"


@dataclass
class Series:
    """A per-frame series over the window (W frames); the quantity is its weighted mean."""

    times: np.ndarray  # (W,) [s]
    values: np.ndarray  # (W,), nan where undefined
    weights: np.ndarray  # (W,) >= 0


@dataclass
class Items:
    """Per-frame items over the window, for a statistic that is not a mean of frames."""

    times: np.ndarray  # (W,) [s]
    items: list  # (W,) one item per frame (e.g. the impacts begun since the frame before)
    merge: Callable[[list], Any]  # items of consecutive frames -> one block
    reduce: Callable[[list], float]  # blocks -> the statistic
    companion: Series  # a series of the same process whose batch length sets the block length
    events: int = -1  # events behind the statistic (-1: not an event statistic)
    tail: float = math.inf  # events beyond the percentile on its nearer side


@dataclass
class Single:
    """One value per run, no time series (the error comes from the spread over seeds)."""

    value: float


@dataclass
class Category:
    """A categorical reading (the flow regime)."""

    value: str


Reading = Series | Items | Single | Category


@dataclass(frozen=True)
class Quantity:
    """A scalar read from a run, and the band within which two setups count as agreeing."""

    name: str
    label: str
    unit: str
    band: Callable[[Result, float], float]  # (a reference run, reference mean) -> absolute band
    reason: str  # one line: why this band
    source: str = PROCESS  # RESOLUTION, LITERATURE or PROCESS
    kind: str = "frames"  # 'frames', 'items', 'single' or 'category'
    applies: Callable[[Any], bool] = field(default=lambda scene: True)  # does it exist in a scene?


def _rel(frac: float) -> Callable[[Result, float], float]:
    return lambda res, ref: frac * abs(ref)


def _mean_radius(res: Result) -> float:
    return float(np.mean(res.radii))


def _has_part(scene) -> bool:
    return bool(scene.chamber.obstacles) or bool(scene.parts)


CLASSES = tuple(CONTACT_CLASSES.values())  # 'ball-ball', 'ball-wall', 'ball-part'
PERCENTILES = (50, 90, 99)
#: A percentile needs this many events beyond it (on its nearer side): fewer, and one event more
#: or less moves it by a large step (and the bootstrap cannot resolve a tail it has not seen).
MIN_TAIL_EVENTS = 30


def _key(cls: str) -> str:
    return cls.replace("-", "_")


def _impact_quantities() -> tuple[Quantity, ...]:
    out = []
    for cls in CLASSES:
        k = _key(cls)
        applies = _has_part if cls == "ball-part" else (lambda scene: True)
        out += [
            Quantity(f"impact_rate_{k}", f"{cls} impacts faster than sqrt(2 g r), per ball", "1/s", _rel(0.2),
                     "20 %: the resolution of wear and finish rates built on impact counts is no better",
                     PROCESS, applies=applies),
            Quantity(f"impact_energy_rate_{k}", f"{cls} impact energy of those, per ball", "W", _rel(0.2),
                     "20 %, as the impact rate", PROCESS, applies=applies),
        ]
        for q in PERCENTILES:
            out.append(Quantity(f"impact_speed_p{q}_{k}", f"{cls} normal impact speed, {q}th percentile", "m/s",
                                _rel(0.1), "10 %: impact energy goes as v^2, so 20 % in energy", PROCESS,
                                "items", applies))
        for q in PERCENTILES:
            out.append(Quantity(f"impact_energy_p{q}_{k}", f"{cls} impact energy 1/2 m* v_n^2, {q}th percentile",
                                "J", _rel(0.2), "20 %, as the impact rate", PROCESS, "items", applies))
    return tuple(out)


#: Rigid parts compared one by one (Scene.parts in order; a scene with more compares the first ones).
MAX_PARTS = 4


def _free_parts(scene) -> int:
    return sum(p.is_free for p in scene.parts)


def _part_quantities() -> tuple[Quantity, ...]:
    """Per part-contact class (media-part, part-part, part-wall: drumsim.metrics.parts), the rate and
    energy rate of the contacts the run kept (from a tenth of sqrt(2 g r)) and the percentiles of
    their impact energy; per part (#0 .. MAX_PARTS-1) the media's impact rate and sliding power on
    its faces and on its edges, and the normal load on it."""
    applies = {"media-part": lambda scene: bool(scene.parts),
               "part-part": lambda scene: len(scene.parts) > 1 and _free_parts(scene) > 0,
               "part-wall": lambda scene: _free_parts(scene) > 0}
    out = []
    for cls in PART_CLASSES.values():
        k = _key(cls)
        out += [Quantity(f"part_contact_rate_{k}", f"{cls} contacts (rigid parts)", "1/s", _rel(0.2),
                         "20 %, as the impact rates", PROCESS, applies=applies[cls]),
                Quantity(f"part_energy_rate_{k}", f"{cls} impact energy rate", "W", _rel(0.2),
                         "20 %, as the impact rates", PROCESS, applies=applies[cls])]
        out += [Quantity(f"part_energy_p{q}_{k}", f"{cls} impact energy 1/2 m* v_n^2, {q}th percentile", "J",
                         _rel(0.2), "20 %, as the impact rate", PROCESS, "items", applies[cls]) for q in PERCENTILES]
    for p in range(MAX_PARTS):
        has = (lambda scene, p=p: len(scene.parts) > p)
        for where in ("faces", "edges"):
            out += [Quantity(f"part{p}_impact_rate_{where}", f"part #{p}: media impacts on its {where}", "1/s",
                             _rel(0.2), "20 %, as the impact rates", PROCESS, applies=has),
                    Quantity(f"part{p}_sliding_power_{where}", f"part #{p}: media sliding power sum F_n |v_t| on its "
                             f"{where}", "W", _rel(0.2), "20 %: the resolution of wear rates built on it",
                             PROCESS, applies=has)]
        out.append(Quantity(f"part{p}_load", f"part #{p}: mean normal load of the media", "N", _rel(0.1),
                            "10 %, as the power it transmits", PROCESS, applies=has))
    return tuple(out)


#: The quantities compared, in report order. Angles are reported in degrees.
QUANTITIES: tuple[Quantity, ...] = (
    Quantity("angle_of_repose", "dynamic angle of repose", "deg",
             lambda res, ref: math.degrees(math.atan(_mean_radius(res) / res.scene.chamber.radius)),
             "the tilt of a one-radius step over the ~R of fitted surface: the surface is known to a ball radius",
             RESOLUTION),
    Quantity("toe_angle", "toe angle", "deg",
             lambda res, ref: math.degrees(2 * _mean_radius(res) / res.scene.chamber.radius),
             "one ball diameter along the wall", RESOLUTION),
    Quantity("shoulder_angle", "shoulder angle", "deg",
             lambda res, ref: math.degrees(2 * _mean_radius(res) / res.scene.chamber.radius),
             "one ball diameter along the wall", RESOLUTION),
    Quantity("com_lift_angle", "bed centre-of-mass lift angle", "deg",
             lambda res, ref: math.degrees(0.1 * abs(math.tan(math.radians(ref)))) if ref == ref else math.nan,
             "the change that alters the gravity torque M g r sin(angle), hence the power, by 10 %", PROCESS),
    Quantity("com_radius", "bed centre-of-mass radius", "m", _rel(0.1),
             "10 %: alters the gravity torque, hence the power, by 10 %", PROCESS),
    Quantity("power_per_metre", "power draw per metre, -tau omega / depth", "W/m", _rel(0.1),
             "10 %: a power estimate within 10 % is good enough to size a drive", PROCESS),
    Quantity("dissipated_power_per_metre", "dissipated power per metre", "W/m", _rel(0.1),
             "10 %, as the power draw it balances in a steady state", PROCESS),
    Quantity("kinetic_energy_translational", "translational kinetic energy", "J", _rel(0.1),
             "10 %: the agitation the finish depends on, to the accuracy of the power", PROCESS),
    Quantity("kinetic_energy_rotational", "rotational kinetic energy", "J", _rel(0.1),
             "10 %, as the translational energy", PROCESS),
    Quantity("flow_energy", "kinetic energy relative to the chamber", "J", _rel(0.1),
             "10 %, as the translational energy", PROCESS),
    Quantity("flight_fraction", "fraction of balls in flight", "", lambda res, ref: 3.0 / res.n_balls,
             "three balls of the bed: fewer cannot be told from a hop", RESOLUTION),
    Quantity("rigid_fraction", "fraction moving rigidly with the chamber", "", lambda res, ref: 0.05,
             "0.05: the edge of the passive zone moves by about one ball layer", RESOLUTION),
    Quantity("slip", "slip of the wall layer", "", lambda res, ref: 0.05, "5 % of the wall speed", PROCESS),
    Quantity("active_layer", "active-layer thickness", "m", lambda res, ref: 2 * _mean_radius(res),
             "one ball diameter: the layer's edge is resolved to a ball", RESOLUTION, "items"),
    Quantity("impact_rate", "impacts faster than sqrt(2 g r), per ball", "1/s", _rel(0.2),
             "20 %: the resolution of wear and finish rates built on impact counts is no better", PROCESS),
    Quantity("impact_energy_rate", "impact energy of those, per ball", "W", _rel(0.2),
             "20 %, as the impact rate", PROCESS),
    Quantity("impact_speed_p90", "90th percentile of those impacts' normal speed", "m/s", _rel(0.1),
             "10 %: impact energy goes as v^2, so 20 % in energy", PROCESS, "items"),
    Quantity("mixing", "Lacey mixing index at the end", "", lambda res, ref: 0.1,
             "0.1: Lacey values closer than that read as the same state of mixing", PROCESS, "single"),
    *_impact_quantities(),
    *_part_quantities(),
    Quantity("regime", "flow regime", "", lambda res, ref: math.nan,
             "the same regime on both setups, seed by seed", RESOLUTION, "category"),
)

QUANTITY = {q.name: q for q in QUANTITIES}


# --- reading a run ----------------------------------------------------------------------------------


def measure(result: Result | M.Analysis, start: float | None = None) -> dict[str, float]:
    """The value of each quantity of :data:`QUANTITIES` in one run (nan where a metric does not
    apply), plus '_regime' and '_froude'."""
    values, _ = read(result, start)
    return values


def read(result: Result | M.Analysis, start: float | None = None) -> tuple[dict[str, Any], dict[str, Reading]]:
    """One run's values (as :func:`measure`) and readings (what each value's error comes from)."""
    an = M.analysis(result)
    res = an.result
    nan = math.nan
    deg = math.degrees
    mask = an.window(start)
    times = res.times[mask]
    w_frames = len(times)
    rep = M.angle_of_repose(an, start)
    com = M.bed_centre_of_mass(an, start)
    power = M.power_draw(an, start)
    diss = M.dissipated_power(an, start)
    ke = M.kinetic_energy(an, start)
    reg = M.flow_regime(an, start)
    sig = M.signatures(an, start)
    layer = M.active_layer(an, start)
    # impacts faster than sqrt(2 g r), or than the speed above which the run kept impact rows
    v_min = max(M.reference_impact_speed(an), float(res.impacts.min_speed))
    spec = M.impact_spectrum(an, start, min_speed=v_min)
    values: dict[str, Any] = {
        "angle_of_repose": deg(rep.mean), "toe_angle": deg(rep.mean_toe_angle),
        "shoulder_angle": deg(rep.mean_shoulder_angle), "com_lift_angle": deg(com.mean_lift_angle),
        "com_radius": com.mean_radius, "power_per_metre": power.power_per_metre,
        "dissipated_power_per_metre": diss.mean_per_metre,
        "kinetic_energy_translational": ke.mean_translational, "kinetic_energy_rotational": ke.mean_rotational,
        "flow_energy": ke.mean_flow, "flight_fraction": reg.flight_fraction, "rigid_fraction": reg.rigid_fraction,
        "slip": reg.slip, "active_layer": layer.thickness, "impact_rate": spec.classes["all"].rate_per_ball,
        "impact_energy_rate": spec.classes["all"].energy_rate / res.n_balls if res.n_balls else nan,
        "impact_speed_p90": spec.classes["all"].p90_speed, "mixing": M.mixing_index(an).final,
        "regime": reg.regime,
    }
    ones = np.ones(w_frames)

    def series(v, w=None) -> Series:
        return Series(times, np.asarray(v, float), ones if w is None else np.asarray(w, float))

    # frame k's interval is (t_{k-1}, t_k]; the window's first frame has none inside the window
    dt = np.diff(res.times)[np.flatnonzero(mask)[1:] - 1] if w_frames > 1 else np.zeros(0)
    interval = np.concatenate([[0.0], dt]) if w_frames else np.zeros(0)
    depth = an.scene.depth
    omega = res.chamber_angular_velocity
    omega_mid = np.concatenate([[omega[0]], 0.5 * (omega[1:] + omega[:-1])])
    first = np.zeros(w_frames, bool)
    first[:1] = np.flatnonzero(mask)[:1] == 0  # frame 0 has no interval before it
    power_series = np.where(first, nan, -res.chamber_torque[mask] * omega_mid[mask] / depth)
    diss_rate = np.concatenate([[nan], np.diff(res.dissipated_energy[mask]) / np.maximum(dt, 1e-300)]) / depth
    readings: dict[str, Reading] = {
        "angle_of_repose": series(np.degrees(rep.angle)),
        "toe_angle": series(np.degrees(rep.toe_angle)),
        "shoulder_angle": series(np.degrees(rep.shoulder_angle)),
        "com_lift_angle": series(np.degrees(com.lift_angle[mask])),
        "com_radius": series(com.radius[mask]),
        "power_per_metre": series(power_series),
        "dissipated_power_per_metre": series(diss_rate, interval),
        "kinetic_energy_translational": series(res.kinetic_energy_translational[mask]),
        "kinetic_energy_rotational": series(res.kinetic_energy_rotational[mask]),
        "flow_energy": series(ke.flow[mask]),
        "flight_fraction": series(sig.flight),
        "rigid_fraction": series(sig.rigid),
        "slip": series(np.where(sig.slip_weight > 0, 1.0 - sig.slip_turn / np.maximum(sig.slip_weight, 1e-300), nan),
                       sig.slip_weight),
        "mixing": Single(values["mixing"]),
        "regime": Category(reg.regime),
    }
    flow = readings["flow_energy"]
    assert isinstance(flow, Series)
    readings["active_layer"] = _layer_items(an, start, times, flow)

    # impacts above sqrt(2 g r) in the window, by frame interval and class
    imp = res.impacts
    energy = M.impact_energies(an)
    t0, t1 = (float(times[0]), float(times[-1])) if w_frames else (nan, nan)
    keep = (imp.time >= t0 - 1e-12) & (imp.time <= t1 + 1e-12) & (imp.normal_speed >= v_min)
    frame_of = np.searchsorted(times, imp.time[keep] - 1e-12, side="left").clip(0, max(w_frames - 1, 0))
    kinds, speeds, energies = imp.kind[keep], imp.normal_speed[keep], energy[keep]
    n = res.n_balls
    per_ball_dt = np.where(interval > 0, interval * n, nan)
    for code, cls in [*CONTACT_CLASSES.items(), (None, "all")]:
        sel = kinds == code if code is not None else np.ones(len(kinds), bool)
        fk, v, e = frame_of[sel], speeds[sel], energies[sel]
        count = np.bincount(fk, minlength=w_frames).astype(float)
        esum = np.bincount(fk, weights=e, minlength=w_frames)
        rate = Series(times, count / per_ball_dt, interval)
        erate = Series(times, esum / per_ball_dt, interval)
        order = np.argsort(fk, kind="stable")
        splits = np.searchsorted(fk[order], np.arange(1, w_frames))
        v_items, e_items = np.split(v[order], splits), np.split(e[order], splits)
        if cls == "all":
            readings["impact_rate"], readings["impact_energy_rate"] = rate, erate
            readings["impact_speed_p90"] = _percentile_items(times, v_items, 90, rate)
            continue
        k = _key(cls)
        readings[f"impact_rate_{k}"], readings[f"impact_energy_rate_{k}"] = rate, erate
        c = spec.classes[cls]
        values[f"impact_rate_{k}"] = c.rate_per_ball
        values[f"impact_energy_rate_{k}"] = c.energy_rate / n if n else nan
        for q in PERCENTILES:
            values[f"impact_speed_p{q}_{k}"] = float(np.percentile(v, q)) if len(v) else nan
            values[f"impact_energy_p{q}_{k}"] = float(np.percentile(e, q)) if len(e) else nan
            readings[f"impact_speed_p{q}_{k}"] = _percentile_items(times, v_items, q, rate)
            readings[f"impact_energy_p{q}_{k}"] = _percentile_items(times, e_items, q, rate)
    _read_parts(res, times, mask, interval, values, readings)
    if not math.isfinite(v_min):  # the run kept no impact rows: no impact quantity, rather than zeros
        for k in values:
            if k.startswith("impact_"):
                values[k] = nan
                if isinstance(readings[k], Series):
                    readings[k] = Series(times, np.full(w_frames, nan), np.zeros(w_frames))
    values["_regime"] = reg.regime
    values["_froude"] = reg.froude
    return values, readings


def _read_parts(res: Result, times, mask, interval, values, readings) -> None:
    """The part quantities (:func:`_part_quantities`) of one run into ``values`` and ``readings``;
    NaN where the run has no part record (or the scene not the part)."""
    nan = math.nan
    w_frames = len(times)
    names = [q.name for q in _part_quantities()]
    for name in names:
        values[name] = nan
        readings[name] = Series(times, np.full(w_frames, nan), np.zeros(w_frames))
    rec, rows = res.part_record, res.part_contacts
    if rec is None or rows is None or not w_frames:
        return
    t0, t1 = float(times[0]), float(times[-1])
    duration = t1 - t0
    with np.errstate(divide="ignore", invalid="ignore"):
        per_s = np.where(interval > 0, 1.0 / np.where(interval > 0, interval, 1.0), nan)
    keep = (rows.time > t0 + 1e-12) & (rows.time <= t1 + 1e-12) & ~((rows.kind == 1) & (rows.part > rows.other))
    rr = rows.select(keep)
    frame_of = np.searchsorted(times, rr.time - 1e-12, side="left").clip(0, w_frames - 1)
    energies = rr.energies
    for code, cls in PART_CLASSES.items():
        k = _key(cls)
        sel = rr.kind == code
        fk, e = frame_of[sel], energies[sel]
        count = np.bincount(fk, minlength=w_frames).astype(float)
        rate = Series(times, count * per_s, interval)
        readings[f"part_contact_rate_{k}"] = rate
        readings[f"part_energy_rate_{k}"] = Series(times, np.bincount(fk, weights=e, minlength=w_frames) * per_s,
                                                   interval)
        values[f"part_contact_rate_{k}"] = len(fk) / duration if duration > 0 else nan
        values[f"part_energy_rate_{k}"] = float(e.sum()) / duration if duration > 0 else nan
        order = np.argsort(fk, kind="stable")
        items = np.split(e[order], np.searchsorted(fk[order], np.arange(1, w_frames)))
        for q in PERCENTILES:
            values[f"part_energy_p{q}_{k}"] = float(np.percentile(e, q)) if len(e) else nan
            readings[f"part_energy_p{q}_{k}"] = _percentile_items(times, items, q, rate)
    frames = np.flatnonzero(mask)
    media = rr.select(rr.kind == 0)
    media_frame = frame_of[rr.kind == 0]
    for p in range(min(len(rec.names), MAX_PARTS)):
        cells = rec.cell_part == p
        load = rec.impulse[frames][:, 0, cells].sum(axis=1) * per_s
        readings[f"part{p}_load"] = Series(times, load, interval)
        values[f"part{p}_load"] = float(rec.impulse[frames[1:]][:, 0, cells].sum()) / duration if duration > 0 else nan
        for where, edge in (("faces", 0), ("edges", 1)):
            mine = cells & (rec.cell_kind == edge)
            slide = rec.sliding_work[frames][:, 0, mine].sum(axis=1)
            readings[f"part{p}_sliding_power_{where}"] = Series(times, slide * per_s, interval)
            values[f"part{p}_sliding_power_{where}"] = float(slide[1:].sum()) / duration if duration > 0 else nan
            hit = (media.part == p) & mine[media.cell]
            count = np.bincount(media_frame[hit], minlength=w_frames).astype(float)
            readings[f"part{p}_impact_rate_{where}"] = Series(times, count * per_s, interval)
            values[f"part{p}_impact_rate_{where}"] = float(hit.sum()) / duration if duration > 0 else nan


def _concat(items: list) -> np.ndarray:
    return np.concatenate(items) if items else np.zeros(0)


def _percentile_items(times, items, q, rate: Series) -> Items:
    n = int(sum(len(x) for x in items))

    def reduce(blocks):
        x = _concat(blocks)
        return float(np.percentile(x, q)) if len(x) else math.nan

    return Items(times, items, _concat, reduce, rate, n, n * min(q, 100 - q) / 100)


def _layer_items(an, start, times, companion: Series) -> Items:
    prof = M.layer_profile(an, start)
    if prof is None:
        return Items(times, [None] * len(times), lambda xs: None, lambda blocks: math.nan, companion)
    edges = prof.edges

    def merge(rows):
        return (np.sum([r[0] for r in rows], axis=0), np.sum([r[1] for r in rows], axis=0))

    def reduce(blocks):
        return layer_thickness(edges, np.sum([b[0] for b in blocks], axis=0),
                                         np.sum([b[1] for b in blocks], axis=0))

    return Items(times, list(zip(prof.counts, prof.sums)), merge, reduce, companion)
