"""The command line: ``drumsim run``, ``drumsim scenes``, ``drumsim backends``, ``drumsim compare``,
``drumsim sweep``, ``drumsim accuracy``, ``drumsim advise``."""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from .errors import DrumsimError


def _parse_options(pairs: list[str]) -> dict:
    out = {}
    for p in pairs or []:
        key, sep, value = p.partition("=")
        if not sep:
            raise DrumsimError(f"--option {p!r} must be NAME=VALUE")
        try:
            out[key] = json.loads(value)
        except (json.JSONDecodeError, RecursionError):
            out[key] = value
    return out


def _run_options(args: argparse.Namespace) -> dict:
    options = _parse_options(args.option or [])
    if args.fidelity:
        options["fidelity"] = args.fidelity
    return options


def _cmd_run(args: argparse.Namespace) -> int:
    import drumsim
    from .run import check_output_path

    options = _run_options(args)
    if args.plan:  # what the run would do, without running it
        print(drumsim.plan(args.scene, backend=args.backend or "hertz", duration=args.duration,
                           frame_dt=args.frame_dt, dt=args.dt, seed=0 if args.seed is None else args.seed,
                           options=options, allow_long=args.allow_long))
        return 0
    # every output path is checked before the run: a run is never lost to an unwritable --out
    for path, what in ((args.out, "--out"), (args.gif, "--gif"), (args.checkpoint, "--checkpoint")):
        if path:
            check_output_path(path, what)
    recorders = None
    if args.frames_to:
        if args.resume:
            raise DrumsimError("--frames-to: a resumed run keeps its checkpoint's recorders")
        recorders = _streamed_recorders(args)
    try:
        result = drumsim.run(args.scene, backend=args.backend, duration=args.duration, frame_dt=args.frame_dt,
                             dt=args.dt, seed=args.seed, progress=args.progress, options=options or None,
                             checkpoint=args.checkpoint, resume=args.resume, recorders=recorders,
                             allow_long=args.allow_long)
    except DrumsimError as exc:
        partial = getattr(exc, "partial_result", None)
        if partial is not None and args.out and partial.n_frames:
            print(f"drumsim: the {partial.n_frames} frames before the error are saved in {partial.save(args.out)}",
                  file=sys.stderr)
        raise
    print(result.summary())
    if args.out:
        print(f"saved      {result.save(args.out)}")
    if args.gif:
        from .render import export_gif

        print(f"gif        {export_gif(result, args.gif)}")
    return 0


def _streamed_recorders(args: argparse.Namespace) -> list:
    """The default recorders, the frames streamed to ``--frames-to`` (memory bounded for long runs)."""
    import drumsim
    from .recorders import FrameRecorder, default_recorders

    scene = drumsim.load_scene(args.scene or "rolling")
    out = default_recorders(scene, drumsim.get_backend(args.backend or "hertz"))
    return [FrameRecorder(path=args.frames_to) if isinstance(r, FrameRecorder) else r for r in out]


def _cmd_scenes(args: argparse.Namespace) -> int:
    import drumsim

    for name in drumsim.bundled_scenes():
        s = drumsim.load_scene(name)
        print(f"{name:18s} {s.n_balls:5d} balls  {s.description}")
    return 0


def _cmd_backends(args: argparse.Namespace) -> int:
    import drumsim

    for name in drumsim.available_backends():
        try:
            cls = drumsim.get_backend(name)
        except Exception as exc:  # a broken third-party backend must not hide the others
            print(f"{name}: unavailable ({type(exc).__name__}: {exc})")
            continue
        print(f"{name}: effects {', '.join(sorted(cls.supported_effects))}")
        print(f"    provides {', '.join(sorted(cls.provides)) or 'the frames only'}")
        for key, opt in cls.options.items():
            print(f"    {key} = {opt.default!r}: {opt.doc}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .comparison import compare

    report = compare(args.scene, backends=tuple(args.backends), seeds=tuple(range(args.seeds)),
                     duration=args.duration, out=args.out, setups=args.setup, start=args.start,
                     frame_dt=args.frame_dt, dt=args.dt, progress=bool(args.progress),
                     command="drumsim compare " + shlex.join(args.argv))
    print(report.summary())
    print(f"report     {Path(args.out) / 'report.md'}")
    return 0


def _parse_tolerances(pairs: list[str]) -> dict[str, float]:
    out = {}
    for p in pairs or []:
        key, sep, value = p.partition("=")
        try:
            out[key] = float(value.rstrip("%")) / (100.0 if value.endswith("%") else 1.0)
        except ValueError:
            sep = ""
        if not sep or not key:
            raise DrumsimError(f"--tolerance {p!r} must be QUANTITY=VALUE (degrees for angles, a fraction or "
                               "a percentage for the rest, e.g. angle_of_repose=1 impact_energy_p90=10%)")
    return out


def _study_options(args: argparse.Namespace) -> dict:
    return dict(seeds=tuple(range(args.seeds)), duration=args.duration, start=args.start, budget=args.budget,
                runs=args.runs, progress=bool(args.progress))


def _cmd_accuracy(args: argparse.Namespace) -> int:
    from .accuracy import accuracy_cost

    study = accuracy_cost(args.scene, quantities=args.quantities, out=args.out,
                          command="drumsim accuracy " + shlex.join(args.argv), **_study_options(args))
    print(study.summary())
    print(f"report     {Path(args.out) / 'report.md'}")
    return 0


def _cmd_advise(args: argparse.Namespace) -> int:
    from .accuracy import advise

    tolerances = _parse_tolerances(args.tolerance)
    if not tolerances:
        raise DrumsimError("advise: give at least one --tolerance QUANTITY=VALUE")
    options = {} if args.study else _study_options(args)
    print(advise(args.scene, tolerances, study=args.study, for_duration=args.for_duration, **options))
    return 0


def _study_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=int, default=3, help="seeds per setting (0, 1, ...; at least 2)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the scene's, or what the budget buys)")
    p.add_argument("--start", type=float, help="start of the steady window [s] (default: after the start-up)")
    p.add_argument("--budget", type=float, help="CPU seconds the study may take (sets the run length if no --duration)")
    p.add_argument("--runs", help="keep every run in this folder, and read runs kept there instead of simulating")
    p.add_argument("--progress", action="store_true", help="a progress bar over the runs")


