"""Throughput of the backends side by side, in one run: hertz, pymunk through drumsim, and raw pymunk.

The `rolling` drum (Fr = 0.005, 35 % fill of 6 mm media), scaled so that it holds N balls
(R = 0.1 m sqrt(N / 318)). Each backend settles its own bed for ``--settle`` simulated seconds
(not timed), then advances a timed span.

"raw pymunk" is a script-level loop over a copy of the adapter's settled space (shapes, masses,
dt, iterations, slop, bias, spatial hash, solver): it steps the space and nothing else. Raw
pymunk has no rolling resistance, so the adapter it is measured against runs the scene without
it: the same physics, and the gap is what the adapter costs (chamber motion, the bulk reads, the
momentum balance, impact records). The row with rolling resistance is the bundled scene; its
extra cost over the row without is the price of that effect (a torque written to every ball
every step, and every arbiter's impulse read), which raw pymunk would pay too to have it.

"raw pymunk + bulk I/O" steps another copy of that space and does, around each step, only the
bulk transfers the adapter needs for rolling resistance, the way the adapter makes them (a torque
written to every body and the bodies' position, velocity and spin read through
``drumsim.backends.pymunk_bodies``, and every arbiter's bodies, first-contact flag, normal and
impulse read through ``drumsim.backends.pymunk_arbiters``, each in place where verified) and nothing with them: the floor of the
adapter's transfers before it computes anything.

Timing: this process's CPU seconds (``time.process_time``). The machine is shared and its speed
drifts by tens of per cent within a minute, so the three pymunk runs take turns in ``--chunks``
short chunks and each is timed over the sum of its chunks: the ratios between them are measured
under the same conditions.

    python comparisons/bench_backends.py            # N = 500, 2000, 8000
    python comparisons/bench_backends.py --quick    # N = 200, 500
    python comparisons/bench_backends.py --plot comparisons/bench_backends.png
    python comparisons/bench_backends.py --breakdown 400   # where the adapter's step goes
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
from drumsim.backends import get_backend
from drumsim.initial import initial_balls
from drumsim.motion import Motion, Rotation
from drumsim.scene import load_scene


def drum_with(n: int):
    """The rolling scene scaled to hold n balls at its fill."""
    base = load_scene("rolling")
    radius = base.chamber.radius * math.sqrt(n / base.n_balls)
    g = math.hypot(*base.gravity)
    return replace(base, chamber=replace(base.chamber, radius=radius),
                   motion=Motion(rotation=Rotation.from_froude(0.005, radius, g)),
                   species=(replace(base.species[0], fill=None, count=n),))


def timed(backend, span: float) -> tuple[float, int]:
    """CPU seconds and steps to advance ``span`` simulated seconds."""
    steps0, t0 = backend.steps, time.process_time()
    backend.advance(backend.time + span)
    return time.process_time() - t0, backend.steps - steps0


def raw_copy(adapter):
    """The adapter's bed now, in a fresh space with the same settings (PymunkBackend.raw_space),
    the chamber turning at the scene's rate, and its step."""
    space = adapter.raw_space()
    chamber = next(b for b in space.bodies if b.body_type == b.KINEMATIC)
    chamber.angular_velocity = float(adapter.scene.motion.angular_velocity(adapter.time))
    return space, adapter.meta()["pymunk_dt"]


def bulk_io_step(space, h: float):
    """A step of ``space`` with the adapter's bulk transfers around it (its body transfers and
    arbiter reads, in place where verified), as a function of no arguments."""
    import pymunk.batch as batch

    from drumsim.backends.pymunk_arbiters import arbiter_reads
    from drumsim.backends.pymunk_bodies import body_transfers

    A = batch.ArbiterFields
    bodies = list(space.bodies)
    transfers = body_transfers(space, bodies)
    torque = np.zeros(len(bodies))  # zeros: the write costs the same whatever the values
    write_torque = transfers.writer("torque", torque)
    read_state = transfers.reader(("position", "velocity", "angular_velocity"))
    read_arbiters = arbiter_reads(space, bodies, A.BODY_A_ID | A.BODY_B_ID | A.IS_FIRST_CONTACT | A.NORMAL
                                  | A.TOTAL_IMPULSE).read

    def step():
        write_torque()
        space.step(h)
        read_state()
        read_arbiters()

    return step


