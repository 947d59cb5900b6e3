"""What accuracy costs in time on the bundled drums: the study of :func:`drumsim.accuracy_cost` for
the rolling, cataracting and part_in_drum scenes, and the check of the fidelity presets against it.

Per scene, every setting of :func:`drumsim.accuracy.default_settings` (hertz: its step as a fraction
of the stable limit, the usual DEM rule, Young's modulus softened by 10, 100, 1000; pymunk: step x
iterations, a finer step, coarser wall segments) against the reference (hertz, the real modulus,
0.02 t_c) on the same seeds; each quantity's error beside the reference's own standard error, and
the CPU cost. Writes ``comparisons/accuracy_cost/<scene>/`` (report.md, report.json,
accuracy_cost.png) and ``comparisons/accuracy_cost/report.md``: the command, the machine, each
scene's plain reading, the presets of :data:`drumsim.fidelity.FIDELITY` checked on every scene,
and the CPU time taken with the estimate of the full configuration.

    python comparisons/accuracy_cost.py                       # the full study (see FULL for its size)
    python comparisons/accuracy_cost.py --quick               # 2 seeds, short windows: a check of the pipeline
    python comparisons/accuracy_cost.py --runs runs/          # keep the runs; again with --runs: no simulation
    python comparisons/accuracy_cost.py --scenes rolling --seeds 6 --window 8
    python comparisons/accuracy_cost.py --estimate            # the CPU estimate of the study, nothing run
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import subprocess
import sys
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)

HERE = Path(__file__).resolve().parent
SCENES = ("rolling", "cataracting", "part_in_drum")
#: start [s] of the steady window: the rolling drum's ribbed liner carries the settled bed to its
#: angle by ~1 s (comparisons/cross_validation.py); the others after 40 deg of turn, at least 0.3 s.
STARTS = {"rolling": 1.0, "cataracting": 0.3, "part_in_drum": 0.32}
#: the full configuration: seeds and the steady window [s] per scene
FULL = {"seeds": 6, "window": {"rolling": 8.0, "cataracting": 3.0, "part_in_drum": 4.0}}
QUICK = {"seeds": 2, "window": {"rolling": 1.0, "cataracting": 1.0, "part_in_drum": 1.0}}
#: the advisor's questions of the closing note, asked of every scene's study (then each preset's
#: guarantee): tolerances, then the fresh seeds its pick is rerun on
QUESTIONS = ({"angle_of_repose": 1.0}, {"impact_energy_p90": 0.10}, {"angle_of_repose": 1.0, "impact_energy_p90": 0.10})
FRESH_SEEDS = (100, 101)


def study_settings(everything: bool):
    """The settings run: all of :func:`drumsim.accuracy.default_settings`, or (the default, ~1/3 of
    the CPU) each knob at its ends and middle: hertz at the stable limit, half of it, the usual DEM
    rule, E softened 10/100/1000 at half the limit; pymunk 0.5 x 2 and 10 iterations, 0.25 x 5,
    0.1 x 10, coarser wall segments."""
    from drumsim import accuracy

    every = accuracy.default_settings()
    if everything:
        return every
    keep = {"hertz 1 stable", "hertz 0.5 stable", "hertz usual rule: t_c(1 m/s) / 20", "hertz E / 10, 0.5 stable",
            "hertz E / 100, 0.5 stable", "hertz E / 1000, 0.5 stable", "pymunk step 0.5, 2 it",
            "pymunk step 0.5, 10 it", "pymunk step 0.25, 5 it", "pymunk step 0.1, 10 it",
            "pymunk step 0.5, 2 it, sagitta 0.5"}
    return [s for s in every if s.label in keep]


def advice_lines(name, scene, study) -> list[str]:
    """The advisor's answer to each of QUESTIONS on one study, and its pick rerun on FRESH_SEEDS."""
    from drumsim import accuracy

    from drumsim.fidelity import FIDELITY

    lines = []
    asked = [*QUESTIONS, *(p.tolerances for p in FIDELITY.values() if p.tolerances)]
    for tol in asked:
        try:
            advice = accuracy.advise(scene, tol, study=study)
        except Exception as exc:  # noqa: BLE001  (a question the study cannot answer is reported, not fatal)
            lines += [f"- {tol}: not answered ({exc})"]
            continue
        lines += ["```", str(advice), "```"]
        if advice.pick is None:
            lines += ["(the reference: no fresh-seed check needed)", ""]
            continue
        c0 = time.process_time()
        check = advice.check(scene, seeds=FRESH_SEEDS)
        cpu = time.process_time() - c0
        lines += [f"Rerun on fresh seeds {FRESH_SEEDS} ({cpu:.3g} CPU-s): "
                  + "; ".join(f"{q} {'within' if c['within'] else 'NOT within'}"
                              + (f" (error {c['error']:.3g}, SE of the difference {c['difference_se']:.3g})"
                                 if "error" in c else f" (regimes {c['regimes']})")
                              for q, c in check.items()), ""]
    return lines


