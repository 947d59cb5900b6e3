"""drumsim's hertz backend against LAMMPS on the identical drum, per CPU second and per wall second.

    python comparisons/bench_vs_lammps.py                         # N = 500, 2000, 8000; 1 and 2 threads/ranks
    python comparisons/bench_vs_lammps.py --n 2000 --rounds 5 --ranks 1
    python comparisons/bench_vs_lammps.py --order lammps          # hertz on LAMMPS' (space-sorted) numbering
    python comparisons/bench_vs_lammps.py --checkout /path/to/other/drumsim   # time another checkout's hertz

The drum is LAMMPS' anchor deck (``comparisons/lammps/in.drum``, bed from ``make_data.py``; see the
README there): R = r sqrt(N / (0.35 x 0.82)), balls of radius 1.9-2.1 mm, E 1e7 Pa, nu 0.25,
e 0.8, mu 0.5 (balls and wall), rho 2500 kg/m^3, g 9.81 m/s^2, Froude 0.05, Hertz + Tsuji damping +
Mindlin tangential spring with history, no rolling resistance. LAMMPS settles the bed once for
``--settle`` s (kept in ``--work``); then each timed run starts from that bed at rest in a drum
turning from angle 0, for ``--rot`` simulated seconds, with the deck's time step (1.96e-5 s) on
both engines and a frame every 0.01 s (LAMMPS dumps one, hertz takes one and drains its impact
records, as ``drumsim.run`` does). Each engine keeps its own neighbour skin.

Ball order: ``--order random`` (default) gives hertz the bed in a seeded random numbering, as
drumsim's own placement does, so that any spatial sorting is its own; ``--order lammps`` keeps
LAMMPS' numbering as written by ``write_data`` (sorted in space by LAMMPS).

Timing, interleaved hertz, LAMMPS, hertz, LAMMPS, ... (``--rounds`` each), each in a fresh
process: hertz's CPU seconds (``time.process_time``, all its threads) and wall seconds over the
stepping loop only (the scene is built and the kernel compiled before); LAMMPS' CPU seconds from
the operating system's accounting of the whole ``lmp`` (or ``mpirun``) process (``os.wait4``),
less that of the same command with a zero-length rotation run in the same round (reading the bed,
setting up). Particle-steps per second = N x steps / seconds. "threads/ranks 2" runs hertz with
``threads=2`` against ``mpirun -np 2 lmp``; its per-CPU-second ratio compares the work each does
per unit of processor, its per-wall-second ratio what a user waits (meaningful on an idle machine
only).

To show that both compute the same thing, the contacts per ball (pairs closer than r_i + r_j,
counted for both balls) of each engine's final bed are printed, from the same function.

It writes the table (``--out``, .txt, with the machine, the load and the command) and a plot
(``--plot``, .png). Without ``lmp`` on the PATH it prints that and exits with status 0.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)

if "--checkout" in sys.argv:  # time another checkout's drumsim (a child run)
    sys.path.insert(0, os.path.abspath(sys.argv[sys.argv.index("--checkout") + 1]))

HERE = Path(__file__).resolve().parent
DECK = HERE / "lammps"
G = 9.81  # m/s^2, the deck's gravity
R_MIN = 0.0019  # m, the deck's smallest radius (sets its time step)


# --- the bed and the deck ------------------------------------------------------------------------


def read_data(path: Path) -> dict[str, np.ndarray]:
    """A LAMMPS ``write_data`` file of atom style sphere: id, diameter, density, x, y and, from its
    Velocities section, vx, vy, omega_z; rows in the file's order (LAMMPS' own numbering)."""
    lines = path.read_text().splitlines()
    atoms, vel = [], {}
    section = None
    for line in lines:
        s = line.split("#")[0].strip()
        if not s:
            continue
        head = s.split()[0]
        if head in ("Atoms", "Velocities"):
            section = head
            continue
        if section == "Atoms" and len(s.split()) >= 7:
            f = s.split()
            atoms.append((int(f[0]), float(f[2]), float(f[3]), float(f[4]), float(f[5])))
        elif section == "Velocities" and len(s.split()) >= 7:
            f = s.split()
            vel[int(f[0])] = (float(f[1]), float(f[2]), float(f[6]))
    ids = np.array([a[0] for a in atoms])
    v = np.array([vel.get(i, (0.0, 0.0, 0.0)) for i in ids]).reshape(-1, 3)
    return {"id": ids, "radius": 0.5 * np.array([a[1] for a in atoms]), "density": np.array([a[2] for a in atoms]),
            "x": np.array([[a[3], a[4]] for a in atoms]), "v": v[:, :2].copy(), "w": v[:, 2].copy()}


def contacts_per_ball(x: np.ndarray, r: np.ndarray) -> float:
    """Ball-ball contacts (pairs with |x_i - x_j| < r_i + r_j) per ball, each counted for both balls:
    x (N, 2) [m], r (N,) [m]."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    d = np.hypot(*(x[pairs[:, 0]] - x[pairs[:, 1]]).T)
    return 2.0 * float(np.count_nonzero(d < r[pairs[:, 0]] + r[pairs[:, 1]])) / len(r)


