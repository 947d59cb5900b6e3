"""Finishing intensity on rigid parts, hertz against pymunk: outline maps, per-class impact-energy
percentiles with the events behind each, and verdicts per part and per class.

Runs the scene (default ``free_parts``) on both backends and several seeds (hertz at
``dt_fraction`` 0.05, its documented fast setting, as comparisons/cross_validation.py), keeps the
runs, and writes into ``--out``:

* ``outline_<backend>.png``: each part's outline coloured by the media's sliding power and impact
  energy rate per unit length (seeds pooled), faces and edges apart in the legend;
* ``energy_classes.png``: the impact-energy histograms per class (media-part, part-part, part-wall);
* ``report.md``: per class the p50 / p90 / p99 of the normal and total impact energy with the event
  count behind each; per part the rates; and for each quantity the verdict of pymunk against hertz
  (drumsim.comparison.statistics: seeds as replications, a band per quantity, good enough / not good
  enough / undetermined with the data that would decide it);
* ``parts_<backend>.gif``: seed 0, the parts coloured by their accumulated sliding work.

    python comparisons/part_intensity.py                          # free_parts, 3 seeds, 1 s + 2 s window
    python comparisons/part_intensity.py --seeds 2 --duration 1.5 --runs /tmp/pi_runs
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim)

HERE = Path(__file__).resolve().parent
#: a percentile needs this many events beyond it on its nearer side (as drumsim.comparison.quantities)
MIN_TAIL_EVENTS = 30
BAND = 0.2  # relative: 20 %, as the impact quantities of the cross-validation (process-engineering need)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="free_parts")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--start", type=float, default=1.0, help="start of the steady window [s]")
    p.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (window: start..duration)")
    p.add_argument("--hertz-dt-fraction", type=float, default=0.05)
    p.add_argument("--runs", default=None, help="folder to keep the runs in and take them from")
    p.add_argument("--out", default=str(HERE / "part_intensity"))
    p.add_argument("--no-gif", action="store_true")
    args = p.parse_args(argv)

    import numpy as np

    import drumsim
    from drumsim.comparison import statistics as st
    from drumsim.metrics.parts import part_impact_classes, part_intensity
    from drumsim.plots import plot_part_classes, plot_part_outlines

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = Path(args.runs) if args.runs else out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    command = "python comparisons/part_intensity.py" + "".join(" " + shlex.quote(a) for a in (argv or sys.argv[1:]))
    backends = {"hertz": {"dt_fraction": args.hertz_dt_fraction}, "pymunk": {}}
    results: dict[str, list] = {b: [] for b in backends}
    cpu: dict[str, float] = {b: 0.0 for b in backends}
    for seed in range(args.seeds):
        for b, opt in backends.items():
            f = runs / f"{args.scene}_{b}_seed{seed}.npz"
            if f.exists():
                r = drumsim.load_result(f)
            else:
                t, load0 = time.process_time(), os.getloadavg()[0]
                r = drumsim.run(args.scene, backend=b, duration=args.duration, seed=seed, options=opt, progress=False)
                r.meta["cpu_time"] = time.process_time() - t
                r.meta["load"] = [load0, os.getloadavg()[0]]  # 1-min load average before and after the run
                r.save(f)
            cpu[b] += r.meta.get("cpu_time", math.nan)
            results[b].append(r)
            print(f"{b} seed {seed}: {r.meta.get('cpu_time', math.nan):.0f} CPU s", file=sys.stderr)

    loads = [x for rs in results.values() for r in rs for x in r.meta.get("load", [])]
    try:
        state = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=HERE, capture_output=True,
                               text=True).stdout.strip() or "unknown"
    except OSError:
        state = "unknown"

    start = args.start
    intens = {b: [part_intensity(r, start) for r in rs] for b, rs in results.items()}
    classes = {b: [part_impact_classes(r, start) for r in rs] for b, rs in results.items()}
    names = list(intens["hertz"][0])
    for b in backends:
        plot_part_outlines(results[b], start, path=out / f"outline_{b}.png", title=f"{args.scene}, {b}")
    plot_part_classes({b: results[b] for b in backends}, start, path=out / "energy_classes.png")
    if not args.no_gif:
        for b in backends:
            drumsim.export_gif(results[b][0], out / f"parts_{b}.gif", parts_by="sliding_work", every=2,
                               size=(360, 360))

    lines = [f"# Finishing intensity on the parts of `{args.scene}`: hertz against pymunk", "",
             f"Made by `{command}`. {args.seeds} seeds per backend, window {start:g} s to {args.duration:g} s "
             f"({args.duration - start:g} s simulated per seed), hertz dt_fraction {args.hertz_dt_fraction:g}. "
             f"CPU time: hertz {cpu['hertz']:.0f} s, pymunk {cpu['pymunk']:.0f} s.", "",
             f"Code: commit {state}. Machine: {platform.machine()}, {os.cpu_count()} cores, "
             f"{platform.python_implementation()} {platform.python_version()}; 1-min load average during the runs "
             + (f"{min(loads):.1f} to {max(loads):.1f}." if loads else "not recorded (runs taken from --runs)."), "",
             f"Part contacts are kept from {results['hertz'][0].part_contacts.min_speed:.3g} m/s "
             "(a tenth of sqrt(2 g r)); a percentile is decided only with at least "
             f"{MIN_TAIL_EVENTS} events beyond it on its nearer side. Bands: {BAND:.0%} of the hertz value "
             "(process-engineering need, as the impact quantities of the cross-validation). Verdicts: seeds as "
             "independent replications (drumsim.comparison.statistics.seed_spread, independent_difference, verdict).",
             "", "## Impact energy per class (seeds pooled)", "",
             "| class | backend | events | rate [1/s] | p50 normal [J] | p90 | p99 | p50 total [J] | p90 | p99 |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for cls in ("media-part", "part-part", "part-wall"):
        for b in backends:
            e = np.concatenate([c[cls].energies for c in classes[b]])
            et = np.concatenate([c[cls].total_energies for c in classes[b]])
            rate = np.mean([c[cls].rate for c in classes[b]])
            pct = [f"{np.percentile(x, q):.3g} ({int(len(x) * min(q, 100 - q) / 100)})" if len(x) else "–"
                   for x in (e, et) for q in (50, 90, 99)]
            lines.append(f"| {cls} | {b} | {len(e)} | {rate:.4g} | " + " | ".join(pct) + " |")
    lines += ["", "(in brackets: events beyond the percentile on its nearer side)", ""]

    def seed_values(b, fn):
        return [fn(i, c) for i, c in zip(intens[b], classes[b])]

    quantities = []
    for cls in ("media-part", "part-part", "part-wall"):
        quantities.append((f"{cls} impact rate [1/s]", lambda i, c, cls=cls: c[cls].rate, None))
        quantities.append((f"{cls} impact energy rate [W]", lambda i, c, cls=cls: c[cls].energy_rate, None))
        for q in (50, 90, 99):
            quantities.append((f"{cls} impact energy p{q} [J]",
                               lambda i, c, cls=cls, q=q: c[cls].percentiles[q][0], (cls, q)))
    for name in names:
        for key, label in (("impact_rate", "media impact rate [1/s]"), ("energy_rate", "media impact energy rate [W]"),
                           ("load", "media normal load [N]"), ("sliding_power", "media sliding power [W]")):
            for where in ("faces", "edges"):
                quantities.append((f"{name}: {label}, {where}",
                                   lambda i, c, name=name, key=key, where=where: i[name].totals[key][where], None))
    lines += ["## Verdicts, pymunk against hertz", "",
              "| quantity | hertz | pymunk | difference | SE | detectable | band | verdict | would decide it |",
              "|---|---|---|---|---|---|---|---|---|"]
    counts = {st.GOOD: 0, st.NOT_GOOD: 0, st.UNDETERMINED: 0}
    for label, fn, tail in quantities:
        a = st.seed_spread(seed_values("pymunk", fn))
        h = st.seed_spread(seed_values("hertz", fn))
        diff = st.independent_difference(a, h)
        band = BAND * abs(h.mean)
        v = st.verdict(diff, band)
        verdict, why = v.verdict, v.reason
        if tail is not None:
            cls, q = tail
            n_tail = min(min(sum(len(c[cls].energies) for c in classes[b]) for b in backends) * min(q, 100 - q) / 100,
                         1e300)
            if n_tail < MIN_TAIL_EVENTS:
                verdict = st.UNDETERMINED
                why = f"{n_tail:.0f} events beyond the percentile (needs {MIN_TAIL_EVENTS}): ~{MIN_TAIL_EVENTS / max(n_tail, 0.5):.0f}x the data"
        counts[verdict] += 1
        more = f"~{v.more_data:.2g}x the data" if verdict == st.UNDETERMINED and math.isfinite(v.more_data) else why
        lines.append(f"| {label} | {h.mean:.4g} | {a.mean:.4g} | {diff.mean:+.3g} | {diff.se:.2g} | "
                     f"{v.detectable:.2g} | {band:.2g} | {verdict} | {more if verdict == st.UNDETERMINED else ''} |")
    lines += ["", f"Counts: {counts[st.GOOD]} good enough, {counts[st.NOT_GOOD]} not good enough, "
                  f"{counts[st.UNDETERMINED]} undetermined.", ""]
    lines += ["## Per part, seeds pooled (media-part; per unit length of outline where the cell has a length)", "",
              "| part | backend | events | impact rate faces / edges [1/s] | sliding power faces / edges [W] | "
              "part-part contacts | part-wall contacts | mean spin [rad/s] | mean radius [m] |", "|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        for b in backends:
            xs = [i[name] for i in intens[b]]
            tot = lambda key, where: np.mean([x.totals[key][where] for x in xs])  # noqa: E731
            lines.append(f"| {name} | {b} | {sum(x.events for x in xs)} | {tot('impact_rate', 'faces'):.4g} / "
                         f"{tot('impact_rate', 'edges'):.4g} | {tot('sliding_power', 'faces'):.3g} / "
                         f"{tot('sliding_power', 'edges'):.3g} | {sum(x.part_part['contacts'] for x in xs)} | "
                         f"{sum(x.part_wall['contacts'] for x in xs)} | {np.mean([x.motion['mean_spin'] for x in xs]):.3g} | "
                         f"{np.mean([x.motion['mean_radius'] for x in xs]):.4g} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