def settled(cls, scene, balls, settle: float, options=None):
    sim = cls(scene, balls, options=options)
    sim.settle(settle)
    sim.advance(sim.dt)  # compile / warm up outside the timing
    return sim


def bench(sizes, settle: float, spans: dict[str, float], chunks: int) -> list[dict]:
    rows = []
    for n in sizes:
        scene = replace(drum_with(n), initial=replace(load_scene("rolling").initial, settle_time=settle))
        balls = initial_balls(scene, 0)
        hertz = settled(get_backend("hertz"), scene, balls, settle, {"threads": 1})  # one core, as pymunk
        wall, steps = timed(hertz, spans["hertz"])
        rows.append(dict(backend="hertz", n=n, dt=hertz.dt, steps=steps, wall=wall))
        del hertz
        cls = get_backend("pymunk")
        rolling = settled(cls, scene, balls, settle)
        bare = settled(cls, replace(scene, effects=tuple(e for e in scene.effects if e != "rolling")), balls, settle)
        space, h = raw_copy(bare)
        io_step = bulk_io_step(raw_copy(bare)[0], h)
        sub = bare.meta()["substeps"]
        acc = {"rolling": [0.0, 0], "bare": [0.0, 0], "raw": [0.0, 0], "io": [0.0, 0]}
        for _ in range(chunks):  # take turns, so that all three see the same machine
            for name, sim in (("bare", bare), ("rolling", rolling)):
                wall, steps = timed(sim, spans["pymunk"] / chunks)
                acc[name][0] += wall
                acc[name][1] += steps
            steps = acc["bare"][1] - acc["raw"][1]  # as many as the adapter without rolling took
            t0 = time.process_time()
            for _ in range(steps * sub):
                space.step(h)
            acc["raw"][0] += time.process_time() - t0
            acc["raw"][1] += steps
            t0 = time.process_time()
            for _ in range(steps * sub):
                io_step()
            acc["io"][0] += time.process_time() - t0
            acc["io"][1] += steps
        rows.append(dict(backend="pymunk (drumsim)", n=n, dt=rolling.dt, steps=acc["rolling"][1],
                         wall=acc["rolling"][0]))
        rows.append(dict(backend="pymunk (drumsim, no rolling)", n=n, dt=bare.dt, steps=acc["bare"][1],
                         wall=acc["bare"][0]))
        rows.append(dict(backend="pymunk (raw)", n=n, dt=bare.dt, steps=acc["raw"][1], wall=acc["raw"][0]))
        rows.append(dict(backend="pymunk (raw + bulk I/O)", n=n, dt=bare.dt, steps=acc["io"][1], wall=acc["io"][0]))
        print(f"  N = {n} done", file=sys.stderr)
    for row in rows:
        row["particle_steps_per_s"] = row["n"] * row["steps"] / row["wall"]
        row["sim_s_per_wall_s"] = row["steps"] * row["dt"] / row["wall"]
    return rows


def breakdown(sizes, settle: float, steps: int) -> str:
    """Where the adapter's step goes, rolling on: each pymunk call and the kernel timed in place
    (CPU seconds, wrapped), the rest (Python, the chamber's pose) by difference, as % of space.step."""
    out = [f"{'N':>6} " + " ".join(f"{k:>12}" for k in ("torque write", "body read", "arbiter read", "kernel",
                                                          "rest", "total"))]
    for n in sizes:
        scene = replace(drum_with(n), initial=replace(load_scene("rolling").initial, settle_time=settle))
        sim = settled(get_backend("pymunk"), scene, initial_balls(scene, 0), settle)
        spent = dict.fromkeys(("step", "torque write", "body read", "arbiter read", "kernel"), 0.0)

        def clocked(name, f):
            def g(*a):
                t0 = time.process_time()
                out = f(*a)
                spent[name] += time.process_time() - t0
                return out
            return g

        # the adapter's own calls, wrapped where it makes them
        sim.arbiters.read = clocked("arbiter read", sim.arbiters.read)
        sim._read_state = clocked("body read", sim._read_state)
        sim._write_torque = clocked("torque write", sim._write_torque)
        sim._kern = clocked("kernel", sim._kern)
        sim.space.step = clocked("step", sim.space.step)
        t0 = time.process_time()
        sim.advance(sim.time + steps * sim.dt)
        total = time.process_time() - t0
        rest = total - sum(spent.values())
        cells = [spent[k] for k in ("torque write", "body read", "arbiter read", "kernel")] + [rest, total - spent["step"]]
        out.append(f"{n:>6} " + " ".join(f"{100 * c / spent['step']:>10.1f} %" for c in cells))
    out.append("% of pymunk's space.step in the same run (rolling scene); total: all the adapter adds")
    return "\n".join(out)


