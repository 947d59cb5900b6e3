"""The accuracy study's report: Markdown tables and the error-against-cost figure (one panel per
quantity, log-log, both backends on the same axes, the Pareto front marked)."""
from __future__ import annotations

import math
from pathlib import Path

#: marker per family of settings, colour per backend
MARKERS = {"step": "o", "usual rule": "D", "softened": "^", "step x iterations": "s", "wall segments": "v",
           "reference": "*"}
COLOURS = {"hertz": "C0", "pymunk": "C1"}


def _fmt(x: float) -> str:
    from .comparison.report import _fmt as fmt

    return fmt(x)


def _err(e) -> str:
    if e.name == "regime":
        return f"{e.difference:.0%} of seeds differ"
    if e.relative:
        return f"{e.error:.1%} ± {e.error_se:.1%}"
    return f"{_fmt(e.error)} ± {_fmt(e.error_se)}"


def _runs_cpu(study) -> float:
    """CPU seconds of every run of the study (the reference's and each row's)."""
    return math.fsum(c for r in [study.reference, *study.rows] for c in r.cpu)


def markdown(study) -> str:
    from .accuracy import _reading_tolerance

    ref = study.reference
    m = study.machine
    out = [f"# Accuracy against cost: scene `{study.scene}`", ""]
    if study.command:
        out += ["Made by:", "", "```", study.command, "```", ""]
    out += [f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, {m.get('platform', '')}, Python "
            f"{m.get('python', '')}, drumsim {m.get('drumsim', '')}; load average at the end "
            f"{', '.join(f'{x:.2g}' for x in m.get('load_average', []))} (the machine is shared: costs are CPU "
            f"seconds, not wall). Its runs took {_runs_cpu(study) / 60:.1f} CPU-min (each run's own CPU time, also when "
            f"read back from saved runs); the invocation that wrote this report {study.cpu_total / 60:.1f} CPU-min (the runs "
            "it made, and reading all of them).", "",
            f"Every setting ran on seeds {', '.join(map(str, study.seeds))} (the reference's: the same ball sizes and "
            f"start), {study.duration:g} s each after settling, the steady window from {study.start:.3g} s. The "
            "error of a quantity is the setting's mean over seeds less the reference's, with its standard error "
            "(batch means over the window, a block bootstrap for percentiles, seeds combined: "
            "`drumsim/comparison/statistics.py`), shown beside the reference's own standard error: the floor "
            "below which an error means nothing. Angles are in degrees; every other error is relative to the "
            "reference's value. A setting *meets* a tolerance when the 90 % interval of its difference lies "
            "inside it and the run could detect a difference that large; a percentile needs 30 events beyond "
            "it. Cost: CPU seconds per simulated second (settling included), and per ball.", "",
            f"Reference: **{ref.label}**, {ref.setting.describe()}: {ref.effective}; {ref.cost:.3g} CPU-s per "
            f"simulated second. It is converged where the rows at 2x and 4x its step stay within the noise.", "",
            "## Reading", "", study.reading(), "",
            "## Settings", "",
            "| setting | what | step | CPU-s per simulated s | per ball [ms] | cheaper than the reference | "
            "regime per seed | overlap at the fastest impacts |", "|---|---|---|---|---|---|---|---|"]
    for r in [ref, *study.rows]:
        over = ", ".join(f"{k} {v:.1%}" for k, v in r.overlap.items())
        if r.failed:
            out.append(f"| {r.label} | {r.setting.describe()} | {r.effective} | not run | | | {r.failed} | {over} |")
            continue
        out.append(f"| {r.label} | {r.setting.describe()} | {r.effective} | {r.cost:.3g} | "
                   f"{1e3 * r.cost_per_ball:.3g} | {ref.cost / r.cost:.3g}x | {', '.join(r.regimes)} | {over} |")
    if study.merged:
        out += ["", "Merged (the same effective setting as another row): "
                + "; ".join(f"{a} = {b}" for a, b in study.merged.items()) + "."]
    out += ["", "## Errors, quantity by quantity", "",
            "Pareto: on the front of cost against the error's 95 % upper bound (more cost always buys less "
            "error along it).", ""]
    for name in study.quantities:
        e0 = ref.errors[name]
        tol = _reading_tolerance(name)
        front = {r.label for r in study.pareto(name)}
        unit = "relative" if e0.relative else (e0.unit or "-")
        head = (f"### `{name}`: reference {_fmt(e0.reference)} {e0.unit} ± {_fmt(e0.reference_se)} "
                f"(own SE {_fmt(e0.floor * 100) + ' %' if e0.relative else _fmt(e0.floor) + ' ' + e0.unit})")
        at = f"{tol:.0%}" if e0.relative else f"{tol:g} {e0.unit}".strip()
        out += [head, "", f"| setting | CPU-s per s | error ({unit}) | 95 % bound | verdict at {at} | Pareto |",
                "|---|---|---|---|---|---|"]
        for r in sorted((r for r in study.rows if not r.failed and name in r.errors), key=lambda r: r.cost):
            e = r.errors[name]
            v = e.meets(tol)
            tail = f" ({e.tail:.0f} events beyond)" if math.isfinite(e.tail) and e.tail < 30 else ""
            out.append(f"| {r.label} | {r.cost:.3g} | {_err(e)} | {_fmt(e.bound)} | {v.verdict}{tail} | "
                       f"{'front' if r.label in front else ''} |")
        out.append("")
    out += ["## Figure", "", "![accuracy against cost](accuracy_cost.png)", ""]
    return "\n".join(out)