def deck_dt(rho: float = 2500.0, e: float = 1e7, nu: float = 0.25, n_per_contact: float = 20.0) -> float:
    """The deck's time step [s]: the Hertz contact time of two smallest balls at 1 m/s over 20
    (its formula, in.drum: t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5), m* = m/2, R* = r/2, E* = E/(2(1 - nu^2)))."""
    m = 4.0 / 3.0 * math.pi * R_MIN ** 3 * rho
    e_star = e / (2.0 * (1.0 - nu * nu))
    return 2.87 * ((0.5 * m) ** 2 / (0.5 * R_MIN * e_star ** 2 * 1.0)) ** 0.2 / n_per_contact


def lmp_command(lmp: str, ranks: int) -> list[str]:
    if ranks == 1:
        return [lmp]
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        raise SystemExit("mpirun not found: needed for --ranks 2")
    extra = ["--allow-run-as-root"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
    return [mpirun, *extra, "--oversubscribe", "-np", str(ranks), lmp]


def run_lammps(cmd: list[str], folder: Path, variables: dict[str, object]) -> dict[str, float]:
    """Run the deck in ``folder``; CPU (user + sys of the process and its children) and wall [s]."""
    args = [*cmd, "-in", str(DECK / "in.drum"), "-log", "log.lammps", "-screen", "none"]
    for k, v in variables.items():
        args += ["-var", k, str(v)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(args, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"lmp failed ({proc.returncode}) in {folder}: {err[-2000:]}")
    return {"cpu": usage.ru_utime + usage.ru_stime, "wall": wall}


def settled_bed(lmp: str, work: Path, n: int, settle: float) -> tuple[Path, float]:
    """LAMMPS' bed of n balls settled for ``settle`` s in its drum at rest (made once, kept in work)."""
    folder = work / f"N{n}"
    folder.mkdir(parents=True, exist_ok=True)
    bed, radius_file = folder / "settled.data", folder / "R"
    if not bed.exists():
        out = subprocess.run([sys.executable, str(DECK / "make_data.py"), str(n), "-o", "initial.data"], cwd=folder,
                             check=True, capture_output=True, text=True).stdout
        radius = float(out.strip().splitlines()[-1].split("=")[1])
        print(f"  settling N = {n} in LAMMPS for {settle} s ...", file=sys.stderr, flush=True)
        run_lammps([lmp], folder, {"data": "initial.data", "R": radius, "tsettle": settle, "trot": 0, "final": 1,
                                   "dump": "/dev/null"})
        (folder / "final.data").rename(bed)
        radius_file.write_text(repr(radius))
    return bed, float(radius_file.read_text())


def time_lammps(lmp: str, ranks: int, bed: Path, radius: float, rot: float, folder: Path) -> dict[str, float]:
    """One timed LAMMPS rotation run from the bed, less a zero-length run's set-up cost."""
    folder.mkdir(parents=True, exist_ok=True)
    cmd = lmp_command(lmp, ranks)
    common = {"data": str(bed), "R": radius, "tsettle": 0, "final": 1, "dump": "dump.drum"}
    base = run_lammps(cmd, folder, {**common, "trot": 0})
    full = run_lammps(cmd, folder, {**common, "trot": rot})
    final = read_data(folder / "final.data")
    steps = round(rot / deck_dt())
    return {"cpu": full["cpu"] - base["cpu"], "wall": full["wall"] - base["wall"], "steps": steps,
            "contacts": contacts_per_ball(final["x"], final["radius"])}


# --- the hertz side (a child process) ---------------------------------------------------------------


SCENE = """
name = "lammps_drum"
frame_dt = 0.01
effects = ["gravity", "contact", "friction"]
gravity = [0.0, -{g}]

[materials.lammps_glass]
density = 2500.0
youngs_modulus = 1e7
poisson_ratio = 0.25
restitution = 0.8
friction = 0.5

[chamber]
shape = "circle"
radius = {radius!r}
material = "lammps_glass"

[motion.rotation]
froude = 0.05

[[species]]
name = "balls"
radius = {{ uniform = [0.0019, 0.0021] }}
material = "lammps_glass"
count = {n}
"""


def deck_scene(radius: float, n: int):
    """The deck's drum of radius ``radius`` [m] for n balls, as a drumsim scene."""
    import drumsim

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lammps_drum.toml"
        path.write_text(SCENE.format(g=G, radius=radius, n=n))
        return drumsim.load_scene(path)


def deck_balls(bed: dict[str, np.ndarray], order: np.ndarray):
    """drumsim's initial balls from a bed (:func:`read_data`'s fields), ball k being bed ball order[k]."""
    from drumsim.initial import InitialBalls, sphere_inertia, sphere_mass

    r = bed["radius"][order]
    m = sphere_mass(r, bed["density"][order])
    n = len(r)
    return InitialBalls(radii=r, species=np.zeros(n, np.int64), material=np.zeros(n, np.int64), masses=m,
                        inertias=sphere_inertia(m, r), positions=bed["x"][order], velocities=bed["v"][order],
                        spins=bed["w"][order])


def hertz_child(args) -> None:
    """Time hertz on the bed; print one JSON line."""
    from drumsim.backends.hertz import HertzBackend

    bed = read_data(Path(args.bed))
    n = len(bed["radius"])
    order = np.arange(n) if args.order == "lammps" else np.random.default_rng(args.seed).permutation(n)
    scene, balls = deck_scene(args.radius, n), deck_balls(bed, order)
    # the thread count always given ('auto' would take 2 from 2000 balls); an older checkout has one
    options = {"threads": args.threads} if "threads" in HertzBackend.options else None
    sim = HertzBackend(scene, balls, dt=deck_dt(), options=options)
    sim.advance(sim.dt)  # the kernel compiled (or loaded) and the first list built, outside the timing
    sim.take_impacts()
    steps0 = sim.steps
    n_frames = max(1, round(args.rot / 0.01))
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(1, n_frames + 1):
        sim.advance(k * args.rot / n_frames)
        sim.frame()
        sim.take_impacts()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    f = sim.frame()
    print(json.dumps({"cpu": cpu, "wall": wall, "steps": sim.steps - steps0, "dt": sim.dt,
                      "contacts": contacts_per_ball(f.positions, balls.radii)}))


def time_hertz(bed: Path, radius: float, rot: float, threads: int, order: str, seed: int,
               checkout: str | None) -> dict[str, float]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--bed", str(bed), "--radius", repr(radius),
           "--rot", repr(rot), "--order", order, "--seed", str(seed)]
    cmd += ["--threads", str(threads)]
    if checkout:
        cmd += ["--checkout", checkout]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the hertz run failed: {' '.join(cmd)}\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- the comparison ----------------------------------------------------------------------------------


def load() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])


