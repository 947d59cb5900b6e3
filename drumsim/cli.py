"""The command line: ``drumsim run``, ``scenes``, ``backends``, ``compare``, ``accuracy``, ``advise``."""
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
        except json.JSONDecodeError:
            out[key] = value
    return out


def _run_options(args: argparse.Namespace) -> dict:
    options = _parse_options(args.option or [])
    if args.fidelity:
        options["fidelity"] = args.fidelity
    return options


def _cmd_run(args: argparse.Namespace) -> int:
    import drumsim

    if args.plan:  # what the run would do, without running it
        print(drumsim.plan(args.scene, backend=args.backend, duration=args.duration, frame_dt=args.frame_dt,
                           dt=args.dt, seed=args.seed, options=_run_options(args)))
        return 0

    result = drumsim.run(args.scene, backend=args.backend, duration=args.duration, frame_dt=args.frame_dt,
                         dt=args.dt, seed=args.seed, progress=None if args.progress is None else args.progress,
                         options=_run_options(args), checkpoint=args.checkpoint, resume=args.resume)
    print(result.summary())
    if args.out:
        print(f"saved      {result.save(args.out)}")
    if args.gif:
        from .render import export_gif

        print(f"gif        {export_gif(result, args.gif)}")
    return 0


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="drumsim", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="simulate a scene and print a summary")
    r.add_argument("scene", nargs="?", default=None, help="bundled scene name or .toml path (default: rolling)")
    r.add_argument("--backend", default="hertz", help="hertz (default) or pymunk")
    r.add_argument("--duration", type=float, help="simulated seconds (default: the scene's)")
    r.add_argument("--frame-dt", type=float, help="seconds between recorded frames (default: the scene's)")
    r.add_argument("--dt", type=float, help="time step [s] (default: automatic)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--option", action="append", metavar="NAME=VALUE", help="backend option, repeatable")
    from .fidelity import FIDELITY

    r.add_argument("--fidelity", help=f"a fidelity preset ({', '.join(FIDELITY)}; drumsim.fidelity.FIDELITY): the "
                                      "backend's knobs, chosen by what they guarantee (README: Fidelity presets)")
    r.add_argument("--out", help="save the result to this .npz")
    r.add_argument("--gif", help="write a GIF of the motion to this path")
    r.add_argument("--checkpoint", help="write the result so far to this .npz now and then")
    r.add_argument("--resume", help="continue a run from its checkpoint .npz")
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


if __name__ == "__main__":
    sys.exit(main())