def plot(study, path: Path) -> Path:
    """One panel per quantity: error against CPU seconds per simulated second, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from .accuracy import _reading_tolerance

    names = study.quantities
    ncol = 4
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.8 * nrow), squeeze=False)
    rows = [r for r in study.rows if not r.failed]
    for ax, name in zip(axes.ravel(), names):
        e0 = study.reference.errors[name]
        errs = [(r, r.errors[name]) for r in rows if name in r.errors and math.isfinite(r.errors[name].bound)]
        if name == "regime":  # a share of seeds, on a linear axis
            for r, e in errs:
                ax.plot([r.cost], [e.error], MARKERS.get(r.setting.family, "o"), color=COLOURS.get(r.setting.backend, "C2"),
                        ms=4)
            ax.set_ylim(-0.05, 1.05)
        else:
            floor = e0.floor
            positive = [e.error for _, e in errs if e.error > 0] + ([floor] if floor > 0 else [])
            tiny = 0.3 * min(positive or [1e-3])
            for r, e in errs:
                colour, marker = COLOURS.get(r.setting.backend, "C2"), MARKERS.get(r.setting.family, "o")
                ax.plot([r.cost, r.cost], [max(e.error, tiny), e.bound], "-", color=colour, lw=0.8)
                ax.plot([r.cost], [max(e.error, tiny)], "_", color=colour, ms=5)
                ax.plot([r.cost], [e.bound], marker, color=colour, ms=4)
            front = study.pareto(name)
            if front:
                x = [r.cost for r in front]
                y = [r.errors[name].bound for r in front]
                ax.step(x + [max(r.cost for r, _ in errs)], y + [y[-1]], where="post", color="k", lw=0.8, zorder=0)
                ax.plot(x, y, "o", mfc="none", mec="k", ms=8, lw=0)
            if math.isfinite(floor) and floor > 0:
                ax.axhline(floor, color="C3", lw=0.8, ls="--")
            ax.axhline(_reading_tolerance(name), color="C2", lw=0.8, ls="-.")
            ax.set_yscale("log")
        ax.axvline(study.reference.cost, color="0.6", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        unit = "relative" if e0.relative else (e0.unit or "share of seeds")
        ax.set_title(f"{name} [{unit}]", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker=MARKERS.get(f, "o"), ls="", color=COLOURS[b], label=f"{b}: {f}")
               for b, f in sorted({(r.setting.backend, r.setting.family) for r in rows})]
    handles += [Line2D([], [], color="0.3", marker="o", ls="", label="marker: 95 % upper bound of the error"),
                Line2D([], [], color="0.3", marker="_", ls="", label="tick: the error |difference|"),
                Line2D([], [], color="k", marker="o", mfc="none", label="Pareto front (of the bound)"),
                Line2D([], [], color="C3", ls="--", label="reference's own SE"),
                Line2D([], [], color="C2", ls="-.", label="reading tolerance"),
                Line2D([], [], color="0.6", ls=":", label="reference's cost")]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=6, frameon=False)
    fig.suptitle(f"{study.scene}: error against cost (CPU s per simulated s), {len(study.seeds)} seeds x "
                 f"{study.duration:g} s", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path

