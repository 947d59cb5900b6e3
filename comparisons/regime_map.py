"""The regime map of a round barrel over % of critical speed x fill, drawn from a sweep.

A horizontal round barrel (``drumsim.machines.RoundBarrel``: D = 150 mm, 16 ribs one media radius
high, rubber liner) of 5 mm ceramic media (R/r = 30), each point run for a number of drum turns
after the start on the pymunk backend, classified by ``drumsim.metrics.flow_regime`` (one seed),
with Mellmann's (2001) Froude limits overlaid. Writes ``regime_map.png``, ``regime_map.csv`` (the
sweep's table) and ``regime_map.txt`` (this run's settings, the map as text and its cost); keeps
the runs in ``regime_map.store/`` so that an interrupted map resumes (delete it to start afresh).

    python comparisons/regime_map.py               # the committed map (about 30 min CPU, see the .txt)
    python comparisons/regime_map.py --quick       # a smoke run: 3 x 2 points, D = 60 mm, 1 turn
    python comparisons/regime_map.py --estimate    # the full map's cost, from one short calibration run
    python comparisons/regime_map.py --timing      # a small grid serially, then on 2 workers
    python comparisons/regime_map.py --executor dask   # the same runs on Dask (DASK_SCHEDULER_ADDRESS)
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim
from drumsim import machines

HERE = Path(__file__).resolve().parent
SPEEDS = [5, 10, 20, 30, 45, 60, 75, 90, 105, 120]  # % of critical speed
FILLS = [0.2, 0.3, 0.4, 0.5, 0.6]  # bed fraction of the barrel's volume (0.7 does not fit the placement lattice)
QUICK = dict(speeds=[20, 60, 110], fills=[0.3, 0.5], diameter=0.06, media_diameter=0.006, turns=1.0)
FULL = dict(speeds=SPEEDS, fills=FILLS, diameter=0.15, media_diameter=0.005, turns=3.0)
TIMING = dict(speeds=[30, 60, 90], fills=[0.3, 0.5], diameter=0.1, media_diameter=0.005, turns=2.0)


def barrel(diameter: float, media_diameter: float):
    return machines.RoundBarrel(drum_diameter=diameter, critical_percent=50, fill=0.4, media="ceramic",
                                media_diameter=media_diameter).scene("round_barrel")


def children_cpu() -> float:
    """s of CPU of this process and of every child it has waited for (the pool's workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def estimate(args) -> None:
    """CPU the full map will take: each point's simulated seconds (its turns at its speed) times its
    balls, at the CPU per ball and simulated second of one short run at the grid's middle point
    (pymunk's step, and so its cost per simulated second, changes little with the speed here)."""
    from drumsim import sweeps

    scene = barrel(FULL["diameter"], FULL["media_diameter"])
    probe = sweeps.vary(scene, {"critical_percent": 60, "fill": 0.4})
    cpu = time.process_time()
    res = drumsim.run(probe, backend="pymunk", duration=0.5, progress=False)
    cpu = time.process_time() - cpu
    settle = res.meta["settle_wall_time"]
    per = (cpu - settle) / (res.n_balls * 0.5)  # s CPU per ball per simulated s (settling apart)
    total_sim, total_cpu = 0.0, 0.0
    for p in FULL["speeds"]:
        for f in FULL["fills"]:
            point = sweeps.vary(scene, {"critical_percent": p, "fill": f})
            sim = sweeps._turns_duration(point, args.turns or FULL["turns"], "")
            total_sim += sim
            total_cpu += per * point.n_balls * sim + settle * point.n_balls / res.n_balls
    print(f"calibration: {res.n_balls} balls, 0.5 s simulated in {cpu:.1f} s CPU ({settle:.1f} s of it start-up "
          f"and settling): {per * 1e3:.1f} ms CPU per ball per simulated s; load {os.getloadavg()[0]:.2f}")
    print(f"full map: {len(FULL['speeds']) * len(FULL['fills'])} points, {total_sim:.0f} s simulated, "
          f"about {total_cpu / 60:.0f} min CPU ({total_cpu / 60 / 2:.0f} min on 2 idle cores)")


def timing(args) -> None:
    """A small grid (D = 100 mm, 3 x 2 points, 2 turns) serially and with 2 worker processes,
    interleaved (serial, 2 workers, serial, ...), each into a fresh store; prints wall and CPU
    time per call and the wall-time ratio (median and range over the repeats)."""
    import statistics

    scene = barrel(TIMING["diameter"], TIMING["media_diameter"])
    grid = {"critical_percent": TIMING["speeds"], "fill": TIMING["fills"]}
    lines = [f"# python comparisons/regime_map.py --timing --repeat {args.repeat}: D = {TIMING['diameter'] * 1e3:g} mm, "
             f"% critical {TIMING['speeds']} x fill {TIMING['fills']}, {TIMING['turns']:g} turns, pymunk"]
    walls: dict[str, list[float]] = {"serial": [], "processes": []}
    for rep in range(args.repeat):
        for executor, workers in (("serial", None), ("processes", 2)):
            store = Path(tempfile.mkdtemp(prefix="regime_map_timing_"))
            load = os.getloadavg()[0]
            cpu, wall = children_cpu(), time.perf_counter()
            sw = drumsim.sweep(scene, grid, backend="pymunk", turns=TIMING["turns"], executor=executor,
                               workers=workers, store=store, progress=args.progress)
            wall, cpu = time.perf_counter() - wall, children_cpu() - cpu
            shutil.rmtree(store)
            walls[executor].append(wall)
            lines.append(f"{rep}  {executor:10s} workers {workers or 1}: {len(sw)} runs, wall {wall:6.1f} s, CPU {cpu:6.1f} s "
                         f"(the runs' own {sum(r['cpu_time'] for r in sw.rows):6.1f} s); load {load:.2f} -> "
                         f"{os.getloadavg()[0]:.2f}")
    ratios = [a / b for a, b in zip(walls["serial"], walls["processes"])]
    lines.append(f"wall time serial / 2 workers: median {statistics.median(ratios):.2f}, range "
                 f"{min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} pairs")
    print("\n".join(lines))
    (HERE / "regime_map_timing.txt").write_text("\n".join(lines) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a smoke run (written to a temporary folder)")
    p.add_argument("--timing", action="store_true", help="time a small grid serially and on 2 workers")
    p.add_argument("--estimate", action="store_true", help="estimate the full map's CPU time, then stop")
    p.add_argument("--repeat", type=int, default=2, help="with --timing: pairs of calls (serial, 2 workers)")
    p.add_argument("--executor", default="processes", choices=("processes", "serial", "dask"))
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    p.add_argument("--turns", type=float, default=None, help="drum turns per run (default 3, quick 1)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None)
    args = p.parse_args()
    if args.timing or args.estimate:
        (timing if args.timing else estimate)(args)
        return
    cfg = QUICK if args.quick else FULL
    turns = args.turns or cfg["turns"]
    out = Path(tempfile.mkdtemp(prefix="regime_map_quick_")) if args.quick else HERE
    store = out / "regime_map.store"
    scene = barrel(cfg["diameter"], cfg["media_diameter"])
    grid = {"critical_percent": cfg["speeds"], "fill": cfg["fills"]}
    load = os.getloadavg()
    cpu, wall = children_cpu(), time.perf_counter()
    sw = drumsim.sweep(scene, grid, backend="pymunk", turns=turns, executor=args.executor, workers=args.workers,
                       store=store, progress=args.progress)
    wall, cpu = time.perf_counter() - wall, children_cpu() - cpu
    d, dm = cfg["diameter"], cfg["media_diameter"]
    title = (f"Round barrel D = {d * 1e3:g} mm, {dm * 1e3:g} mm ceramic media, 16 ribs: pymunk, "
             f"{turns:g} turns a point, 1 seed")
    sw.regime_map("critical_percent", "fill", path=out / "regime_map.png", title=title)
    sw.to_csv(out / "regime_map.csv")
    rows = {(r["critical_percent"], r["fill"]): r for r in sw.rows}
    done = [r for r in sw.rows if r["status"] == "done"]
    stored = drumsim.sweeps.Store(store).load()  # when each run finished, to date the whole map
    finished = [stored[r["key"]]["finished"] for r in done]
    started = [stored[r["key"]]["finished"] - r["wall_time"] for r in done]
    width = max(len(r.get("regime") or "failed") for r in sw.rows) + 1
    text = [f"# {title}",
            f"# python comparisons/regime_map.py{' --quick' if args.quick else ''}: {len(sw)} points, "
            f"{sw.ran} run by this call ({args.executor}, workers {args.workers or drumsim.sweeps.default_workers()}, "
            f"wall {wall:.0f} s, CPU {cpu:.0f} s; load at its start {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})",
            f"# the map's runs: {sum(r['cpu_time'] for r in done):.0f} s CPU in the workers, "
            f"{(max(finished) - min(started)) / 60:.0f} min from the first start to the last finish, "
            f"{sum(r['duration'] for r in done):.0f} s simulated, {min(r['n_balls'] for r in done)} to "
            f"{max(r['n_balls'] for r in done)} balls",
            "", "fill \\ % critical " + "".join(f"{p:>{width}}" for p in cfg["speeds"])]
    for f in reversed(cfg["fills"]):
        text.append(f"{f:<18g}" + "".join(f"{(rows[p, f].get('regime') or 'failed')[:width - 1]:>{width}}"
                                          for p in cfg["speeds"]))
    text += ["", "Froude number of each column (measured): " +
             ", ".join(f"{p}%: {rows[p, cfg['fills'][0]].get('froude', float('nan')):.3g}" for p in cfg["speeds"])]
    (out / "regime_map.txt").write_text("\n".join(text) + "\n")
    print("\n".join(text))
    print(f"\nwrote {out / 'regime_map.png'}, {out / 'regime_map.csv'}, {out / 'regime_map.txt'}")


if __name__ == "__main__":
    main()
