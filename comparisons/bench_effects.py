"""What each effect costs the Hertz step, and that an absent one costs nothing.

    python comparisons/bench_effects.py                # N = 2000, 5 interleaved rounds
    python comparisons/bench_effects.py --n 500 --rounds 2 --steps 300   # a quick look

The rolling drum of ``bench_hertz.py`` scaled to N balls is settled once; every variant below then
steps the *same* settled bed (its state restored before each measurement, the charges of the
charged variants put back) for ``--steps`` steps, timed in CPU seconds (``time.process_time``:
the machine is shared), the variants interleaved round by round (A, B, C, ..., A, B, C, ...).
Printed: the median CPU time per step over the rounds with its range, the ratio to gravity +
contact only, and the shares of step time the kernel's own clock gave each effect
(``result.meta['effect_cost']``; every 64th step timed).

Variants: gravity + contact only; that plus each further effect alone (friction, rolling, drag,
electrostatic with a cut-off, electrostatic exact, magnetic); and all of them (electrostatic with
the cut-off). Their data: the media in water turning with the drum (Schiller-Naumann drag,
buoyancy, added mass, rotational drag); every ball charged 1e-10 C, a cut-off of two diameters;
every ball of susceptibility 1 in a field of 0.05 T with a gradient of 1 T/m and induced dipoles
within four diameters.

**An absent effect costs nothing.** "gravity + contact only" is the specialisation the Hertz
kernel compiles when friction, rolling, contact recording, a lubricated restitution, drag,
electrostatic, magnetic forces and the timing clock are all None. The benchmark compares it with a
kernel whose *source* has them removed: ``hertz_kernels.py`` read as text, every ``if X is not
None:`` statement on one of those arguments deleted from its syntax tree (``ast``), written to a
scratch folder as a module of its own and imported (numba compiles it afresh). It checks that the
stripped source mentions none of them any more, that it steps the bed to bit-identical positions,
velocities and spins, and then times the two in interleaved rounds: their ratio of CPU time per
step, median and range, is the cost of the effects' absence.
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import numpy as np

import drumsim  # noqa: E402
from bench_hertz import scaled_scene  # noqa: E402
from drumsim.backends import hertz_kernels  # noqa: E402
from drumsim.backends.hertz import HertzBackend  # noqa: E402
from drumsim.fields import Drag, Electrostatics, FLUIDS, Magnetics  # noqa: E402
from drumsim.initial import initial_balls  # noqa: E402

#: the kernel arguments that are an effect's data or None (hertz_kernels' docstring)
OPTIONAL = ("fric", "mur", "rec", "parts", "lub", "drag", "elec", "magn", "clock")
#: the functions a step runs (hertz_kernels.run_steps and what it calls)
STEP = ("run_steps", "compute_forces", "body_forces", "ball_contacts", "wall_contacts", "contact_force",
        "to_accelerations", "kick_drift", "kick", "drift_trial", "_start", "_lap", "pose_at", "rebuild",
        "needs_rebuild", "body_positions")


def variants(base: drumsim.Scene) -> dict[str, drumsim.Scene]:
    """name -> the scene of each variant (module docstring)."""
    plain = dataclasses.replace(base, effects=("gravity", "contact"))
    water = dataclasses.replace(FLUIDS["water"], moves_with="chamber")
    data = dict(fluid=water, drag=Drag(added_mass=True, rotational=True),
                electrostatic=Electrostatics(charges={"media": 1e-10}, cutoff=4 * base.max_radius),
                magnetic=Magnetics({"media": 1.0}, field=(0.0, 0.05), gradient=((1.0, 0.0), (0.0, -1.0)), dipoles=True))
    out = {"gravity + contact": plain}
    for extra in ("friction", "rolling", "drag", "electrostatic", "magnetic"):
        out[f"+ {extra}"] = dataclasses.replace(plain, effects=plain.effects + (extra,), **data)
    exact = dataclasses.replace(data["electrostatic"], cutoff=None)
    out["+ electrostatic (exact)"] = dataclasses.replace(out["+ electrostatic"], electrostatic=exact)
    out["all (electrostatic cut-off)"] = dataclasses.replace(
        plain, effects=("gravity", "contact", "friction", "rolling", "drag", "electrostatic", "magnetic"), **data)
    return out


def load_copy(folder: Path, name: str, text: str):
    """``text``, hertz_kernels' source (relative imports made absolute), imported as module ``name``
    from ``folder``."""
    path = folder / f"{name}.py"
    path.write_text(text.replace("from .", "from drumsim.backends."))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def stripped_kernels(folder: Path):
    """hertz_kernels with every ``if <optional> is not None:`` statement removed from its source,
    imported as a module of its own (module docstring)."""
    source = Path(hertz_kernels.__file__).read_text()
    tree = ast.parse(source)

    class Strip(ast.NodeTransformer):
        def visit_If(self, node):
            self.generic_visit(node)
            t = node.test
            if (isinstance(t, ast.Compare) and isinstance(t.left, ast.Name) and t.left.id in OPTIONAL
                    and len(t.ops) == 1 and isinstance(t.ops[0], ast.IsNot)
                    and isinstance(t.comparators[0], ast.Constant) and t.comparators[0].value is None):
                return node.orelse or None
            return node

    tree = ast.fix_missing_locations(Strip().visit(tree))
    text = ast.unparse(tree)
    for fn in ast.parse(text).body:  # what the step runs only passes them on (None), never reads them
        if isinstance(fn, ast.FunctionDef) and fn.name in STEP:
            for node in ast.walk(fn):
                if isinstance(node, (ast.Attribute, ast.Subscript)) and isinstance(node.value, ast.Name):
                    assert node.value.id not in OPTIONAL, f"{fn.name}: {ast.unparse(node)}"
    return load_copy(folder, "stripped_hertz_kernels", text)


def backend(scene, balls, state):
    sim = HertzBackend(scene, balls)
    charges = sim.q.copy()
    sim.restore(state)
    sim.q[:] = charges  # the settled bed's state, this variant's charges
    return sim, charges


def timed(sim, state, charges, steps: int) -> float:
    """CPU seconds per step of ``steps`` steps from ``state``."""
    sim.restore(state)
    sim.q[:] = charges
    if sim.clock is not None:
        sim.clock[:] = 0
    t_end = sim.time + steps * sim.dt
    c0 = time.process_time()
    sim.advance(t_end)
    c = time.process_time() - c0
    sim.take_impacts()
    return c / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=2000)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=2000, help="steps per measurement")
    p.add_argument("--settle", type=float, default=0.15, help="simulated seconds of settling and turning first")
    args = p.parse_args()
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]

    base = scaled_scene(args.n)
    balls = initial_balls(base, seed=0)
    first = HertzBackend(dataclasses.replace(base, effects=("gravity", "contact")), balls)
    first.settle(args.settle)
    first.advance(0.02)
    state = {k: v.copy() for k, v in first.state().items()}
    scenes = variants(base)
    sims = {name: backend(scene, balls, state) for name, scene in scenes.items()}

    # the source-stripped kernel: same bed, same steps, the same numbers
    folder = Path(tempfile.mkdtemp(prefix="drumsim_stripped_"))
    stripped = stripped_kernels(folder)
    plain_sim, plain_q = sims["gravity + contact"]
    strip_sim, _ = backend(scenes["gravity + contact"], balls, state)
    strip_sim._k = stripped
    bare_sim, _ = backend(scenes["gravity + contact"], balls, state)
    # a control for the stripped copy: the same source unstripped, loaded the same way (a module
    # compiled from another file lays its code out differently, which moves timings by a few %)
    copy_sim, _ = backend(scenes["gravity + contact"], balls, state)
    copy_sim._k = load_copy(folder, "copied_hertz_kernels", Path(hertz_kernels.__file__).read_text())
    bare_sim.clock = strip_sim.clock = copy_sim.clock = None  # the kernel's clock off
    for sim in (plain_sim, bare_sim, copy_sim, strip_sim):  # compile, and step them the same way
        timed(sim, state, plain_q, args.steps)
    same = all(np.array_equal(getattr(sim, f), getattr(strip_sim, f)) for f in ("x", "v", "w", "th")
               for sim in (plain_sim, bare_sim, copy_sim))
    print(f"N = {balls.n}, {args.steps} steps a measurement, {args.rounds} rounds; load average {' '.join(load)}")
    print(f"source-stripped kernel (every 'if X is not None:' on {', '.join(OPTIONAL)} removed; {folder}): "
          f"same positions, velocities, spins after {args.steps} steps: {same}")

    cpu: dict[str, list[float]] = {name: [] for name in sims}
    shares: dict[str, dict] = {}
    for name, (sim, q) in sims.items():  # compile every specialisation before timing
        timed(sim, state, q, min(args.steps, 200))

    absence = {"specialised (as run: the clock times every 64th step)": plain_sim,
               "specialised, clock off": bare_sim, "unstripped copy, clock off": copy_sim,
               "source-stripped": strip_sim}
    absent: dict[str, list[float]] = {name: [] for name in absence}
    for k in range(args.rounds):
        # the absence check: the three side by side, in turn order alternating by round
        for name in (list(absence) if k % 2 == 0 else list(absence)[::-1]):
            absent[name].append(timed(absence[name], state, plain_q, args.steps))
        for name, (sim, q) in sims.items():
            cpu[name].append(timed(sim, state, q, args.steps))
            shares[name] = sim._cost_meta().get("effect_cost", {})
        print(f"round {k + 1}: " + ", ".join(f"{n} {1e6 * c[-1]:.1f}" for n, c in cpu.items()) + " us/step; "
              + ", ".join(f"{n} {1e6 * c[-1]:.1f}" for n, c in absent.items()), flush=True)
    with open("/proc/loadavg") as fh:
        load_after = fh.read().split()[:3]

    ref = statistics.median(cpu["gravity + contact"])
    print()
    print(f"| effects (rolling drum, N = {balls.n}) | CPU us / step, median | range | vs gravity + contact | "
          "shares by the kernel's clock |")
    print("|---|---|---|---|---|")
    for name, cs in cpu.items():
        med = statistics.median(cs)
        share = ", ".join(f"{k} {v:.0%}" for k, v in shares[name].items())
        print(f"| {name} | {1e6 * med:.1f} | {1e6 * min(cs):.1f}-{1e6 * max(cs):.1f} | {med / ref:.3f} | {share} |")
    print()
    print(f"| gravity + contact, N = {balls.n} | CPU us / step, median | range | / source-stripped, median | range |")
    print("|---|---|---|---|---|")
    for name, cs in absent.items():
        rs = [c / s for c, s in zip(cs, absent["source-stripped"])]
        print(f"| {name} | {1e6 * statistics.median(cs):.2f} | {1e6 * min(cs):.2f}-{1e6 * max(cs):.2f} | "
              f"{statistics.median(rs):.3f} | {min(rs):.3f}-{max(rs):.3f} |")
    print(f"load average before {' '.join(load)}, after {' '.join(load_after)}")


if __name__ == "__main__":
    main()
