"""What accuracy costs in time: error against an analytic answer versus wall-clock, per backend
and per knob.

    python comparisons/accuracy_vs_cost.py                       # table
    python comparisons/accuracy_vs_cost.py --plot accuracy_vs_cost.png

Validation cases, each with an independent answer:

* ``restitution``: a ball at 2 m/s on a flat wall, e = 0.5; error = worst |e_measured / e - 1| over
  five phases of the impact against the step grid;
* ``incline``: a sphere rolling down a 20 degree incline; error = |a / (5/7 g sin theta) - 1|;
* ``drum``: the rolling drum for 0.1 s after a 0.1 s settle: no analytic answer, so its column is
  the largest overlap / radius seen (how hard the contacts are pressed, which the step barely
  changes) and the cost in wall seconds per simulated second.

Each knob is varied alone from the backend's defaults; wall time is that of the run (compiled
code warmed first). Ratios between rows are meaningful within one run of this script only (the
machine is shared).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim

#: backend -> knob -> values tried (the default among them)
KNOBS: dict[str, dict[str, list]] = {
    "hertz": {"dt_fraction": [0.005, 0.01, 0.02, 0.05, 0.1, 0.2],
              "rayleigh_fraction": [0.05, 0.1, 0.2, 0.5]},
    "pymunk": {"step_fraction": [0.02, 0.05, 0.1, 0.2, 0.5],
               "iterations": [3, 10, 30, 100]},
}


def _with_material(scene, name, **changes):
    mats = tuple(dataclasses.replace(m, **changes) if m.name == name else m for m in scene.materials)
    return dataclasses.replace(scene, materials=mats)


def restitution_error(backend: str, options: dict) -> tuple[float, float]:
    base = _with_material(drumsim.load_scene("wall_impact"), "glass_elastic", restitution=0.5)
    speed, worst, wall = 2.0, 0.0, 0.0
    for gap in np.linspace(1e-4, 2e-4, 5):
        ball = drumsim.Ball("glass", position=(-0.01 - gap, 0.0), velocity=(speed, 0.0))
        scene = dataclasses.replace(base, initial=drumsim.InitialState(balls=(ball,)),
                                    duration=gap / speed + 5e-4, frame_dt=gap / speed + 5e-4)
        t = time.perf_counter()
        r = drumsim.run(scene, backend=backend, options=options, progress=False)
        wall += time.perf_counter() - t
        worst = max(worst, abs(-r.velocities[-1, 0, 0] / speed / 0.5 - 1))
    return worst, wall


def incline_error(backend: str, options: dict) -> tuple[float, float]:
    scene = drumsim.load_scene("incline")
    t = time.perf_counter()
    r = drumsim.run(scene, backend=backend, options=options, progress=False)
    wall = time.perf_counter() - t
    th = math.radians(20.0)
    s = r.positions[:, 0, :] @ np.array([math.cos(th), -math.sin(th)])
    keep = r.times >= 0.02
    a = 2 * np.polyfit(r.times[keep], s[keep], 2)[0]
    return abs(a / (5 / 7 * 9.80665 * math.sin(th)) - 1), wall


def drum_cost(backend: str, options: dict) -> tuple[float, float]:
    scene = dataclasses.replace(drumsim.load_scene("rolling"), initial=drumsim.InitialState(settle_time=0.1))
    t = time.perf_counter()
    r = drumsim.run(scene, backend=backend, options=options, duration=0.1, frame_dt=0.05, progress=False)
    wall = time.perf_counter() - t
    return float(r.meta.get("max_overlap_ratio", float("nan"))), wall / 0.2  # settle + run = 0.2 s


CASES = {"restitution": restitution_error, "incline": incline_error, "drum": drum_cost}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backends", nargs="+", default=list(KNOBS))
    p.add_argument("--plot", help="write a PNG: error against wall time, one curve per backend and knob")
    args = p.parse_args()
    for backend in args.backends:  # compile and warm
        restitution_error(backend, {})
    rows = []
    for backend in args.backends:
        for knob, values in KNOBS[backend].items():
            for value in values:
                row = {"backend": backend, "knob": knob, "value": value}
                for case, fn in CASES.items():
                    try:
                        err, wall = fn(backend, {knob: value})
                    except drumsim.DrumsimError as exc:
                        err, wall = float("nan"), float("nan")
                        row["note"] = str(exc)[:60]
                    row[f"{case} error"], row[f"{case} wall [s]"] = err, wall
                rows.append(row)
    cols = ["backend", "knob", "value"] + [f"{c} {k}" for c in CASES for k in ("error", "wall [s]")]
    print(" | ".join(f"{c:>18s}" for c in cols))
    for r in rows:
        print(" | ".join(f"{r[c]:>18.4g}" if isinstance(r[c], float) else f"{str(r[c]):>18s}" for c in cols))
    print("drum 'error' = largest overlap / radius (no analytic answer); drum wall = wall seconds per simulated second")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(CASES), figsize=(4 * len(CASES), 3.6))
        for ax, case in zip(axes, CASES):
            for (backend, knob) in {(r["backend"], r["knob"]) for r in rows}:
                sel = [r for r in rows if r["backend"] == backend and r["knob"] == knob]
                ax.loglog([r[f"{case} wall [s]"] for r in sel], [max(r[f"{case} error"], 1e-8) for r in sel],
                          "o-", label=f"{backend}: {knob}")
                for r in sel:
                    ax.annotate(f"{r['value']}", (r[f"{case} wall [s]"], max(r[f"{case} error"], 1e-8)), fontsize=7)
            ax.set_xlabel("wall time [s]" if case != "drum" else "wall s per simulated s")
            ax.set_ylabel("relative error" if case != "drum" else "largest overlap / radius")
            ax.set_title(case)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
