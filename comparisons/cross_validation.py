"""Cross-validate the fast backend (pymunk) against the reference (hertz) on the bundled drum scenes.

Writes ``comparisons/cross_validation/report.md`` (the command that made it at the top, then the
verdict of every quantity in every scene), ``summary.json``, and per scene a folder with its own
report.md, report.json and plots (see :func:`drumsim.compare`).

    python comparisons/cross_validation.py                      # the affordable defaults below
    python comparisons/cross_validation.py --seeds 3 --duration 2.0 --hertz-dt-fraction 0.02

Defaults are sized for a 2-core machine (about ten minutes): three seeds, 1 s of simulated time per
run (2 s for the slow rolling drum and for the centrifuging drum's spin-up, see STARTS),
and the hertz step at 5 % of the contact time (its documented fast setting: an isolated impact's
restitution within 2 % of e) instead of 2 %.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)

SCENES = ("rolling", "cascading", "cataracting", "centrifuging", "hexagonal_barrel", "oscillating")
#: simulated seconds per run when --duration is not given
DURATIONS = {"rolling": 2.0, "centrifuging": 2.0}
DEFAULT_DURATION = 1.0
#: start [s] of the steady window where the default (drumsim.metrics.steady_window) is too early:
#: the slow rolling drum's ribbed liner carries the settled bed to ~28 deg by ~1 s, after which it
#: flows steadily; the centrifuging drum throws balls during its 0.5 s spin-up, which land on the
#: wall within ~0.6 s more (both as measured by the classification tests in tests/test_metrics.py).
STARTS = {"rolling": 1.0, "centrifuging": 1.2}
HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=list(SCENES))
    p.add_argument("--backends", nargs="+", default=["hertz", "pymunk"], help="the first is the reference")
    p.add_argument("--seeds", type=int, default=3, help="seeds per backend (0, 1, ...)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: per scene, see DURATIONS)")
    p.add_argument("--hertz-dt-fraction", type=float, default=0.05,
                   help="hertz time step as a fraction of the contact time (backend default 0.02)")
    p.add_argument("--out", default=str(HERE / "cross_validation"))
    args = p.parse_args(argv)

    import numpy as np

    import drumsim

    argv_shown = sys.argv[1:] if argv is None else argv
    command = "python comparisons/cross_validation.py" + "".join(" " + shlex.quote(a) for a in argv_shown)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    options = {"hertz": {"dt_fraction": args.hertz_dt_fraction}}
    reports = {}
    t0 = time.perf_counter()
    for name in args.scenes:
        duration = args.duration or DURATIONS.get(name, DEFAULT_DURATION)
        t = time.perf_counter()
        start = STARTS.get(name) if args.duration is None else None
        rep = drumsim.compare(name, backends=tuple(args.backends), seeds=tuple(range(args.seeds)),
                              duration=duration, out=out / name, options=options, command=command, start=start)
        reports[name] = rep
        print(rep.summary(), flush=True)
        print(f"           ({time.perf_counter() - t:.0f} s)\n", flush=True)
    total = time.perf_counter() - t0

    ref, other = args.backends[0], args.backends[1]
    quantities = [c for c in next(iter(reports.values())).comparisons if c.other == reports[args.scenes[0]].labels[1]]
    lines = ["# Cross-validation of the bundled drum scenes", "", "Made by:", "", "```", command, "```", "",
             f"`{other}` against the reference `{ref}`: {args.seeds} seed(s) per backend, "
             f"hertz dt_fraction {args.hertz_dt_fraction}; {total / 60:.1f} min of wall time in all. "
             "Each cell: the verdict, then the two backends' means over seeds. A quantity is *good enough* "
             "when the difference of the means is within the tolerance: the larger of twice the "
             "seed-to-seed spread and the physical band given in each scene's report. Granular flow is "
             "chaotic, so only statistics are compared, never trajectories.", "",
             "| scene | duration [s] | Fr | literature expects | regime " + f"`{ref}` | regime `{other}` | "
             f"wall time per run `{ref}` / `{other}` [s] |", "|---|---|---|---|---|---|---|"]
    for name, rep in reports.items():
        lines.append(f"| [{name}]({name}/report.md) | {rep.duration:.3g} | {rep.froude:.3g} | "
                     f"{' or '.join(rep.froude_expected) or '-'} | {', '.join(rep.regimes[rep.labels[0]])} | "
                     f"{', '.join(rep.regimes[rep.labels[1]])} | "
                     f"{np.mean([r.wall_time for r in rep.runs[rep.labels[0]]]):.0f} / "
                     f"{np.mean([r.wall_time for r in rep.runs[rep.labels[1]]]):.0f} |")
    lines += ["", "## Verdicts", "", "| quantity [unit] | " + " | ".join(reports) + " |",
              "|---|" + "---|" * len(reports)]
    short = {"good enough": "ok", "not good enough": "**NO**", "undetermined": "n/a"}
    for q in quantities:
        cells = []
        for rep in reports.values():
            c = rep.comparison(q.name, rep.labels[1])
            cells.append(f"{short[c.verdict]} ({_f(c.mean[c.reference])} / {_f(c.mean[c.other])})")
        lines.append(f"| {q.label} [{q.unit or '-'}] | " + " | ".join(cells) + " |")
    regime_cells = ["ok" if "good enough" in r.regime_verdict and "not" not in r.regime_verdict else "**NO**"
                    for r in reports.values()]
    lines.append("| flow regime | " + " | ".join(regime_cells) + " |")
    counts = {name: sum(c.good_enough for c in rep.comparisons if c.other == rep.labels[1])
              for name, rep in reports.items()}
    lines += ["", "Good enough per scene: " + ", ".join(f"{k} {v}/{len(quantities)}" for k, v in counts.items()) + ".",
              ""]
    (out / "report.md").write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps(
        {"command": command, "wall_time": total,
         "scenes": {name: {"verdicts": rep.verdicts(), "regime_verdict": rep.regime_verdict,
                           "regimes": rep.regimes} for name, rep in reports.items()}}, indent=1))
    print(f"report     {out / 'report.md'}  ({total / 60:.1f} min)")
    return 0


def _f(x: float) -> str:
    from drumsim.comparison import _fmt

    return _fmt(x)


if __name__ == "__main__":
    sys.exit(main())
