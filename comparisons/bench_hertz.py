"""Throughput of the Hertz backend: particle-steps per second on the rolling drum.

    python comparisons/bench_hertz.py                 # N = 500, 2000, 8000
    python comparisons/bench_hertz.py --n 2000 --plot bench_hertz.png

The drum of the bundled ``rolling`` scene is scaled (radius ~ sqrt(N)) at the same fill and ball
size, so every N is a dense bed of the same depth-to-size ratio in the rolling regime. Each case
settles, turns for ``--warm`` s of simulated time (the flow sets in, the kernel is compiled), then
is timed over ``--measure`` s, advanced frame by frame (2 ms) with the impact records drained each
frame, as :func:`drumsim.run` does. One core (numba runs the kernel serially). Also prints how the cost
per particle-step grows with N (1.0 = linear).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim
from drumsim.backends.hertz import HertzBackend
from drumsim.initial import initial_balls


def scaled_scene(n_target: int) -> drumsim.Scene:
    base = drumsim.load_scene("rolling")
    n0 = base.n_balls
    radius = base.chamber.radius * math.sqrt(n_target / n0)
    chamber = dataclasses.replace(base.chamber, radius=radius)
    return dataclasses.replace(base, chamber=chamber, initial=drumsim.InitialState(settle_time=0.15))


def measure(n_target: int, warm: float, seconds: float, frame_dt: float = 0.002) -> dict:
    scene = scaled_scene(n_target)
    balls = initial_balls(scene, seed=0)
    sim = HertzBackend(scene, balls)
    sim.settle(scene.initial.settle_duration)
    sim.advance(warm)
    sim.take_impacts()
    steps0 = sim.steps
    t0 = time.perf_counter()
    # frame by frame, draining the impact records, as drumsim.run does
    n_frames = max(1, round(seconds / frame_dt))
    for k in range(1, n_frames + 1):
        sim.advance(warm + k * seconds / n_frames)
        sim.take_impacts()
    wall = time.perf_counter() - t0
    steps = sim.steps - steps0
    return {"N": balls.n, "R [m]": scene.chamber.radius, "dt [s]": sim.dt, "steps": steps, "wall [s]": wall,
            "Mps/s": balls.n * steps / wall / 1e6, "sim s / wall s": seconds / wall,
            "rebuilds": int(sim.counters[0]), "pairs/ball": sim.counters[1] / balls.n,
            # ball-ball contacts touching now, per ball (each pair counted once): the work per step
            "contacts/ball": float(sim.nb_on[:sim.nb_start[-1]].sum()) / balls.n}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[500, 2000, 8000])
    p.add_argument("--warm", type=float, default=0.02, help="simulated seconds before timing")
    p.add_argument("--measure", type=float, default=0.02, help="simulated seconds timed")
    p.add_argument("--plot", help="write a PNG of throughput against N")
    args = p.parse_args()
    rows = [measure(n, args.warm, args.measure) for n in args.n]
    cols = list(rows[0])
    print(" | ".join(f"{c:>14s}" for c in cols))
    for r in rows:
        print(" | ".join(f"{r[c]:14.4g}" if isinstance(r[c], float) else f"{r[c]:14d}" for c in cols))
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        cost = lambda r: 1.0 / r["Mps/s"]
        slope = math.log((cost(b) * b["N"]) / (cost(a) * a["N"])) / math.log(b["N"] / a["N"])
        print(f"cost per step grows as N^{slope:.2f} from N = {a['N']} to {b['N']} (1.00 = linear)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot([r["N"] for r in rows], [r["Mps/s"] for r in rows], "o-", label="hertz backend")
        ax.axhline(8.0, ls="--", c="gray", label="target 8 M")
        ax.set_xscale("log")
        ax.set_xlabel("balls N")
        ax.set_ylabel("million particle-steps / s")
        ax.set_title("Hertz DEM throughput, rolling drum, 1 core")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