def table(rows) -> str:
    """The rows, with the cost per step of each pymunk row over raw pymunk's."""
    out = [f"{'backend':<29} {'N':>6} {'dt [s]':>10} {'steps':>7} {'CPU [s]':>9} {'particle-steps/s':>17} "
           f"{'sim s / CPU s':>15} {'over raw pymunk':>16}"]
    raw = {r["n"]: r for r in rows if r["backend"] == "pymunk (raw)"}
    for r in rows:
        over = ""
        if r["backend"].startswith(("pymunk (drumsim", "pymunk (raw +")) and r["n"] in raw:
            over = f"{(raw[r['n']]['particle_steps_per_s'] / r['particle_steps_per_s'] - 1) * 100:+.0f} %"
        out.append(f"{r['backend']:<29} {r['n']:>6} {r['dt']:>10.3g} {r['steps']:>7} {r['wall']:>9.2f} "
                   f"{r['particle_steps_per_s']:>17.3g} {r['sim_s_per_wall_s']:>15.3g} {over:>16}")
    out.append("over raw pymunk: the adapter's cost per step; 'no rolling' is the same physics as raw pymunk "
               "(the adapter's own overhead), the bundled scene adds rolling resistance; 'raw + bulk I/O': raw "
               "pymunk with only the bulk transfers rolling resistance needs, made as the adapter makes them (their floor)")
    return "\n".join(out)


def plot(rows, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    colour = {name: f"C{k}" for k, name in enumerate(dict.fromkeys(r["backend"] for r in rows))}
    for name in colour:
        sel = [r for r in rows if r["backend"] == name]
        n = [r["n"] for r in sel]
        axes[0].loglog(n, [r["particle_steps_per_s"] for r in sel], "o-", color=colour[name], label=name)
        axes[1].loglog(n, [r["sim_s_per_wall_s"] for r in sel], "o-", color=colour[name], label=name)
    raw = {r["n"]: r["particle_steps_per_s"] for r in rows if r["backend"] == "pymunk (raw)"}
    for name in ("pymunk (drumsim, no rolling)", "pymunk (drumsim)", "pymunk (raw + bulk I/O)"):
        sel = [r for r in rows if r["backend"] == name and r["n"] in raw]
        axes[2].semilogx([r["n"] for r in sel], [100 * (raw[r["n"]] / r["particle_steps_per_s"] - 1) for r in sel],
                         "o-", color=colour.get(name), label=name)
    axes[2].axhline(20, color="k", ls="--", lw=1, label="limit for the same physics (20 %)")
    axes[0].set(xlabel="balls N", ylabel="particle-steps / s", title="throughput")
    axes[1].set(xlabel="balls N", ylabel="simulated s / CPU s", title="speed")
    axes[2].set(xlabel="balls N", ylabel="% over raw pymunk", title="adapter cost per step", ylim=(0, None))
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("rolling drum (Fr = 0.005, 35 % fill), scaled to N balls")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small N only (200, 500)")
    ap.add_argument("--sizes", type=int, nargs="+", help="ball counts (default 500 2000 8000)")
    ap.add_argument("--settle", type=float, default=0.1, help="simulated seconds of settling, not timed")
    ap.add_argument("--span-pymunk", type=float, default=0.03, help="timed simulated seconds for pymunk")
    ap.add_argument("--span-hertz", type=float, default=0.002, help="timed simulated seconds for hertz")
    ap.add_argument("--chunks", type=int, default=12, help="turns the pymunk runs take over their span")
    ap.add_argument("--plot", help="write a plot to this file (.png)")
    ap.add_argument("--breakdown", type=int, metavar="STEPS",
                    help="instead: time each part of the adapter's step in place over STEPS steps")
    args = ap.parse_args(argv)
    sizes = args.sizes or ([200, 500] if args.quick else [500, 2000, 8000])
    if args.breakdown:
        print(breakdown(sizes, args.settle, args.breakdown))
        return
    rows = bench(sizes, args.settle, {"pymunk": args.span_pymunk, "hertz": args.span_hertz}, args.chunks)
    print(table(rows))
    if args.plot:
        plot(rows, args.plot)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