#: Columns ``drumsim sweep`` prints (those the rows have), after the variables and the seed.
SWEEP_COLUMNS = ("status", "regime", "froude", "angle_of_repose", "power_per_kg", "impacts_per_second", "wall_time")


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from . import scene_io, sweeps

    if not args.vary:
        raise DrumsimError("sweep: give at least one --vary NAME=VALUES (e.g. --vary critical_percent=10:100:10)")
    grid = dict(sweeps.parse_vary(v) for v in args.vary)
    executor = args.executor
    if args.scheduler:
        from .errors import import_extra

        executor = import_extra("distributed", "dask", "--scheduler").Client(args.scheduler)
    scene = scene_io.load_scene(args.scene)
    store = args.store or f"sweep-{scene.name}"
    try:
        sw = sweeps.sweep(scene, grid, backend=args.backend, seeds=args.seeds, duration=args.duration,
                          turns=args.turns, frame_dt=args.frame_dt, options=_parse_options(args.option),
                          executor=executor, workers=args.workers, store=store, progress=args.progress,
                          keep_results=args.keep_results)
    finally:
        if args.scheduler:
            executor.close()
    cols = list(sw.variables) + ["seed"] + [c for c in SWEEP_COLUMNS if c in sw.columns]
    table = [cols] + [[_cell(r.get(c, "")) for c in cols] for r in sw.rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(cols))]
    for row in table:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    print(f"runs       {len(sw)} ({sw.ran} run now, the rest from the store) in {sw.wall_time:.1f} s")
    print(f"store      {sw.store} (index.csv, runs/)")
    if args.csv:
        print(f"table      {sw.to_csv(args.csv)}")
    done = [r for r in sw.rows if r.get("status") == "done"]
    if args.map or (len(sw.variables) >= 2 and "regime" in sw.columns and done):
        x, _, y = (args.map or ",".join(sw.variables[:2])).partition(",")
        path = Path(store) / "regime_map.png"
        sw.regime_map(x.strip(), y.strip(), path=path)
        print(f"map        {path}")
    if args.plot:
        x, sep, metric = args.plot.partition(":")
        if not sep:
            raise DrumsimError(f"--plot {args.plot!r} must be VARIABLE:METRIC (e.g. critical_percent:power_per_kg)")
        path = Path(store) / f"{metric}_vs_{x}.png"
        sw.plot(x, metric, path=path)
        print(f"plot       {path}")
    return 0 if sw.complete else 130


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="drumsim", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a scene and print a summary")
    r.add_argument("scene", nargs="?", default=None, help="bundled scene name or .toml path (default: rolling)")
    r.add_argument("--backend", help="hertz (default) or pymunk")
    r.add_argument("--duration", type=float, help="simulated seconds (default: the scene's)")
    r.add_argument("--frame-dt", type=float, help="seconds between recorded frames (default: the scene's)")
    r.add_argument("--dt", type=float, help="time step [s] (default: automatic)")
    r.add_argument("--seed", type=int, help="placement seed (default 0)")
    r.add_argument("--option", action="append", metavar="NAME=VALUE", help="backend option, repeatable")
    from .fidelity import FIDELITY

    r.add_argument("--fidelity", help=f"a fidelity preset ({', '.join(FIDELITY)}; drumsim.fidelity.FIDELITY): the "
                                      "backend's knobs, chosen by what they guarantee (README: Fidelity presets)")
    r.add_argument("--out", help="save the result to this .npz")
    r.add_argument("--gif", help="write a GIF of the motion to this path")
    r.add_argument("--checkpoint", help="write the result so far to this .npz now and then")
    r.add_argument("--resume", help="continue a run from its checkpoint .npz (its scene, backend, seed, options, "
                                     "frame and time step: giving other values is refused)")
    r.add_argument("--frames-to", metavar="DIR",
                   help="stream the frames to .npy files in DIR as they come (memory stays bounded in long runs)")
    r.add_argument("--allow-long", action="store_true",
                   help="run a plan past the budget of balls, steps or memory (drumsim.plan.BUDGET)")
    r.add_argument("--plan", action="store_true",
                   help="print the time step and its bounds, steps, frames, memory and an estimated wall time; do not run")
    r.add_argument("--progress", dest="progress", action="store_true", default=None)
    r.add_argument("--no-progress", dest="progress", action="store_false")
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("scenes", help="list the bundled scenes")
    s.set_defaults(func=_cmd_scenes)

    b = sub.add_parser("backends", help="list the backends, their effects and options")
    b.set_defaults(func=_cmd_backends)

    c = sub.add_parser("compare", help="cross-validate two or more setups on a scene and write a report")
    c.add_argument("scene")
    c.add_argument("--backends", nargs="+", default=["hertz", "pymunk"],
                   help="backend names, the first the reference (ignored with --setup)")
    c.add_argument("--setup", action="append", metavar="LABEL:BACKEND[:opt=val,...]",
                   help="one setup: a label, a backend and its options; repeat, the first is the reference")
    c.add_argument("--seeds", type=int, default=3, help="number of seeds per setup (0, 1, ...)")
    c.add_argument("--duration", type=float, help="simulated seconds per run (default: the scene's)")
    c.add_argument("--start", type=float, help="start of the steady window [s] (default: after the start-up)")
    c.add_argument("--frame-dt", type=float, help="seconds between recorded frames (default: the scene's)")
    c.add_argument("--dt", type=float, help="time step [s] for every setup (default: each backend's own)")
    c.add_argument("--progress", action="store_true", help="a progress bar per run")
    c.add_argument("--out", default="comparison", help="folder for report.md, report.json and plots")
    c.set_defaults(func=_cmd_compare)

    a = sub.add_parser("accuracy", help="what accuracy costs: sweep both backends' fidelity knobs on a scene, "
                                        "each setting's error and CPU cost against a converged reference")
    a.add_argument("scene")
    a.add_argument("--quantities", nargs="+", help="quantities to measure (default: the study's; a per-class "
                                                   "stem such as impact_energy_p90 stands for every class)")
    _study_arguments(a)
    a.add_argument("--out", default="accuracy", help="folder for report.md, report.json and accuracy_cost.png")
    a.set_defaults(func=_cmd_accuracy)

    v = sub.add_parser("advise", help="the cheapest backend and setting meeting every tolerance, by a study")
    v.add_argument("scene")
    v.add_argument("--tolerance", action="append", metavar="QUANTITY=VALUE",
                   help="repeatable: degrees for angles, a fraction or percentage for the rest (impact_energy_p90=10%%)")
    v.add_argument("--study", help="a saved study (its folder or report.json); without it one is run now")
    v.add_argument("--for-duration", type=float, help="the run the wall time is expected for [s] (default: the scene's)")
    _study_arguments(v)
    v.set_defaults(func=_cmd_advise)

    w = sub.add_parser("sweep", help="run a grid of scene changes, keep every run in a store, draw a regime map")
    w.add_argument("scene", help="bundled scene name or .toml path")
    w.add_argument("--vary", action="append", metavar="NAME=VALUES",
                   help="a variable (dotted path or name: critical_percent, rpm, fill, fill_percent, ...) and its "
                        "values: START:STOP:NUM, a,b,c or one value; repeatable (the grid is their product)")
    w.add_argument("--backend", default="hertz", help="hertz (default) or pymunk")
    w.add_argument("--seeds", type=int, default=1, help="seeds per grid point (0, 1, ...)")
    length = w.add_mutually_exclusive_group()
    length.add_argument("--duration", type=float, help="simulated seconds per run (default: the scene's)")
    length.add_argument("--turns", type=float, help="chamber turns per run after the spin-up, at each point's speed")
    w.add_argument("--frame-dt", type=float, help="seconds between recorded frames (default: the scene's)")
    w.add_argument("--option", action="append", metavar="NAME=VALUE", help="backend option, repeatable")
    w.add_argument("--executor", default="processes", choices=("processes", "serial", "dask"),
                   help="processes (default, one per core), serial, or dask (Dask's configured scheduler, "
                        "else a local cluster)")
    w.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to send the runs to (tcp://host:8786)")
    w.add_argument("--store", help="folder keeping every run; a sweep resumes from it (default: sweep-SCENE)")
    w.add_argument("--map", metavar="X,Y", help="regime map over these two variables (default: the first two)")
    w.add_argument("--plot", metavar="X:METRIC", help="a metric against a variable, seed spread as error bars")
    w.add_argument("--csv", help="write the table of runs to this CSV file too")
    w.add_argument("--keep-results", action="store_true", help="save each run's result (.npz) in the store")
    w.add_argument("--progress", dest="progress", action="store_true", default=None)
    w.add_argument("--no-progress", dest="progress", action="store_false")
    w.set_defaults(func=_cmd_sweep)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv[1:]
    try:
        return args.func(args)
    except DrumsimError as exc:
        print(f"drumsim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the user named (a scene, an output) that the system refuses
        print(f"drumsim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drumsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
