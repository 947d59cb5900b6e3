"""Frames per second of the GIF renderer (drumsim.render) against a matplotlib patch-per-ball
baseline, at N = 500, 2000, 8000 balls, in one run.

Synthetic data: N equal balls, non-overlapping (jittered hexagonal lattice sites drawn at random),
filling half of a drum of radius 0.1 m that turns at 1 rad/s; every frame the bed turns with it.

Columns: ``draw`` = rasterise one frame to RGB (discs, outline, marker, time, legend) and map it to
the GIF palette; ``gif`` = the whole export_gif call per frame (draw + GIF encoding + file);
``mpl`` = one matplotlib Circle patch per ball (created once, centres moved each frame), Agg
canvas draw + RGBA buffer copy, at the same pixel size.

    python comparisons/bench_render.py [--frames 50] [--mpl-frames 3] [--plot out.png]
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim
from drumsim.result import Result

DRUM_RADIUS = 0.1  # m, the bundled 'rolling' drum
AREA_FRACTION = 0.5  # share of the drum's area the balls cover
OMEGA = 1.0  # rad/s
FRAME_DT = 0.02  # s


def synthetic_result(n: int, frames: int, seed: int = 0) -> Result:
    """N balls of radius r = R sqrt(0.5 / N) at random, non-overlapping lattice sites in the
    'rolling' drum, turning rigidly with the drum at OMEGA."""
    rng = np.random.default_rng(seed)
    r = DRUM_RADIUS * math.sqrt(AREA_FRACTION / n)
    spacing = 2.1 * r  # > 2 r + 2 * jitter: no two balls overlap
    ny = int(2 * DRUM_RADIUS / (spacing * math.sqrt(3) / 2)) + 2
    nx = int(2 * DRUM_RADIUS / spacing) + 2
    j, i = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    sites = np.stack([-DRUM_RADIUS + spacing * (i + 0.5 * (j % 2)),
                      -DRUM_RADIUS + spacing * math.sqrt(3) / 2 * j], axis=-1).reshape(-1, 2)
    sites = sites[np.hypot(sites[:, 0], sites[:, 1]) < DRUM_RADIUS - 1.1 * r]
    if len(sites) < n:
        raise SystemExit(f"only {len(sites)} sites for {n} balls")
    p0 = sites[rng.choice(len(sites), n, replace=False)] + rng.uniform(-0.04, 0.04, (n, 2)) * r
    t = np.arange(frames) * FRAME_DT  # (F,) [s]
    a = OMEGA * t
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    pos = np.stack([c * p0[:, 0] - s * p0[:, 1], s * p0[:, 0] + c * p0[:, 1]], axis=-1)  # (F, N, 2) [m]
    vel = OMEGA * np.stack([-pos[..., 1], pos[..., 0]], axis=-1)  # (F, N, 2) [m/s]
    zf, zfn = np.zeros(frames), np.zeros((frames, n))
    scene = drumsim.load_scene("rolling")
    return Result(times=t, positions=pos, velocities=vel, angles=zfn, spins=zfn.copy(),
                  radii=np.full(n, r), species=np.zeros(n, dtype=np.int64), masses=np.ones(n),
                  inertias=np.ones(n), chamber_angle=a, chamber_offset=np.zeros((frames, 2)),
                  chamber_angular_velocity=np.full(frames, OMEGA), chamber_velocity=np.zeros((frames, 2)),
                  kinetic_energy_translational=zf, kinetic_energy_rotational=zf, potential_energy=zf,
                  elastic_energy=zf, chamber_work=zf, dissipated_energy=zf, chamber_torque=zf,
                  meta={"scene": scene.to_dict()})


def fps_draw(result: Result, size: tuple[int, int], color_by: str) -> float:
    from drumsim.render import _Palette, _Panel

    frames = np.arange(result.n_frames)
    rng = (0.0, 0.1) if color_by == "speed" else None
    panel = _Panel(result, size, color_by, rng, frames)
    palette = _Palette(panel.levels)
    palette.index(panel.draw(0))  # warm up
    t0 = time.perf_counter()
    for k in frames:
        palette.index(panel.draw(int(k)))
    return len(frames) / (time.perf_counter() - t0)


def fps_export(result: Result, size: tuple[int, int]) -> float:
    from drumsim.render import export_gif

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        export_gif(result, Path(tmp) / "bench.gif", size=size, progress=False)
        return result.n_frames / (time.perf_counter() - t0)


def fps_matplotlib(result: Result, size: tuple[int, int], frames: int) -> float:
    """The baseline: a Circle patch per ball on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-1.12 * DRUM_RADIUS, 1.12 * DRUM_RADIUS)
    ax.set_ylim(-1.12 * DRUM_RADIUS, 1.12 * DRUM_RADIUS)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.add_patch(Circle((0, 0), DRUM_RADIUS, fill=False, lw=1.5))
    patches = [ax.add_patch(Circle(tuple(p), r, color="tab:blue"))
               for p, r in zip(result.positions[0], result.radii)]
    text = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top")

    def draw(k: int) -> np.ndarray:
        for patch, p in zip(patches, result.positions[k]):
            patch.center = (p[0], p[1])
        text.set_text(f"t = {result.times[k]:.3f} s")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    draw(0)
    t0 = time.perf_counter()
    for k in range(frames):
        draw(k % result.n_frames)
    return frames / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 2000, 8000], help="ball counts N")
    ap.add_argument("--frames", type=int, default=50, help="frames per measurement of drumsim.render")
    ap.add_argument("--mpl-frames", type=int, default=3, help="frames per matplotlib measurement")
    ap.add_argument("--pixels", type=int, default=480, help="image width = height [px]")
    ap.add_argument("--plot", help="write a bar chart of the table to this .png")
    args = ap.parse_args(argv)
    size = (args.pixels, args.pixels)
    rows = []
    print(f"GIF renderer, {size[0]} x {size[1]} px, frames per second (higher is better)")
    print(f"{'N':>6} {'r [px]':>7} {'draw':>8} {'draw speed':>11} {'gif':>8} {'mpl':>8} {'draw/mpl':>9}")
    for n in args.sizes:
        result = synthetic_result(n, args.frames)
        r_px = result.radii[0] * size[1] / (2 * DRUM_RADIUS * 1.12)
        draw = fps_draw(result, size, "species")
        draw_speed = fps_draw(result, size, "speed")
        gif = fps_export(result, size)
        mpl = fps_matplotlib(result, size, args.mpl_frames)
        rows.append((n, draw, draw_speed, gif, mpl))
        print(f"{n:6d} {r_px:7.1f} {draw:8.1f} {draw_speed:11.1f} {gif:8.1f} {mpl:8.2f} {draw / mpl:9.1f}x")
        sys.stdout.flush()
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rows_a = np.array(rows)
        x = np.arange(len(rows_a))
        fig, ax = plt.subplots(figsize=(6, 4))
        for j, (name, col) in enumerate([("draw (species)", 1), ("draw (speed)", 2), ("export_gif", 3),
                                         ("matplotlib patches", 4)]):
            ax.bar(x + (j - 1.5) * 0.2, rows_a[:, col], 0.2, label=name)
        ax.axhline(25, color="k", lw=0.8, ls="--", label="25 fps")
        ax.set_xticks(x, [f"N = {int(n)}" for n in rows_a[:, 0]])
        ax.set_yscale("log")
        ax.set_ylabel("frames per second")
        ax.set_title(f"GIF rendering, {size[0]} x {size[1]} px")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot       {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
