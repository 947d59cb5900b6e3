"""Plots of results and sweeps: a run's energies, angle and regime signature; a regime map over
two swept variables with Mellmann's Froude limits; a metric against a variable with seed spread.

Reads results and sweep rows only. Figures are :class:`matplotlib.figure.Figure` objects made
without pyplot (no window, no global state): a notebook shows the one returned, ``path=`` saves it.
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import DrumsimError

#: Colour of each regime on a map, from quiet to violent, then the runs that tell nothing.
REGIME_COLORS = {
    "slipping": "#6a3d9a", "slumping": "#1f78b4", "rolling": "#33a02c", "cascading": "#ffd92f",
    "cataracting": "#ff7f00", "centrifuging": "#e31a1c", "unclassified": "#bdbdbd", "failed": "#ffffff",
}
#: Axis labels of the variables an engineer sweeps (others are labelled by their name).
LABELS = {
    "critical_percent": "% of critical speed", "rpm": "speed [rpm]", "omega": "speed [rad/s]",
    "froude": "Froude number", "critical_fraction": "fraction of sqrt(g / R)",
    "fill": "fill (bed fraction of the volume)", "fill_percent": "fill [%]", "count": "balls",
    "mass": "media mass [kg]", "media_mass": "media mass [kg]", "media_diameter": "media diameter [m]",
    "drum_diameter": "drum diameter [m]", "power_per_kg": "power [W/kg]", "power_per_metre": "power [W/m]",
    "angle_of_repose": "dynamic angle of repose [deg]", "impacts_per_second": "impacts [1/s]",
    "impact_mean_energy": "mean impact energy [J]", "impact_power": "impact power [W]",
}


def label(name: str) -> str:
    """An axis label for a column: its unit where known."""
    return LABELS.get(name.rsplit(".", 1)[-1], name)


def mellmann_limits() -> list[float]:
    """Froude numbers at which a regime's range in Mellmann (2001), Table 1, begins or ends
    (:data:`drumsim.metrics.FROUDE_RANGES`): the lines of a regime map."""
    from .metrics import FROUDE_RANGES

    ends = {v for lo, hi in FROUDE_RANGES.values() for v in (lo, hi) if 0 < v < math.inf}
    return sorted(ends)


def _figure(nrows: int = 1, ncols: int = 1, size=(6.4, 4.8)):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def _save(fig, path: str | Path | None, dpi: int = 120):
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


# ---------------------------------------------------------------------------------------------
# One run


def plot_result(result, path: str | Path | None = None):
    """Energies over time; for a turning drum also the dynamic angle of repose over the steady
    window and the regime's signature (the flow energy, the kinetic energy relative to the
    chamber's rigid motion, whose quiet spells mark slumping), titled with the regime found."""
    from . import metrics

    scene = result.scene if "scene" in result.meta else None
    drum = (scene is not None and scene.chamber.shape != "open" and not scene.motion.is_static
            and result.positions is not None and result.velocities is not None)
    fig, axes = _figure(3 if drum else 1, 1, size=(7.0, 7.5 if drum else 3.2))
    t = result.times
    ax = axes[0, 0]
    for label, series in (("kinetic, translational", result.kinetic_energy_translational),
                          ("kinetic, rotational", result.kinetic_energy_rotational),
                          ("potential (from t0)", result.potential_energy - result.potential_energy[0]),
                          ("elastic", result.elastic_energy), ("chamber work", result.chamber_work),
                          ("dissipated", result.dissipated_energy)):
        if np.isfinite(series).any():
            ax.plot(t, series, label=label)
    ax.set(xlabel="time [s]", ylabel="energy [J]", title="energies")
    ax.legend(fontsize="small", ncol=2)
    if not drum:
        return _save(fig, path)
    from .engineering import turret_frame

    view = turret_frame(result)  # a planetary barrel's load seen where its field stands still
    repose = metrics.angle_of_repose(view)
    ax = axes[1, 0]
    ax.plot(repose.times, np.degrees(repose.angle), ".", ms=3, label="per frame")
    if math.isfinite(repose.mean):
        ax.axhline(math.degrees(repose.mean), color="k", lw=1,
                   label=f"mean {math.degrees(repose.mean):.1f} +- {math.degrees(repose.std):.1f} deg")
    ax.set(xlabel="time [s]", ylabel="angle [deg]", title="dynamic angle of repose (steady window)")
    ax.legend(fontsize="small")
    ke = metrics.kinetic_energy(view)
    regime = metrics.flow_regime(view)
    ax = axes[2, 0]
    ax.plot(ke.times, ke.flow, lw=1, label="flow energy (relative to the chamber)")
    ax.axhline(metrics.QUIET_ENERGY * ke.mean_flow, color="k", ls=":", lw=1,
               label=f"quiet below {metrics.QUIET_ENERGY:g} x its mean")
    ax.set(xlabel="time [s]", ylabel="energy [J]", title=f"regime: {regime.regime} ({regime.reason})")
    ax.title.set_fontsize("small")
    ax.legend(fontsize="small")
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------
# Sweeps


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _axis(values: Sequence[Any]) -> tuple[list[Any], np.ndarray, np.ndarray, list[str] | None]:
    """(distinct values, their plot positions, cell edges (n+1,), tick labels or None)."""
    distinct = sorted(set(values), key=lambda v: (str(type(v)), v))
    if not _numeric(distinct):
        pos = np.arange(len(distinct), dtype=float)
        return distinct, pos, np.arange(len(distinct) + 1) - 0.5, [str(v) for v in distinct]
    pos = np.array(distinct, dtype=float)
    if len(pos) == 1:
        half = 0.5 * abs(pos[0]) or 0.5
        return distinct, pos, np.array([pos[0] - half, pos[0] + half]), None
    mid = 0.5 * (pos[1:] + pos[:-1])
    return distinct, pos, np.concatenate([[2 * pos[0] - mid[0]], mid, [2 * pos[-1] - mid[-1]]]), None