def lammps_version(lmp: str) -> str:
    out = subprocess.run([lmp, "-h"], capture_output=True, text=True).stdout
    for line in out.splitlines():
        if "Simulator" in line or "version" in line.lower():
            return line.strip()
    return "unknown version"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[500, 2000, 8000], help="balls")
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2], help="LAMMPS ranks = hertz threads")
    p.add_argument("--rounds", type=int, default=3, help="interleaved repetitions (hertz, LAMMPS) of each case")
    p.add_argument("--rot", type=float, default=0.2, help="simulated seconds timed (the drum turning)")
    p.add_argument("--settle", type=float, default=1.0, help="LAMMPS' settling of the bed [s] (made once)")
    p.add_argument("--order", choices=("random", "lammps"), default="random", help="hertz's ball numbering")
    p.add_argument("--seed", type=int, default=0, help="seed of the random numbering")
    p.add_argument("--work", default=None, help="folder for beds and runs (default: a temporary one)")
    p.add_argument("--lmp", default=shutil.which("lmp"), help="the LAMMPS executable")
    p.add_argument("--out", default=None, help="write the table here (.txt)")
    p.add_argument("--plot", default=None, help="write a plot here (.png)")
    p.add_argument("--checkout", default=None, help="time this checkout's hertz instead")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--bed", help=argparse.SUPPRESS)
    p.add_argument("--radius", type=float, help=argparse.SUPPRESS)
    p.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        hertz_child(args)
        return 0
    if not args.lmp or not Path(args.lmp).exists():
        print("bench_vs_lammps: skipped, LAMMPS (lmp) not found on the PATH (apt-get install lammps)")
        return 0
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="bench_vs_lammps_"))
    work.mkdir(parents=True, exist_ok=True)
    load_before = load()
    rows = []
    for n in args.n:
        bed, radius = settled_bed(args.lmp, work, n, args.settle)
        for ranks in args.ranks:
            got = {"hertz": [], "lammps": []}
            for k in range(args.rounds):
                got["hertz"].append(time_hertz(bed, radius, args.rot, ranks, args.order, args.seed + k, args.checkout))
                got["lammps"].append(time_lammps(args.lmp, ranks, bed, radius, args.rot, work / f"N{n}" / f"run{ranks}"))
                h, lm = got["hertz"][-1], got["lammps"][-1]
                print(f"  N = {n}, {ranks} thread(s)/rank(s), round {k + 1}: hertz {n * h['steps'] / h['cpu'] / 1e6:.3g}, "
                      f"LAMMPS {n * lm['steps'] / lm['cpu'] / 1e6:.3g} M particle-steps per CPU s "
                      f"(load {load()})", file=sys.stderr, flush=True)
            rows.append(summarise(n, ranks, got))
    text = table(rows, args, load_before, load(), lammps_version(args.lmp))
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    if args.plot:
        plot(rows, args.plot)
    return 0


