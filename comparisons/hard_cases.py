"""The hard cases of issue 17 on each backend: largest overlap, energy-budget error, wall time.

    python comparisons/hard_cases.py                 # every case (the slow ones too), both backends
    python comparisons/hard_cases.py --quick         # only the cases of the default test run
    python comparisons/hard_cases.py --case drum_1m --backend hertz

Each case (drumsim/hard_cases.py: the scene, its reason, its tolerances) either runs healthy — no NaN,
no ball outside the chamber's geometry at any frame, the largest overlap / radius and the energy made
from nothing / the energy scale within the case's tolerances — or stops loudly / warns with a message
that says what helps, as the case expects. Prints a markdown table; the wall time is of the whole
run (placement, settling and the first compilation in this process included), measured on whatever
machine runs it: compare rows of one run only.
"""
from __future__ import annotations

import argparse
import os
import sys

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)

from drumsim.hard_cases import HARD_CASES, run_hard_case, table  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="only the cases of the default test run")
    ap.add_argument("--case", action="append", help="a case by name (repeatable)")
    ap.add_argument("--backend", action="append", help="hertz and/or pymunk (default both)")
    args = ap.parse_args()
    cases = [c for c in HARD_CASES if (not args.quick or not c.slow) and (not args.case or c.name in args.case)]
    results = []
    try:
        for case in cases:
            for backend in args.backend or ("hertz", "pymunk"):
                res = run_hard_case(case, backend)
                results.append(res)
                print(f"{case.name:22s} {backend:7s} {res.outcome[:70]:70s} overlap {res.max_overlap:.3g} "
                      f"energy {res.energy_error:.3g} {res.wall_time:.1f} s", file=sys.stderr, flush=True)
                if res.message:
                    print(f"    {res.message[:400]}", file=sys.stderr, flush=True)
    finally:  # a case that fails to build or is interrupted keeps the table of those before it
        print(table(results))
        print(f"\nload average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} CPUs")
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