def _done(sweep) -> list[dict[str, Any]]:
    return [r for r in sweep.rows if r.get("status") == "done"]


def _check_columns(sweep, *names: str) -> None:
    cols = sweep.columns
    for n in names:
        if n not in cols:
            raise DrumsimError(f"plot: column {n!r} is not in the sweep (columns: {', '.join(cols)})")


def froude_crossings(speeds: np.ndarray, froude: np.ndarray, levels: Sequence[float]) -> dict[float, float]:
    """level -> the speed at which the Froude number reaches it, interpolated in log-log between
    the runs (exact for Fr ~ speed^2 with rpm, omega, % critical or critical_fraction); only
    levels within the runs' span, and only if Fr rises with the speed."""
    s, f = np.asarray(speeds, float), np.asarray(froude, float)
    ok = np.isfinite(s) & np.isfinite(f) & (s > 0) & (f > 0)
    s, f = s[ok], f[ok]
    order = np.argsort(s)
    s, f = s[order], f[order]
    if len(s) < 2 or not np.all(np.diff(f) > 0):
        return {}
    return {lv: float(np.exp(np.interp(math.log(lv), np.log(f), np.log(s)))) for lv in levels if f[0] <= lv <= f[-1]}


def regime_map(sweep, x: str, y: str, *, ax=None, path: str | Path | None = None, title: str | None = None,
               mellmann: bool = True):
    """Cells over the values of ``x`` and ``y`` coloured by the regime (the most frequent over
    the seeds; "k/n" in a cell where only k of n seeds agree). With ``mellmann`` and a speed on an
    axis whose runs give a Froude number, dashed lines mark the Froude numbers at which a regime's
    range begins or ends in Mellmann (2001), Table 1 (:data:`drumsim.metrics.FROUDE_RANGES`):
    the literature's expectation beside what the runs did. Returns the Figure."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    _check_columns(sweep, x, y)
    rows = sweep.rows
    xs, xpos, xedges, xlabels = _axis([r[x] for r in rows])
    ys, ypos, yedges, ylabels = _axis([r[y] for r in rows])
    names = list(REGIME_COLORS)
    grid = np.full((len(ys), len(xs)), np.nan)
    notes = []
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            cell = [r for r in rows if r[x] == xv and r[y] == yv]
            if not cell:
                continue
            found = [(r.get("regime") or "unclassified") if r.get("status") == "done" else "failed" for r in cell]
            top, k = Counter(found).most_common(1)[0]
            grid[i, j] = names.index(top) if top in names else names.index("unclassified")
            if k < len(found):
                notes.append((xpos[j], ypos[i], f"{k}/{len(found)}"))
    if ax is None:
        fig, axes = _figure(size=(7.5, 5.0))
        ax = axes[0, 0]
    else:
        fig = ax.figure
    cmap = ListedColormap([REGIME_COLORS[n] for n in names])
    ax.pcolormesh(xedges, yedges, np.ma.masked_invalid(grid), cmap=cmap,
                  norm=BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names)), edgecolors="0.4", linewidth=0.5)
    for px, py, text in notes:
        ax.text(px, py, text, ha="center", va="center", fontsize="x-small")
    for i, j in zip(*np.nonzero(grid == names.index("failed"))):
        ax.plot(xpos[j], ypos[i], "kx")
    if xlabels:
        ax.set_xticks(xpos, xlabels)
    if ylabels:
        ax.set_yticks(ypos, ylabels)
    ax.set(xlabel=label(x), ylabel=label(y), xlim=(xedges[0], xedges[-1]), ylim=(yedges[0], yedges[-1]))
    ax.set_title(title or f"regime over {x} x {y}", fontsize="medium", wrap=True)
    present = [n for n in names if (grid == names.index(n)).any()]
    handles = [Patch(facecolor=REGIME_COLORS[n], edgecolor="0.4", label=n) for n in present]
    if mellmann and "froude" in sweep.columns:
        drawn = _draw_froude_limits(ax, rows, x, y, xs, ys, xlabels, ylabels, xedges, yedges)
        if drawn:
            from matplotlib.lines import Line2D

            handles.append(Line2D([], [], color="k", ls="--", lw=1,
                                  label="Mellmann (2001): Froude numbers\nwhere a regime's range begins\n"
                                        "or ends; in italics the\nregimes he expects between"))
    ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize="small")
    return _save(fig, path)


def _draw_froude_limits(ax, rows, x, y, xs, ys, xlabels, ylabels, xedges, yedges) -> bool:
    """Draw Mellmann's limits across the axis (x or y) along which the Froude number rises and,
    along a speed on x, name the regimes his Table 1 expects between them, at the top."""
    from matplotlib.transforms import blended_transform_factory

    from .metrics import froude_expectation

    levels = mellmann_limits()
    drawn = False
    for speed, other, ovals, slabels, olabels, oedges, vertical in (
            (x, y, ys, xlabels, ylabels, yedges, True), (y, x, xs, ylabels, xlabels, xedges, False)):
        if slabels is not None:
            continue
        lines: dict[float, list[tuple[float, float]]] = {}
        span = (math.inf, -math.inf)  # Froude numbers of the top row (vertical) or the last column
        opos = np.arange(len(ovals)) if olabels else np.asarray(ovals, float)
        for ov, op in zip(ovals, opos):
            pts = [(r[speed], r.get("froude")) for r in rows if r[other] == ov and r.get("status") == "done"]
            if not pts:
                continue
            s, f = np.array(pts, dtype=float).T
            crossings = froude_crossings(s, f, levels)
            for lv, at in crossings.items():
                lines.setdefault(lv, []).append((at, op))
            if crossings or np.isfinite(f).any():
                span = (float(np.nanmin(f)), float(np.nanmax(f)))
        for lv, pts in lines.items():
            at, op = np.array(sorted(pts, key=lambda p: p[1])).T
            if len(op) == 1:  # one row of cells: a line across it
                at, op = np.repeat(at, 2), np.array([oedges[0], oedges[-1]])
            else:  # from edge to edge, the ends held at the outer cells' values
                at, op = np.concatenate([[at[0]], at, [at[-1]]]), np.concatenate([[oedges[0]], op, [oedges[-1]]])
            ax.plot(*((at, op) if vertical else (op, at)), "k--", lw=1)
            box = dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8)
            if vertical:
                ax.text(at[0], oedges[0], f" Fr {lv:g}", fontsize="x-small", ha="left", va="bottom", bbox=box)
            else:
                ax.text(oedges[0], at[0], f" Fr {lv:g}", fontsize="x-small", ha="left", va="bottom", bbox=box)
            drawn = True
        if vertical and drawn:  # the regimes expected between the lines, along the top
            top = {lv: max(pts, key=lambda p: p[1])[0] for lv, pts in lines.items()}
            edges = [(0.0, None)] + [(lv, top.get(lv)) for lv in levels] + [(math.inf, None)]
            trans = blended_transform_factory(ax.transData, ax.transAxes)
            for (lo, x0), (hi, x1) in zip(edges[:-1], edges[1:]):
                if hi < span[0] or lo > span[1]:
                    continue
                left = x0 if x0 is not None else xedges[0]
                right = x1 if x1 is not None else xedges[-1]
                probe = math.sqrt(lo * hi) if 0 < lo and hi < math.inf else (hi / 10 if lo == 0 else lo * 10)
                names = froude_expectation(probe)
                if names and right - left > 0.1 * (xedges[-1] - xedges[0]):  # room for the words
                    ax.text(0.5 * (left + right), 0.985, "\n".join(names), transform=trans, ha="center", va="top",
                            fontsize="x-small", style="italic")
    return drawn


def line_plot(sweep, x: str, metric: str, *, by: str | None = None, ax=None, path: str | Path | None = None,
              title: str | None = None):
    """``metric`` against ``x``: the mean over the seeds at each value, error bars one sample
    standard deviation of the seeds (none with one seed); a line per value of ``by`` (default:
    the sweep's other variable, if it has exactly two). Returns the Figure."""
    if by is None and len(sweep.variables) == 2:
        by = next(v for v in sweep.variables if v != x)
    _check_columns(sweep, x, metric, *([by] if by else []))
    rows = _done(sweep)
    if ax is None:
        fig, axes = _figure()
        ax = axes[0, 0]
    else:
        fig = ax.figure
    groups = sorted({r[by] for r in rows}, key=str) if by else [None]
    for g in groups:
        sel = [r for r in rows if by is None or r[by] == g]
        xs = sorted({r[x] for r in sel})
        mean, err = [], []
        for xv in xs:
            v = np.array([float(r[metric]) for r in sel if r[x] == xv and r.get(metric) not in (None, "")])
            v = v[np.isfinite(v)]
            mean.append(v.mean() if len(v) else math.nan)
            err.append(v.std(ddof=1) if len(v) > 1 else 0.0)
        ax.errorbar(xs, mean, yerr=err, marker="o", capsize=3, label=None if by is None else f"{by} = {g}")
    n_seeds = len({r.get("seed") for r in rows})
    ax.set(xlabel=label(x), ylabel=label(metric), title=title or f"{metric} against {x} ({n_seeds} seed{'s' * (n_seeds > 1)}"
                                                  f"{', bars: 1 std' if n_seeds > 1 else ''})")
    if by is not None:
        ax.legend(fontsize="small")
    return _save(fig, path)


# --- rigid parts: finishing intensity along the outline, impact energy per class ---------------------


def _cell_segments(outline, s0, length, per_cell: int = 4):
    """(C, per_cell + 1, 2) [m] polylines of the perimeter cells (a sharp corner: a point)."""
    u = np.linspace(0.0, 1.0, per_cell + 1)
    s = s0[:, None] + u[None, :] * length[:, None]
    return outline.points_at(s.ravel()).reshape(len(s0), per_cell + 1, 2)


def plot_part_outlines(results, start: float | None = None, path=None, title: str = ""):
    """Each part's outline coloured by the media's sliding power and impact energy rate per unit
    length [W/m] (``results``: one run or several seeds of one setup, pooled by their mean), a
    matplotlib Figure; sharp corners (no length) as dots coloured by their value per edge [W]."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    from .metrics.parts import part_intensity
    from .parts import part_outline

    results = list(results) if isinstance(results, (list, tuple)) else [results]
    runs = [part_intensity(r, start) for r in results]
    scene = results[0].scene
    names = list(runs[0])
    rows = (("sliding_power", "sliding power F_n |v_t| [W/m]"), ("energy_rate", "impact energy rate 1/2 m* v_n^2 [W/m]"))
    fig, axes = plt.subplots(len(rows), len(names), figsize=(3.2 * len(names) + 0.8, 6.2), squeeze=False)
    for j, name in enumerate(names):
        outline = part_outline(scene.parts[j])
        x = runs[0][name]
        seg = _cell_segments(outline, x.cell_s0, x.cell_length)
        events = sum(r[name].events for r in runs)
        for i, (key, label) in enumerate(rows):
            ax = axes[i, j]
            per_len = np.mean([r[name].per_length(key) for r in runs], axis=0)
            per_edge = np.mean([getattr(r[name], key) for r in runs], axis=0)
            finite = per_len[np.isfinite(per_len)]
            norm = Normalize(0.0, float(finite.max()) if len(finite) and finite.max() > 0 else 1.0)
            ax.fill(*outline.polyline().T, color="0.92", zorder=0)
            lc = LineCollection(seg[np.isfinite(per_len)], array=per_len[np.isfinite(per_len)], cmap="viridis",
                                norm=norm, linewidths=5)
            ax.add_collection(lc)
            sharp = ~np.isfinite(per_len)
            if sharp.any():
                ax.scatter(seg[sharp, 0, 0], seg[sharp, 0, 1], c=per_edge[sharp], cmap="magma", s=40, zorder=3,
                           edgecolors="k", linewidths=0.5)
            fig.colorbar(lc, ax=ax, shrink=0.7)
            ax.set_aspect("equal")
            ax.autoscale_view()
            ax.margins(0.15)
            ax.set_xticks([])
            ax.set_yticks([])
            t = x.totals[key]
            ax.set_title(f"{name}: {label.split(' [')[0]}\nfaces {t['faces']:.3g}, edges {t['edges']:.3g} W "
                         f"({events} impacts)", fontsize=8)
        axes[0, j].set_ylabel(rows[0][1], fontsize=7)
        axes[1, j].set_ylabel(rows[1][1], fontsize=7)
    fig.suptitle(f"{title or scene.name}: media on the parts, window {runs[0][names[0]].duration:.3g} s x "
                 f"{len(results)} run(s)", fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_part_classes(setups: dict, start: float | None = None, path=None):
    """Histograms of the normal impact energy per part-contact class (media-part, part-part,
    part-wall), one line per setup (``setups``: label -> list of runs, pooled), with the event counts."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .metrics.parts import part_impact_classes
    from .result import PART_CLASSES

    fig, axes = plt.subplots(1, len(PART_CLASSES), figsize=(4.2 * len(PART_CLASSES), 3.4), squeeze=False)
    edges = np.geomspace(1e-10, 1e0, 41)
    for label, runs in setups.items():
        got = [part_impact_classes(r, start) for r in runs]
        for k, name in enumerate(PART_CLASSES.values()):
            e = np.concatenate([g[name].energies for g in got])
            axes[0, k].stairs(np.histogram(e, edges)[0], edges, label=f"{label} ({len(e)} events)")
    for k, name in enumerate(PART_CLASSES.values()):
        ax = axes[0, k]
        ax.set_xscale("log")
        ax.set_xlabel("normal impact energy 1/2 m* v_n^2 [J]")
        ax.set_ylabel("contacts")
        ax.set_title(name)
        ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