def git_commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def presets_table(studies) -> list[str]:
    """Each fidelity preset's setting against its guarantee on every scene (the advisor's verdicts)."""
    from drumsim.comparison import statistics as st
    from drumsim.fidelity import FIDELITY

    lines = ["| preset | backend | setting | scene | verdicts on its guarantee | CPU-s per simulated s | "
             "cheaper than the reference |", "|---|---|---|---|---|---|---|"]
    for p in FIDELITY.values():
        for backend, setting in p.settings.items():
            for name, study in studies.items():
                row = study.find(setting)
                if row is None:
                    lines.append(f"| {p.name} | {backend} | {setting.label} | {name} | not in the study | | |")
                    continue
                label, tol = row.label, study.expand(p.tolerances)
                if row is study.reference:
                    verdicts = "the reference"
                else:
                    vs = {n: row.errors[n].meets(t).verdict for n, t in tol.items() if n in row.errors}
                    good = sum(v == st.GOOD for v in vs.values())
                    bad = [n for n, v in vs.items() if v == st.NOT_GOOD]
                    und = [n for n, v in vs.items() if v == st.UNDETERMINED]
                    verdicts = (f"{good}/{len(vs)} good enough" + (f"; not: {', '.join(bad)}" if bad else "")
                                + (f"; undetermined: {', '.join(und)}" if und else ""))
                lines.append(f"| {p.name} | {backend} | {label} | {name} | {verdicts} | {row.cost:.3g} | "
                             f"{study.reference.cost / row.cost:.3g}x |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=list(SCENES))
    p.add_argument("--seeds", type=int, help=f"seeds per setting (full: {FULL['seeds']})")
    p.add_argument("--window", type=float, help="steady window [s] for every scene (full: per scene, FULL)")
    p.add_argument("--frame-dt", type=float, default=0.02, help="seconds between recorded frames")
    p.add_argument("--quick", action="store_true", help="2 seeds, 1 s windows: a check of the pipeline, said in the report")
    p.add_argument("--estimate", action="store_true", help="print the CPU estimate of the study and stop")
    p.add_argument("--out", default=str(HERE / "accuracy_cost"))
    p.add_argument("--runs", help="folder to keep every run in (.npz) and to take them from when there")
    p.add_argument("--all-settings", action="store_true", help="every setting of default_settings (~3x the CPU)")
    p.add_argument("--no-advice", action="store_true", help="skip the advisor's questions and their fresh-seed reruns")
    args = p.parse_args(argv)
    config = QUICK if args.quick else FULL
    seeds = tuple(range(args.seeds or config["seeds"]))

    import drumsim
    from drumsim import accuracy

    argv_shown = sys.argv[1:] if argv is None else argv
    command = "python comparisons/accuracy_cost.py" + "".join(" " + shlex.quote(a) for a in argv_shown)
    out = Path(args.out)
    plans = {}
    for name in args.scenes:
        scene = drumsim.load_scene(name)
        start = STARTS.get(name, 0.3)
        window = args.window or config["window"].get(name, 2.0)
        plans[name] = (scene, start, start + window)

    if args.estimate:
        total = 0.0
        for name, (scene, start, duration) in plans.items():
            per = accuracy.estimate_cpu(scene, [accuracy.REFERENCE, *study_settings(args.all_settings)], len(seeds),
                                        duration)
            total += math.fsum(v for v in per.values() if math.isfinite(v))
            for label, v in per.items():
                print(f"  {label:40s} {v / 60:8.2f} CPU-min")
            print(f"{name:14s} {len(seeds)} seeds x {duration:g} s: ~{math.fsum(v for v in per.values() if math.isfinite(v)) / 3600:.2f} CPU-hours "
                  f"(reference {per[accuracy.REFERENCE.label] / 3600:.2f})")
        print(f"total          ~{total / 3600:.2f} CPU-hours (from drumsim.plan's calibrations, wall time of a "
              "loose bed: on a loaded machine an over-estimate)")
        return 0

    studies = {}
    c0, t0 = time.process_time(), time.perf_counter()
    for name, (scene, start, duration) in plans.items():
        runs = Path(args.runs) / name if args.runs else None
        studies[name] = accuracy.accuracy_cost(scene, seeds=seeds, duration=duration, start=start,
                                               frame_dt=args.frame_dt, settings=study_settings(args.all_settings),
                                               out=out / name, runs=runs, progress=True, command=command)
        print(studies[name].summary().splitlines()[0], file=sys.stderr)
    advice = {} if args.no_advice else {name: advice_lines(name, plans[name][0], study)
                                        for name, study in studies.items()}
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    simulated = sum(math.fsum(r.cpu) for st_ in studies.values() for r in [st_.reference, *st_.rows])
    m = accuracy.machine()
    lines = ["# What accuracy costs in time: the bundled drums", "",
             "Made by:", "", "```", command, "```", "",
             f"on commit {git_commit()}, {m['cpu']}, {m['cores']} cores, {m['platform']}, Python {m['python']}; "
             f"the simulations took {simulated / 60:.1f} CPU-min (each run's own CPU time, kept with it when read "
             f"back from --runs), this invocation {cpu / 60:.1f} CPU-min ({wall / 60:.1f} min wall) with the advisor's "
             f"fresh-seed reruns; load average at the end {', '.join(f'{x:.2g}' for x in m['load_average'])}: the "
             "machine is shared, so every cost is in CPU seconds.", ""]
    if not args.all_settings:
        lines += [f"**Settings**: {len(study_settings(False))} of the {len(study_settings(True))} of "
                  "`default_settings()` (each knob at its ends and middle, `study_settings` in the script), to keep "
                  "the study within ~25 CPU-minutes; `--all-settings` runs them all.", ""]
    if args.quick or args.seeds or args.window:
        lines += [f"**A reduced study** ({len(seeds)} seeds; windows "
                  + ", ".join(f"{n} {d - s:g} s" for n, (_, s, d) in plans.items())
                  + f"), not the full configuration ({FULL['seeds']} seeds; windows "
                  + ", ".join(f"{n} {w:g} s" for n, w in FULL["window"].items()) + ").", ""]
    lines += ["Method: `drumsim/accuracy.py` (settings, errors, cost) and `drumsim/comparison/statistics.py` "
              "(standard errors, the verdict on a tolerance). Per scene: its report and figure in the folder of "
              "its name.", ""]
    for name, study in studies.items():
        lines += [f"## {name}", "", f"[report]({name}/report.md), ![{name}]({name}/accuracy_cost.png)", "",
                  f"{len(study.seeds)} seeds x {study.duration:g} s, window from {study.start:.3g} s; reference "
                  f"{study.reference.cost:.3g} CPU-s per simulated second ({study.reference.effective}).", "",
                  study.reading(), ""]
        if name in advice:
            lines += ["### The advisor on this drum", "", "Today's default hertz step is the reference "
                      "(0.02 t_c), so each speed-up below is over today's default.", ""] + advice[name]
    lines += ["## The fidelity presets on these drums", ""] + presets_table(studies) + [""]
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps({"command": command, "commit": git_commit(), "cpu_time": cpu,
                                                  "simulation_cpu_time": simulated,
                                                  "wall_time": wall, "machine": m,
                                                  "scenes": {n: s.cpu_total for n, s in studies.items()}}, indent=1))
    print(f"report     {out / 'report.md'}  (simulations {simulated / 60:.1f} CPU-min; this run {cpu / 60:.1f} CPU-min, "
          f"{wall / 60:.1f} min wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
