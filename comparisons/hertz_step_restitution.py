"""Why hertz's default step stays 0.02 t_c: an isolated impact's restitution error at larger steps.

The accuracy study (comparisons/accuracy_cost.py) shows which bulk quantities of a drum a larger
step keeps; this is the other side of the decision: the worst relative error of the restitution of
one glass ball on a glass wall (the setup of tests/test_hertz_physics.py's restitution test: e 0.3,
0.5, 0.9; 1 and 5 m/s; five phases of the impact against the step grid), at each ``dt_fraction``.
The test allows 1 %, so a default above 0.02 would fail it.

    python comparisons/hertz_step_restitution.py      # a few CPU seconds; writes hertz_step_restitution.txt
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import drumsim

HERE = Path(__file__).resolve().parent
RADIUS = 0.01  # m, the wall_impact scene's glass ball


def worst_error(fraction: float) -> float:
    worst = 0.0
    for e in (0.3, 0.5, 0.9):
        scene = drumsim.load_scene("wall_impact")
        scene = dataclasses.replace(scene, materials=tuple(
            dataclasses.replace(m, restitution=e) if m.name == "glass_elastic" else m for m in scene.materials))
        for speed in (1.0, 5.0):
            for gap in np.linspace(1e-4, 2e-4, 5):
                ball = drumsim.Ball("glass", position=(-RADIUS - gap, 0.0), velocity=(speed, 0.0))
                t = gap / speed + 4e-4
                sc = dataclasses.replace(scene, initial=dataclasses.replace(scene.initial, balls=(ball,)), duration=t,
                                         frame_dt=t)
                r = drumsim.run(sc, progress=False, options={"dt_fraction": fraction,
                                                             "rayleigh_fraction": min(0.5, 10 * fraction)})
                worst = max(worst, abs(-r.velocities[-1, 0, 0] / speed / e - 1))
    return worst


def main() -> None:
    lines = ["dt_fraction  worst |e_measured / e - 1|  (tests/test_hertz_physics.py allows 0.01)"]
    for f in (0.02, 0.05, 0.1, 0.2):
        lines.append(f"{f:11g}  {worst_error(f):.4f}")
    text = "\n".join(lines)
    print(text)
    (HERE / "hertz_step_restitution.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
