"""How the hertz backend's cost grows with the number of balls, and what a second thread gives.

    python comparisons/bench_scaling.py                                # N = 2000, 8000; 1 and 2 threads
    python comparisons/bench_scaling.py --n 2000 20000 100000 --threads 1 --out bench_scaling_large.txt
    python comparisons/bench_scaling.py --n 2000 8000 --threads 1 2 --rounds 5 --plot bench_scaling.png
    python comparisons/bench_scaling.py --n 2000 100000 --threads 2 --rebuild   # a rebuild's passes, 1 and 2 threads

The drum is the LAMMPS anchor deck's (``comparisons/lammps``, as ``bench_vs_lammps.py``: R = r
sqrt(N / (0.35 x 0.82)), balls of radius 1.9-2.1 mm, E 1e7 Pa, e 0.8, mu 0.5, Froude 0.05, time
step 1.96e-5 s), so that every N is the same bed, only wider and deeper. Its soft balls take a
31x larger step than the bundled ``rolling`` scene's, which is what makes a *settled* bed of
100 000 balls affordable (``bench_hertz.py`` at that N can only time a bed still falling).

Each bed: the deck's initial lattice (``make_data.py``), settled by hertz itself with the drum at
rest for ``--settle`` s (made once, kept in ``--work``), then given a seeded random numbering, as
drumsim's own placement does, so that any spatial sorting is the backend's own. Each timed run, in a
fresh process, starts from that bed in a drum turning from angle 0 and runs ``--steps`` steps (as
many whatever N, so that the neighbour-list upkeep is amortised alike), a frame and the impact
records drained every 0.01 s as ``drumsim.run`` does; timed are its CPU seconds (all threads,
``time.process_time``) and wall seconds over the stepping loop only.

Rounds are interleaved (every N and thread count once, then again): the ratios are taken within a
round, then their median and range printed.

* cost per particle-step against the smallest N (same thread count, per CPU s): 1.0 = linear;
* the speed-up of each thread count over one thread (per wall second: what a user waits; on an
  idle machine only), and its efficiency per CPU second.

Contacts per ball of each final bed are printed to show the beds are alike.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import bench_vs_lammps as deck

def settled_bed(work: Path, n: int, settle: float) -> tuple[Path, float]:
    """The deck's bed of n balls settled by hertz for ``settle`` s at rest (made once; on two threads
    where there are two cores: the bed is the same whatever the count)."""
    from drumsim.backends.hertz import HertzBackend

    folder = work / f"N{n}"
    folder.mkdir(parents=True, exist_ok=True)
    bed_file = folder / f"settled_{settle:g}.npz"
    if not bed_file.exists():
        out = subprocess.run([sys.executable, str(deck.DECK / "make_data.py"), str(n), "-o", "initial.data"],
                             cwd=folder, check=True, capture_output=True, text=True).stdout
        radius = float(out.strip().splitlines()[-1].split("=")[1])
        bed = deck.read_data(folder / "initial.data")
        print(f"  settling N = {n} in hertz for {settle} s ...", file=sys.stderr, flush=True)
        sim = HertzBackend(deck.deck_scene(radius, n), deck.deck_balls(bed, np.arange(n)), dt=deck.deck_dt(),
                           options={"threads": min(2, os.cpu_count() or 1), "sort_every": 20})
        sim.settle(settle)
        f = sim.frame()
        np.savez(bed_file, x=f.positions, v=f.velocities, w=f.spins, radius=bed["radius"], density=bed["density"],
                 R=radius)
    got = np.load(bed_file)
    return bed_file, float(got["R"])


def child(args) -> None:
    """One timed run; prints one JSON line."""
    from drumsim.backends.hertz import HertzBackend

    got = np.load(args.bed)
    bed = {"x": got["x"], "v": got["v"], "w": got["w"], "radius": got["radius"], "density": got["density"]}
    n = len(bed["radius"])
    balls = deck.deck_balls(bed, np.random.default_rng(args.seed).permutation(n))
    sim = HertzBackend(deck.deck_scene(float(got["R"]), n), balls, dt=deck.deck_dt(), options={"threads": args.threads})
    sim.advance(sim.dt)  # the kernel compiled (or loaded) and the first list built, outside the timing
    sim.take_impacts()
    steps0, rebuilds0, sorts0 = sim.steps, int(sim.counters[0]), int(sim.counters[2])
    frame_dt = 0.01
    t_end = sim.time + args.steps * sim.dt
    t0, c0 = time.perf_counter(), time.process_time()
    t = sim.time
    while t < t_end - 0.5 * sim.dt:
        t = min(t_end, t + frame_dt)
        sim.advance(t)
        sim.frame()
        sim.take_impacts()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    f = sim.frame()
    print(json.dumps({"cpu": cpu, "wall": wall, "steps": sim.steps - steps0, "threads": sim.threads,
                      "rebuilds": int(sim.counters[0]) - rebuilds0, "renumberings": int(sim.counters[2]) - sorts0,
                      "contacts": deck.contacts_per_ball(f.positions, balls.radii)}))


def run_child(bed: Path, threads: int, steps: int, seed: int) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--bed", str(bed), "--threads", str(threads),
           "--steps", str(steps), "--seed", str(seed)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the run failed: {' '.join(cmd)}\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _med(values) -> tuple[float, float, float]:
    values = list(values)
    return statistics.median(values), min(values), max(values)


def rebuild_breakdown(beds: dict, threads: int, reps: int = 7) -> str:
    """Each pass of a neighbour-list rebuild (hertz_kernels.rebuild) timed serially and on
    ``threads`` threads, in this process, on each bed after 200 steps of the drum turning: wall ms,
    median (range) over ``reps`` calls taken in turn (serial, threaded, serial, ...)."""
    from drumsim.backends import hertz_kernels as k
    from drumsim.backends import neighbour_kernels as nk
    from drumsim.backends.hertz import HertzBackend

    out = [f"# python comparisons/bench_scaling.py {' '.join(sys.argv[1:])}",
           f"# {time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores ({deck._cpu_model()}), load average "
           f"before {deck.load()}; drumsim {deck._commit()}",
           f"# rebuild passes, serial against {threads} threads, wall ms per call: median (range) of {reps}",
           f"{'N':>7} {'pass':<22} {'serial':>20} {f'{threads} threads':>20} {'ratio':>7}"]
    for n, bed_file in sorted(beds.items()):
        got = np.load(bed_file)
        bed = {key: got[key] for key in ("x", "v", "w", "radius", "density")}
        balls = deck.deck_balls(bed, np.random.default_rng(0).permutation(n))
        sim = HertzBackend(deck.deck_scene(float(got["R"]), n), balls, dt=deck.deck_dt(), options={"threads": threads})
        sim.advance(sim.dt)
        rebuilds0, t0 = int(sim.counters[0]), time.perf_counter()
        sim.advance(sim.time + 200 * sim.dt)
        step_ms = 1e3 * (time.perf_counter() - t0) / 200
        every = 200 / max(1, int(sim.counters[0]) - rebuilds0)
        b, s, nbr, pairs, walls = sim._balls(), sim._scratch, sim._neighbours(), sim._pairs(), sim._walls()
        normal, fric = sim._normal(), sim._friction()
        x, r = s.xt, b.r
        cid, cstart, members, ncx = nk.bin_balls(x, nk._cut_off(r, nbr.skin), 4 * n + 64)
        counters = sim.counters.copy()
        counters[0] = 1  # not a renumbering rebuild
        st, nbj = pairs.start.copy(), pairs.j.copy()
        passes = {
            "whole rebuild": (lambda: k.rebuild(b, s, nbr, pairs, walls, counters, normal, fric, None, 1),
                              lambda: k.rebuild(b, s, nbr, pairs, walls, counters, normal, fric, True, threads)),
            "copy of the old list": (lambda: nk.copy_pairs(pairs, nbr.spare),
                                     lambda: nk.copy_pairs_split(pairs, nbr.spare, threads)),
            "pair search": (lambda: nk.build_pairs_binned(x, r, nbr.skin, cid, cstart, members, ncx, st, nbj),
                            lambda: nk.build_pairs_split(x, r, nbr.skin, cid, cstart, members, ncx, st, nbj,
                                                         pairs.start, threads)),
            "history carried over": (lambda: nk.carry_history(nbr.spare, pairs),
                                     lambda: nk.carry_history_split(nbr.spare, pairs, threads)),
            "pair constants": (lambda: k.pair_constants(b, normal, fric, pairs),
                               lambda: k.pair_constants_split(b, normal, fric, pairs, threads)),
            "wall candidates": (lambda: nk.build_walls(nbr.xb, r, nbr.skin, walls),
                                lambda: nk.build_walls_split(nbr.xb, r, nbr.skin, walls, threads)),
        }
        for name, (one, many) in passes.items():
            one(), many()  # compiled, warm
            ts = {0: [], 1: []}
            for _ in range(reps):
                for key, f in ((0, one), (1, many)):
                    c = time.perf_counter()
                    f()
                    ts[key].append(1e3 * (time.perf_counter() - c))
            a, m = _med(ts[0]), _med(ts[1])
            ratio = _med([x / y for x, y in zip(ts[0], ts[1])])
            out.append(f"{n:>7} {name:<22} {a[0]:>8.3f} ({a[1]:.3f}-{a[2]:.3f}) {m[0]:>8.3f} ({m[1]:.3f}-{m[2]:.3f}) "
                       f"{ratio[0]:>7.2f}")
        out.append(f"{n:>7} a step: {step_ms:.3f} ms wall on {threads} threads, a rebuild every {every:.1f} steps")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[2000, 8000], help="balls (the smallest is the reference)")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="the backend's option threads")
    p.add_argument("--rounds", type=int, default=3, help="interleaved repetitions")
    p.add_argument("--steps", type=int, default=2000, help="steps timed per run")
    p.add_argument("--settle", type=float, default=1.0, help="hertz's settling of each bed [s] (made once)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random numbering (round k: seed + k)")
    p.add_argument("--work", default=None, help="folder for the beds (default: a temporary one)")
    p.add_argument("--out", default=None, help="write the table here (.txt)")
    p.add_argument("--plot", default=None, help="write a plot here (.png)")
    p.add_argument("--rebuild", action="store_true",
                   help="instead: time each pass of a rebuild serially and on max(--threads) threads, in process")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--bed", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        args.threads = args.threads[0]
        child(args)
        return 0
    if min(args.n) < 1 or min(args.threads) < 1 or args.steps < 1 or args.rounds < 1:
        p.error("--n, --threads, --steps and --rounds must be >= 1")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="bench_scaling_"))
    work.mkdir(parents=True, exist_ok=True)
    load_before = deck.load()
    beds = {n: settled_bed(work, n, args.settle)[0] for n in sorted(set(args.n))}
    if args.rebuild:
        text = rebuild_breakdown(beds, max(args.threads))
        print(text)
        if args.out:
            Path(args.out).write_text(text + "\n")
        return 0
    cases = [(n, th) for n in sorted(beds) for th in sorted(set(args.threads))]
    got: dict[tuple[int, int], list[dict]] = {c: [] for c in cases}
    for k in range(args.rounds):
        for n, th in cases:
            r = run_child(beds[n], th, args.steps, args.seed + k)
            got[(n, th)].append(r)
            print(f"  round {k + 1}: N = {n}, {th} thread(s): {n * r['steps'] / r['cpu'] / 1e6:.3g} M particle-steps "
                  f"per CPU s, {n * r['steps'] / r['wall'] / 1e6:.3g} per wall s (load {deck.load()})",
                  file=sys.stderr, flush=True)
    text = table(got, args, load_before, deck.load())
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    if args.plot:
        plot(got, args.plot)
    return 0


def rate(n: int, r: dict, key: str) -> float:
    """M particle-steps per second of ``key`` ('cpu' or 'wall')."""
    return n * r["steps"] / r[key] / 1e6


def table(got, args, load_before: str, load_after: str) -> str:
    n_ref = min(n for n, _ in got)
    one = min(th for _, th in got)
    head = (f"# python comparisons/bench_scaling.py {' '.join(sys.argv[1:])}\n"
            f"# {time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores ({deck._cpu_model()}), load average "
            f"before {load_before}, after {load_after}; drumsim {deck._commit()}\n"
            f"# the LAMMPS anchor drum, beds settled {args.settle} s by hertz, random ball order, {args.steps} steps "
            f"of {deck.deck_dt():.4g} s per run, {args.rounds} rounds interleaved; medians (range) over rounds\n"
            f"# cost/ps: CPU s per particle-step relative to N = {n_ref} at the same thread count (1.0 = linear); "
            f"speed-up: wall time of {one} thread over this run's, efficiency: the same per CPU s\n")
    cols = (f"{'N':>7} {'threads':>7} {'Mps/CPU s':>10} {'Mps/wall s':>10} {'cost/ps vs N_ref':>20} "
            f"{'speed-up (wall)':>20} {'efficiency (CPU)':>20} {'rebuilds':>8} {'renumb.':>7} {'contacts/ball':>13}")
    lines = [head + cols]
    for (n, th), runs in sorted(got.items()):
        ref = got.get((n_ref, th))
        cost = _med(rate(n_ref, a, "cpu") / rate(n, b, "cpu") for a, b in zip(ref, runs)) if ref else None
        base = got.get((n, one))
        speed = _med(rate(n, b, "wall") / rate(n, a, "wall") for a, b in zip(base, runs))
        eff = _med(rate(n, b, "cpu") / rate(n, a, "cpu") for a, b in zip(base, runs))

        def fmt(m):
            return f"{m[0]:.3f} ({m[1]:.2f}-{m[2]:.2f})" if m else "-"

        lines.append(f"{n:>7} {th:>7} {statistics.median(rate(n, r, 'cpu') for r in runs):>10.3g} "
                     f"{statistics.median(rate(n, r, 'wall') for r in runs):>10.3g} {fmt(cost):>20} "
                     f"{fmt(speed):>20} {fmt(eff):>20} {runs[0]['rebuilds']:>8} {runs[0]['renumberings']:>7} "
                     f"{statistics.median(r['contacts'] for r in runs):>13.3f}")
    return "\n".join(lines)


def plot(got, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for th in sorted({t for _, t in got}):
        ns = sorted(n for n, t in got if t == th)
        for ax, key in zip(axes, ("cpu", "wall")):
            ax.semilogx(ns, [statistics.median(rate(n, r, key) for r in got[(n, th)]) for n in ns], "o-",
                        label=f"{th} thread(s)")
    axes[0].set(xlabel="balls N", ylabel="M particle-steps per CPU s", title="per CPU second (flat = linear)")
    axes[1].set(xlabel="balls N", ylabel="M particle-steps per wall s", title="per wall second")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_ylim(bottom=0)
    fig.suptitle("hertz on the LAMMPS anchor drum, settled beds, random ball order")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