def summarise(n: int, ranks: int, got: dict[str, list[dict]]) -> dict:
    def rate(r, key):
        return n * r["steps"] / r[key] / 1e6

    row = {"N": n, "ranks": ranks}
    for key in ("cpu", "wall"):
        ratios = [rate(h, key) / rate(lm, key) for h, lm in zip(got["hertz"], got["lammps"])]
        row[f"ratio_{key}"] = (statistics.median(ratios), min(ratios), max(ratios))
        for side in ("hertz", "lammps"):
            row[f"{side}_{key}"] = statistics.median(rate(r, key) for r in got[side])
    for side in ("hertz", "lammps"):
        row[f"{side}_contacts"] = statistics.median(r["contacts"] for r in got[side])
    row["steps"] = got["hertz"][0]["steps"]
    row["rounds"] = len(got["hertz"])
    return row


def table(rows, args, load_before: str, load_after: str, version: str) -> str:
    head = (f"# python comparisons/bench_vs_lammps.py {' '.join(sys.argv[1:])}\n"
            f"# {time.strftime('%Y-%m-%d %H:%M')}, {platform.node()}, {os.cpu_count()} cores "
            f"({_cpu_model()}), load average before {load_before}, after {load_after}; drumsim {_commit()}\n"
            f"# LAMMPS: {version}; hertz ball order: {args.order}; {args.rot} s simulated per run, "
            f"dt {deck_dt():.4g} s; rounds interleaved hertz, LAMMPS\n"
            "# M particle-steps per CPU second / per wall second (medians over rounds); ratio hertz / LAMMPS: "
            "median (range)\n")
    cols = f"{'N':>6} {'thr/ranks':>9} {'hertz /CPU s':>12} {'LAMMPS /CPU s':>13} {'ratio per CPU s':>22} " \
           f"{'hertz /wall s':>13} {'LAMMPS /wall s':>14} {'ratio per wall s':>22} {'contacts/ball h, L':>19}"
    lines = [head + cols]
    for r in rows:
        rc, rw = r["ratio_cpu"], r["ratio_wall"]
        lines.append(f"{r['N']:>6} {r['ranks']:>9} {r['hertz_cpu']:>12.3g} {r['lammps_cpu']:>13.3g} "
                     f"{rc[0]:>7.2f} ({rc[1]:.2f}-{rc[2]:.2f}) {r['hertz_wall']:>13.3g} {r['lammps_wall']:>14.3g} "
                     f"{rw[0]:>7.2f} ({rw[1]:.2f}-{rw[2]:.2f}) {r['hertz_contacts']:>9.3f}, {r['lammps_contacts']:.3f}")
    return "\n".join(lines)


def _commit() -> str:
    """This checkout's commit (and '+' if its work tree differs from it)."""
    def git(*a):
        return subprocess.run(["git", *a], cwd=HERE, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown commit"
    return head + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def plot(rows, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ranks in sorted({r["ranks"] for r in rows}):
        sel = [r for r in rows if r["ranks"] == ranks]
        n = [r["N"] for r in sel]
        for side, style in (("hertz", "o-"), ("lammps", "s--")):
            axes[0].semilogx(n, [r[f"{side}_cpu"] for r in sel], style, label=f"{side}, {ranks} thread(s)/rank(s)")
        med = [r["ratio_cpu"][0] for r in sel]
        err = [[m - r["ratio_cpu"][1] for m, r in zip(med, sel)], [r["ratio_cpu"][2] - m for m, r in zip(med, sel)]]
        axes[1].errorbar(n, med, yerr=err, fmt="o-", capsize=3, label=f"{ranks} thread(s) vs {ranks} rank(s)")
    axes[1].axhline(2.5, color="k", ls="--", lw=1, label="target, 1 vs 1 (2.5x)")
    axes[1].axhline(2.0, color="gray", ls=":", lw=1, label="target, 2 vs 2 (2x)")
    axes[0].set(xlabel="balls N", ylabel="M particle-steps per CPU s", title="throughput per CPU second")
    axes[1].set(xlabel="balls N", ylabel="hertz / LAMMPS", title="ratio per CPU second", xscale="log")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("the LAMMPS anchor drum (Fr = 0.05), hertz vs LAMMPS granular")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
