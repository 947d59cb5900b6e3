"""Do the fidelity presets' settings pass the run's health monitor on the bundled drums?

The accuracy study (comparisons/accuracy_cost.py) was made before the health monitor (issue 17)
refused runs whose overlaps pass 25 % of a radius; this reruns each preset's non-reference settings
(and pymunk at step 0.5 with 2 and 10 iterations, preview's former candidates) on the study's seeds and fresh ones, at the study's
run lengths, and prints ok or the refusal per run.

    python comparisons/preset_health.py                 # ~4 CPU-min
"""
from __future__ import annotations

import warnings

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim
from drumsim.fidelity import FIDELITY, REFERENCE, pymunk_setting

DURATIONS = {"rolling": 3.0, "cataracting": 2.3, "part_in_drum": 2.32}  # s: the study's runs after settling
SEEDS = (0, 1, 100, 101)


def main() -> None:
    settings = {s.label: s for p in FIDELITY.values() for s in p.settings.values() if s != REFERENCE}
    for it in (2, 10):
        settings.setdefault(f"pymunk step 0.5, {it} it", pymunk_setting(0.5, it))
    warnings.simplefilter("ignore")  # pymunk's note that it ignores the contacts' stiffness
    for name, duration in DURATIONS.items():
        scene = drumsim.load_scene(name)
        for s in settings.values():
            for seed in SEEDS:
                try:
                    drumsim.run(s.scene(scene), backend=s.backend, options=s.options, duration=duration, seed=seed,
                                frame_dt=0.02, progress=False)
                    print(f"{name:13s} {s.label:24s} seed {seed:3d}  ok", flush=True)
                except drumsim.DrumsimError as exc:
                    print(f"{name:13s} {s.label:24s} seed {seed:3d}  {type(exc).__name__}: {str(exc)[:160]}", flush=True)


if __name__ == "__main__":
    main()
