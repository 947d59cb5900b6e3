"""Cross-validate the fast backend (pymunk) against the reference (hertz) on the bundled drum scenes,
with a null test and a sensitivity panel; one command regenerates the whole report.

Per scene, one :func:`drumsim.compare` of these setups, each on its seeds:

* ``hertz``: the reference (seeds 0 .. S-1);
* ``pymunk``: the fast backend on the same seeds;
* ``hertz-null``: hertz again on seeds S .. 2S-1: the **null test**, nothing may come out
  "not good enough";
* in the sensitivity scene (``--sensitivity-scene``, default cascading) also hertz with the
  restitution, friction and rolling friction each changed by the amounts of :data:`CHANGES`: the
  **sensitivity panel**, which quantities detect which change at this run length.

Windows are set in drum turns (oscillation periods for a rocking chamber): each run lasts the
scene's start-up (:data:`STARTS`, else the ramp and 40 deg of turn) plus ``--turns`` turns (at
least :data:`MIN_WINDOW` seconds). Writes ``comparisons/cross_validation/report.md`` (the command at the top;
per scene the verdict counts, windows in turns, the pooled bias of each quantity over the scenes,
the null test, the sensitivity panel and the CPU time), ``summary.json``, and per scene a folder
with its report.md, report.json and plots. At the end it prints the CPU time the run took and the
estimated CPU time of the full configuration, from this run's cost per simulated second.

    python comparisons/cross_validation.py              # the full regeneration (~2 CPU-hours today)
    python comparisons/cross_validation.py --quick      # 2 seeds, half a turn: ~20 CPU-minutes, a check
    python comparisons/cross_validation.py --runs runs/ # keep the runs; again with --runs: no simulation
    python comparisons/cross_validation.py --scenes rolling cascading --turns 1 --out /tmp/cv
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)

SCENES = ("rolling", "cascading", "cataracting", "centrifuging", "hexagonal_barrel", "oscillating", "part_in_drum",
          "part_fixture", "free_parts")
#: start [s] of the steady window where the default (drumsim.metrics.steady_window) is too early:
#: the slow rolling drum's ribbed liner carries the settled bed to ~28 deg by ~1 s, after which it
#: flows steadily; the centrifuging drum throws balls during its 0.5 s spin-up, which land on the
#: wall within ~0.6 s more (both as measured by the classification tests in tests/test_metrics.py).
STARTS = {"rolling": 1.0, "centrifuging": 1.2}
#: the start-up for the other scenes: the default window start is the largest of the ramp, a
#: quarter of the run and 40 deg of turn; here the window is set explicitly to begin after the
#: larger of the ramp and 40 deg of turn (at least 0.3 s for the bed to leave its settled shape).
MIN_START = 0.3
#: The sensitivity panel: hertz with one contact value changed in every material, by these
#: amounts (a stated change each, about what separates two media grades or a worn liner).
CHANGES = {
    "e-0.2": ("restitution", lambda e: e - 0.2, "restitution 0.2 lower"),
    "mu/2": ("friction", lambda mu: 0.5 * mu, "sliding friction halved"),
    "mu_r/2": ("rolling_friction", lambda mu: 0.5 * mu, "rolling friction halved"),
}
#: Shortest steady window [s] whatever the turns: a fast drum's few turns hold too few impacts.
MIN_WINDOW = 2.0
HERE = Path(__file__).resolve().parent


def period(scene) -> tuple[float, str]:
    """(s, unit name) of one drum turn, or of one rocking period when the drum does not turn."""
    w = abs(scene.motion.rotation.omega)
    if w > 0:
        return 2 * math.pi / w, "turns"
    if scene.motion.oscillations:
        return 1.0 / max(o.frequency for o in scene.motion.oscillations), "periods"
    if scene.motion.vibrations:
        return 1.0 / max(v.frequency for v in scene.motion.vibrations), "periods"
    return math.nan, "s"


def window_plan(scene, turns: float, min_window: float = MIN_WINDOW) -> tuple[float, float]:
    """(start, duration) [s]: the start-up, then ``turns`` turns (or periods), at least
    ``min_window`` seconds."""
    p, _ = period(scene)
    if scene.name in STARTS:
        start = STARTS[scene.name]
    else:
        w = abs(scene.motion.rotation.omega)
        start = max(scene.motion.rotation.ramp_time + (math.radians(40) / w if w > 0 else 0.0), MIN_START)
    return start, start + max(turns * p, min_window)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=list(SCENES))
    p.add_argument("--seeds", type=int, default=3, help="seeds per setup")
    p.add_argument("--turns", type=float, default=4.0, help="drum turns (or rocking periods) in each steady window")
    p.add_argument("--frame-dt", type=float, default=0.02, help="seconds between recorded frames")
    p.add_argument("--hertz-dt-fraction", type=float, default=0.05,
                   help="hertz time step as a fraction of the contact time (backend default 0.02; 0.05 is its "
                        "documented fast setting: an isolated impact's restitution within 2 %% of e)")
    p.add_argument("--sensitivity-scene", default="cascading", help="the drum of the sensitivity panel ('' for none)")
    p.add_argument("--no-null", action="store_true", help="leave out the null test")
    p.add_argument("--quick", action="store_true",
                   help="check the pipeline (~20 CPU-minutes): 2 seeds, half a turn (at least 1 s), said in the report")
    p.add_argument("--out", default=str(HERE / "cross_validation"))
    p.add_argument("--runs", help="folder to keep every run in (.npz) and to take them from when there: the report "
                                  "can then be remade without simulating again")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds, args.turns = min(args.seeds, 2), min(args.turns, 0.5)

    import numpy as np
    from tqdm import tqdm

    import drumsim
    from drumsim.comparison import Setup, with_contact_values

    argv_shown = sys.argv[1:] if argv is None else argv
    command = "python comparisons/cross_validation.py" + "".join(" " + shlex.quote(a) for a in argv_shown)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fast = {"dt_fraction": args.hertz_dt_fraction}
    seeds = tuple(range(args.seeds))
    null_seeds = tuple(range(args.seeds, 2 * args.seeds))

    plans = {}
    for name in args.scenes:
        scene = drumsim.load_scene(name)
        start, duration = window_plan(scene, args.turns, 1.0 if args.quick else MIN_WINDOW)
        setups = [Setup("hertz", "hertz", fast), Setup("pymunk", "pymunk")]
        if not args.no_null:
            setups.append(Setup("hertz-null", "hertz", fast, seeds=null_seeds))
        if name == args.sensitivity_scene:
            for label, (key, change, text) in CHANGES.items():
                changed = with_contact_values(scene, name=f"{name}, {text}", **{key: change})
                setups.append(Setup(f"hertz {label}", "hertz", fast, changed))
        plans[name] = (scene, start, duration, setups)

    total_runs = sum(len(s) * args.seeds for *_, s in plans.values())
    bar = tqdm(total=total_runs, desc="runs", unit="run", file=sys.stderr, dynamic_ncols=True)
    cost: list[dict] = []  # one row per run: scene, setup, simulated s, CPU s
    clock = [time.process_time()]

    def run_file(scene_name, label, seed) -> Path:
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label)
        return Path(args.runs) / scene_name / f"{safe}_seed{seed}.npz"

    def kept(scene_name, setups):
        """label -> the kept Results of a setup, for the setups whose every seed is kept."""
        if not args.runs:
            return None
        out = {}
        for s in setups:
            files = [run_file(scene_name, s.label, k) for k in (s.seeds or seeds)]
            if all(f.exists() for f in files):
                out[s.label] = [drumsim.load_result(f) for f in files]
        return out

    def on_run(scene_name):
        def hook(label, seed, result):
            reused = False
            if args.runs:
                f = run_file(scene_name, label, seed)
                reused = f.exists()
                if not reused:
                    f.parent.mkdir(parents=True, exist_ok=True)
                    result.save(f)
            now = time.process_time()
            # a kept run costs only its reading now: its simulation's cost is its recorded wall time
            cpu_run = now - clock[0] + (float(result.meta.get("wall_time", 0.0)) if reused else 0.0)
            cost.append({"scene": scene_name, "setup": label, "seed": seed, "cpu": cpu_run, "reused": reused,
                         "simulated": float(result.times[-1]), "wall": float(result.meta.get("wall_time", math.nan)),
                         "settle_wall": float(result.meta.get("settle_wall_time", 0.0))})
            clock[0] = now
            bar.set_postfix_str(f"{scene_name} {label} seed {seed}")
            bar.update(1)
        return hook

    reports = {}
    t0, c0 = time.perf_counter(), time.process_time()
    for name, (scene, start, duration, setups) in plans.items():
        clock[0] = time.process_time()
        reports[name] = drumsim.compare(scene, setups=setups, seeds=seeds, duration=duration, start=start,
                                        frame_dt=args.frame_dt, out=out / name, command=command,
                                        on_run=on_run(name), results=kept(name, setups))
        tqdm.write(reports[name].summary().splitlines()[-1].replace("verdict   ", f"{name:16s}"), file=sys.stderr)
    bar.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0

    full = estimate_full(cost, plans, args)
    text = render(reports, plans, args, command, wall, cpu, full, cost)
    (out / "report.md").write_text(text)
    (out / "summary.json").write_text(json.dumps(drumsim.comparison.report.clean({
        "command": command, "wall_time": wall, "cpu_time": cpu, "quick": args.quick,
        "estimated_full_cpu_hours": full, "cost": cost,
        "scenes": {name: {"verdicts": rep.verdicts(), "regime_verdict": rep.regime_verdict,
                          "counts": {o: rep.counts(o) for o in rep.labels[1:]},
                          "regimes": rep.regimes} for name, rep in reports.items()},
        "bias": pooled_bias(reports, "pymunk"),
    }), indent=1))
    print(f"report     {out / 'report.md'}  ({wall / 60:.1f} min wall, {cpu / 3600:.2f} CPU-hours; "
          f"the full configuration, {SEEDS_FULL} seeds x {TURNS_FULL:g} turns: ~{full:.1f} CPU-hours)")
    return 0


SEEDS_FULL, TURNS_FULL = 3, 4.0


def estimate_full(cost, plans, args) -> float:
    """CPU-hours of the full configuration (SEEDS_FULL seeds, TURNS_FULL turns, every setup of this
    run), from this run's CPU time per simulated second of each scene and setup (the settling,
    which does not grow with the run, counted once per run; the analysis counted with the run)."""
    import numpy as np

    hours = 0.0
    for name, (scene, start, duration, setups) in plans.items():
        _, full_duration = window_plan(scene, TURNS_FULL)
        for s in setups:
            rows = [r for r in cost if r["scene"] == name and r["setup"] == s.label]
            if not rows:
                continue
            per_run = []
            for r in rows:
                settle = r["cpu"] * r["settle_wall"] / r["wall"] if r["wall"] > 0 else 0.0
                rate = (r["cpu"] - settle) / r["simulated"]
                per_run.append(settle + rate * full_duration)
            hours += float(np.mean(per_run)) * SEEDS_FULL / 3600
    return hours


def pooled_bias(reports, other: str) -> dict[str, dict]:
    """Per quantity, the signed difference ``other`` - hertz relative to the reference mean, pooled
    over the scenes by inverse-variance weights (the fixed-effect mean of a meta-analysis), with the
    scenes it comes from and how many of them have the pooled sign."""
    import numpy as np

    out = {}
    names = [c.name for c in next(iter(reports.values())).comparisons if c.other == other]
    for name in names:
        rel, se, scenes, bands = [], [], [], []
        for scene, rep in reports.items():
            try:
                c = rep.comparison(name, other)
            except KeyError:
                continue
            ref = c.mean.get(c.reference)
            if (not c.applicable or name == "regime" or not isinstance(ref, float) or not math.isfinite(ref)
                    or ref == 0 or not math.isfinite(c.difference) or not math.isfinite(c.standard_error)):
                continue
            rel.append(c.difference / abs(ref))
            se.append(max(c.standard_error / abs(ref), 1e-12))
            scenes.append(scene)
            bands.append(c.tolerance / abs(ref) if math.isfinite(c.tolerance) else math.nan)
        if not rel:
            continue
        rel, se = np.array(rel), np.array(se)
        w = 1 / se ** 2
        mean = float(np.sum(w * rel) / np.sum(w))
        err = float(1 / math.sqrt(np.sum(w)))
        same_sign = int(np.sum(np.sign(rel) == np.sign(mean)))
        band = float(np.nanmedian(bands)) if np.isfinite(bands).any() else math.nan
        out[name] = {"relative": mean, "se": err, "scenes": scenes, "same_sign": same_sign,
                     "per_scene": dict(zip(scenes, rel.tolist())), "relative_band": band,
                     "systematic": bool(abs(mean) > 2 * err and same_sign >= 0.75 * len(rel) and len(rel) >= 3),
                     "beyond_band": bool(math.isfinite(band) and abs(mean) > band)}
    return out


def render(reports, plans, args, command, wall, cpu, full, cost) -> str:
    import numpy as np

    from drumsim.comparison.report import _fmt

    names = list(reports)
    first = reports[names[0]]
    quantities = [c for c in first.comparisons if c.other == "pymunk"]
    short = {"good enough": "ok", "not good enough": "**NO**", "undetermined": "?"}
    lines = ["# Cross-validation of the bundled drum scenes", "", "Made by:", "", "```", command, "```", ""]
    if args.quick:
        lines += ["**Quick run** (`--quick`): 2 seeds and half a turn per window, to check the pipeline; most "
                  "verdicts are undetermined at this length. The committed report is made without `--quick`.", ""]
    reused = sum(r["reused"] for r in cost)
    runs_cpu = sum(r["cpu"] for r in cost)
    made = (f"{runs_cpu / 3600:.2f} CPU-hours for the {len(cost)} runs"
            + (f" ({reused} of them kept from an earlier invocation, counted at their recorded wall time; this "
               f"invocation took {wall / 60:.1f} min of wall time, {cpu / 3600:.2f} CPU-hours)" if reused else
               f", {wall / 60:.1f} min of wall time"))
    lines += [f"`pymunk` against the reference `hertz` (dt_fraction {args.hertz_dt_fraction}): {args.seeds} seed(s) "
              f"per setup, windows of {args.turns:g} drum turns (at least "
              f"{1.0 if args.quick else MIN_WINDOW:g} s) after the start-up; {made}. The full configuration, "
              f"{SEEDS_FULL} seeds x {TURNS_FULL:g} turns, is estimated at {full:.1f} CPU-hours from this run's "
              "cost per simulated second. Granular flow "
              "is chaotic, so only statistics are compared. Each quantity's difference carries a standard error "
              "that accounts for the correlation in time and is combined over seeds; **ok** (good enough) means "
              "the 90 % interval of the difference lies inside the band and the run could detect a difference of "
              "the band's size; **NO** (not good enough): the difference exceeds the band by more than 1.96 "
              "standard errors; **?** (undetermined): neither, and each scene's report says what data would "
              "decide it. Bands state their source and never grow with the noise. Method and sources: "
              "`drumsim/comparison/statistics.py`.", "",
              "| scene | Fr | literature expects | steady window | regime `hertz` | regime `pymunk` | "
              "ok / NO / ? (n/a) | null test ok / NO / ? | CPU per run `hertz` / `pymunk` [s] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, rep in reports.items():
        scene, start, duration, _ = plans[name]
        per, unit = period(scene)
        window = duration - start
        c = rep.counts("pymunk")
        null = rep.counts("hertz-null") if "hertz-null" in rep.labels else None
        cpu_runs = {lab: np.mean([r["cpu"] for r in cost if r["scene"] == name and r["setup"] == lab])
                    for lab in ("hertz", "pymunk")}
        lines.append(
            f"| [{name}]({name}/report.md) | {_fmt(rep.froude)} | {' or '.join(rep.froude_expected) or '-'} | "
            f"{start:.3g} s + {window:.3g} s = {window / per:.2g} {unit} | {', '.join(rep.regimes['hertz'])} | "
            f"{', '.join(rep.regimes['pymunk'])} | {c['good enough']} / {c['not good enough']} / {c['undetermined']} "
            f"({c['not applicable']}) | "
            + (f"{null['good enough']} / {null['not good enough']} / {null['undetermined']}" if null else "-")
            + f" | {cpu_runs['hertz']:.0f} / {cpu_runs['pymunk']:.0f} |")
    lines += ["", "## Verdicts, `pymunk` against `hertz`", "",
              "Each cell: the verdict, then the two backends' means over seeds.", "",
              "| quantity [unit] | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for q in quantities:
        cells = []
        for rep in reports.values():
            c = rep.comparison(q.name, "pymunk")
            if not c.applicable:
                cells.append("n/a")
            elif q.name == "regime":
                cells.append(f"{short[c.verdict]} ({c.mean['hertz']} / {c.mean['pymunk']})")
            else:
                cells.append(f"{short[c.verdict]} ({_fmt(c.mean['hertz'])} / {_fmt(c.mean['pymunk'])})")
        lines.append(f"| {q.label} [{q.unit or '-'}] | " + " | ".join(cells) + " |")

    bias = pooled_bias(reports, "pymunk")
    lines += ["", "## Bias of `pymunk` pooled over the scenes", "",
              "The signed difference `pymunk` - `hertz` relative to the `hertz` mean, pooled over the scenes by "
              "inverse-variance weights, ± its standard error; *systematic* when it is more than two standard "
              "errors from 0 with the same sign in at least 3/4 of (and at least 3) scenes; *beyond the band* when "
              "it also exceeds the quantity's band (median over the scenes, relative to the `hertz` mean).", "",
              "| quantity | pooled relative difference | band | scenes with its sign | per scene | |",
              "|---|---|---|---|---|---|"]
    for name, b in bias.items():
        per_scene = ", ".join(f"{s} {100 * v:+.0f} %" for s, v in b["per_scene"].items())
        flag = ("**systematic, beyond the band**" if b["beyond_band"] else "**systematic**, within the band") \
            if b["systematic"] else ""
        band = f"{100 * b['relative_band']:.3g} %" if math.isfinite(b["relative_band"]) else "-"
        lines.append(f"| {name} | {100 * b['relative']:+.1f} % ± {100 * b['se']:.1f} % | {band} | {b['same_sign']} of "
                     f"{len(b['scenes'])} | {per_scene} | {flag} |")

    if not args.no_null:
        lines += ["", "## Null test: `hertz` against `hertz` on other seeds", "",
                  "Nothing may come out not good enough; a NO here would mean the errors are too small.", "",
                  "| scene | ok | NO | ? | quantities NO |", "|---|---|---|---|---|"]
        for name, rep in reports.items():
            c = rep.counts("hertz-null")
            bad = [x.name for x in rep.comparisons if x.other == "hertz-null" and x.verdict == "not good enough"]
            lines.append(f"| {name} | {c['good enough']} | {c['not good enough']} | {c['undetermined']} | "
                         f"{', '.join(bad) or '-'} |")

    sens = args.sensitivity_scene
    if sens and sens in reports:
        rep = reports[sens]
        labels = [f"hertz {k}" for k in CHANGES]
        lines += ["", f"## Sensitivity panel: `hertz` in `{sens}` with one contact value changed", "",
                  "Each cell: the verdict against unchanged `hertz`, then the difference in band widths. A quantity "
                  "*detects* a change when it comes out not good enough.", "",
                  "| quantity | " + " | ".join(f"{CHANGES[k][2]} (`{lab}`)" for k, lab in zip(CHANGES, labels)) + " |",
                  "|---|" + "---|" * len(labels)]
        detects_nothing = []
        for q in quantities:
            cells, any_detect = [], False
            for lab in labels:
                c = rep.comparison(q.name, lab)
                if not c.applicable:
                    cells.append("n/a")
                    continue
                any_detect |= c.verdict == "not good enough"
                ratio = c.difference / c.tolerance if (math.isfinite(c.difference) and math.isfinite(c.tolerance)
                                                       and c.tolerance > 0) else math.nan
                cells.append(short[c.verdict] + (f" ({ratio:+.2g})" if math.isfinite(ratio) else ""))
            if all(x == "n/a" for x in cells):
                continue
            if not any_detect:
                detects_nothing.append(q.name)
            lines.append(f"| {q.label} | " + " | ".join(cells) + " |")
        lines += ["", "Detect none of the changes at this run length: " + (", ".join(detects_nothing) or "-") + "."]
    lines += [""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
