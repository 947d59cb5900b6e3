"""Finishing intensity: what the media (and the other parts, and the walls) do to each rigid part.

Read from a run's :class:`~drumsim.result.PartRecord` (normal impulse and sliding work per perimeter
cell and frame interval) and :class:`~drumsim.result.PartContacts` (a row per contact begun), over
the steady window, per unit length of outline along the perimeter, faces and edges apart:

* impact count rate [1/(s m)], impact energy rate, normal 1/2 m* v_n^2 and total
  1/2 m* (v_n^2 + v_t^2) [W/m], from the rows;
* normal impulse rate, i.e. the mean normal load [N/m], and the sliding power
  sum F_n |v_t| dt / T [W/m] (the Archard / Preston wear measure: removal ~ load x sliding
  distance), from the cells;
* totals per part, faces and edges apart (an edge of radius 0 has no length: its values are per
  edge, the per-metre ones NaN); the part's own motion (spin, where it rides in the drum frame);
* per contact class (media-part, part-part, part-wall): counts, rates, and percentiles of the
  impact energy with the events behind each (:func:`part_impact_classes`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DrumsimError
from ..result import PART_CLASSES, Result
from .bed import Analysis, analysis

PERCENTILES = (50, 90, 99)


@dataclass
class PartIntensity:
    """One part over the window [start, start + duration] (C cells of its perimeter)."""

    name: str
    free: bool
    start: float  # s
    duration: float  # s
    perimeter: float  # m
    cell_s0: np.ndarray  # (C,) [m]
    cell_length: np.ndarray  # (C,) [m] (0 at a sharp corner)
    cell_edge: np.ndarray  # (C,) bool: on a corner (an edge of the part), else a face
    impacts: np.ndarray  # (C,) media-part contacts begun at least min_speed fast
    impact_rate: np.ndarray  # (C,) [1/s]
    energy_rate: np.ndarray  # (C,) [W] normal 1/2 m* v_n^2 per second
    total_energy_rate: np.ndarray  # (C,) [W] 1/2 m* (v_n^2 + v_t^2) per second
    load: np.ndarray  # (C,) [N] normal impulse per second (mean normal force), media-part
    sliding_power: np.ndarray  # (C,) [W] sum F_n |v_t| dt per second, media-part
    min_speed: float  # m/s, rows below were not kept
    events: int  # media-part rows behind the impact figures
    totals: dict  # name -> {'all', 'faces', 'edges'} of the five rates
    part_part: dict  # contacts, rate [1/s], energy_rate [W], load [N], sliding_power [W]
    part_wall: dict
    motion: dict  # mean_spin [rad/s], turns, mean radius [m], mean polar angle in the drum frame [deg]

    def per_length(self, name: str) -> np.ndarray:
        """(C,) the cells' ``name`` (impact_rate, energy_rate, ...) per unit length [.../m]; NaN at
        a sharp corner, which has no length."""
        value = getattr(self, name)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.cell_length > 0, value / np.where(self.cell_length > 0, self.cell_length, 1.0), np.nan)


RATES = ("impact_rate", "energy_rate", "total_energy_rate", "load", "sliding_power")


def _window(an: Analysis, start: float | None) -> tuple[np.ndarray, float, float]:
    """(frames whose interval lies in the window (F,) bool, t0, t1)."""
    res = an.result
    mask = an.window(start)
    t0, t1 = float(res.times[mask][0]), float(res.times[-1])
    inside = mask.copy()
    inside[np.flatnonzero(mask)[:1]] = False  # the window's first frame's interval lies before it
    return inside, t0, t1


def part_intensity(result: Result | Analysis, start: float | None = None) -> dict[str, PartIntensity]:
    """Finishing intensity of every rigid part of the run, by name (module docstring)."""
    an = analysis(result)
    res = an.result
    rec, rows = res.part_record, res.part_contacts
    if rec is None and rows is None and not an.scene.parts:
        return {}  # no rigid part in the scene: nothing to measure
    if rec is None or rows is None:
        raise DrumsimError("part_intensity: the run kept no part record (a scene with parts and a PartRecorder, "
                           "the default for such scenes)")
    inside, t0, t1 = _window(an, start)
    T = t1 - t0
    keep = (rows.time > t0) & (rows.time <= t1 + 1e-12)
    window_rows = rows.select(keep)
    from ..parts import part_outline

    scene = an.scene
    out = {}
    for p, name in enumerate(rec.names):
        cells = np.flatnonzero(rec.cell_part == p)
        c0 = cells[0] if len(cells) else 0
        local = window_rows.select(window_rows.part == p)
        media = local.select(local.kind == 0)
        idx = media.cell - c0
        n_c = len(cells)
        count = np.bincount(idx, minlength=n_c).astype(float)
        e_n = np.bincount(idx, weights=media.energies, minlength=n_c)
        e_t = np.bincount(idx, weights=media.total_energies, minlength=n_c)
        imp = rec.impulse[inside][:, :, cells].sum(axis=0)  # (3, C)
        slide = rec.sliding_work[inside][:, :, cells].sum(axis=0)
        edge = rec.cell_kind[cells] == 1
        values = {"impact_rate": count / T, "energy_rate": e_n / T, "total_energy_rate": e_t / T,
                  "load": imp[0] / T, "sliding_power": slide[0] / T}
        totals = {k: {"all": float(v.sum()), "faces": float(v[~edge].sum()), "edges": float(v[edge].sum())}
                  for k, v in values.items()}

        def other(kind: int) -> dict:
            rr = local.select(local.kind == kind)
            return {"contacts": len(rr), "rate": len(rr) / T, "energy_rate": float(rr.energies.sum()) / T,
                    "load": float(imp[kind].sum()) / T, "sliding_power": float(slide[kind].sum()) / T}

        # motion: spin, and where the centroid rides in the drum frame
        win = an.window(start)
        spin = rec.spins[win, p]
        pos = rec.positions[win, p]
        ang = res.chamber_angle[win]
        off = res.chamber_offset[win]
        d = pos - off
        c, s = np.cos(ang), np.sin(ang)
        bx, by = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        drum_angle = np.degrees(np.arctan2(d[:, 1], d[:, 0]))  # lab polar angle about the drum centre
        turns = float(np.nansum(np.abs(np.diff(rec.angles[win, p])))) / (2 * math.pi) if win.sum() > 1 else 0.0
        motion = {"mean_spin": float(np.nanmean(spin)) if len(spin) else math.nan,
                  "mean_abs_spin": float(np.nanmean(np.abs(spin))) if len(spin) else math.nan, "turns": turns,
                  "mean_radius": float(np.nanmean(np.hypot(bx, by))) if len(bx) else math.nan,
                  "mean_lab_angle_deg": float(np.nanmean(drum_angle)) if len(drum_angle) else math.nan}
        out[name] = PartIntensity(
            name, bool(rec.free[p]), t0, T, part_outline(scene.parts[p]).perimeter, rec.cell_s0[cells],
            rec.cell_length[cells], edge, count, **values, min_speed=rows.min_speed, events=len(media),
            totals=totals, part_part=other(1), part_wall=other(2), motion=motion)
    return out


@dataclass
class PartImpactClass:
    """Part contacts of one class in the window."""

    name: str  # 'media-part', 'part-part', 'part-wall'
    count: int  # contacts (a part-part contact once)
    rate: float  # 1/s
    energy_rate: float  # W
    energies: np.ndarray  # (count,) [J] normal 1/2 m* v_n^2
    total_energies: np.ndarray  # (count,) [J] 1/2 m* (v_n^2 + v_t^2)
    percentiles: dict  # q -> (normal [J], total [J], events beyond it on its nearer side)


def part_impact_classes(result: Result | Analysis, start: float | None = None,
                        min_speed: float | None = None) -> dict[str, PartImpactClass]:
    """Per class, the part contacts begun in the window at least ``min_speed`` fast (default: all the
    run kept): counts, rates, and the p50 / p90 / p99 of their impact energy with the events behind."""
    an = analysis(result)
    rows = an.result.part_contacts
    if rows is None and not an.scene.parts:
        return {}  # no rigid part in the scene: no part contacts to class
    if rows is None:
        raise DrumsimError("part_impact_classes: the run kept no part contacts")
    if min_speed is not None and min_speed < rows.min_speed:
        raise DrumsimError(f"part_impact_classes: min_speed {min_speed:.4g} m/s is below the {rows.min_speed:.4g} m/s "
                           "above which the run kept part contacts")
    _, t0, t1 = _window(an, start)
    T = t1 - t0
    sel = (rows.time > t0) & (rows.time <= t1 + 1e-12) & (rows.normal_speed >= (min_speed or 0.0))
    sel &= ~((rows.kind == 1) & (rows.part > rows.other))  # a part-part contact once
    rr = rows.select(sel)
    out = {}
    for code, name in PART_CLASSES.items():
        c = rr.select(rr.kind == code)
        e, et = c.energies, c.total_energies
        pct = {q: (float(np.percentile(e, q)) if len(e) else math.nan,
                   float(np.percentile(et, q)) if len(et) else math.nan, len(e) * min(q, 100 - q) / 100)
               for q in PERCENTILES}
        out[name] = PartImpactClass(name, len(c), len(c) / T, float(e.sum()) / T, e, et, pct)
    return out
