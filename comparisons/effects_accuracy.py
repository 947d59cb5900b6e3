"""The analytic tests of the drag, electrostatic and magnetic effects, with the errors they measure.

    python comparisons/effects_accuracy.py

Runs the cases of tests/test_effects_drag.py, test_effects_electrostatic.py and
test_effects_magnetic.py (their scenes, imported from them) on both backends and prints, per case,
the largest relative error against the analytic result and the tolerance the test allows. The
tests assert; this prints the figures they assert on.
"""
from __future__ import annotations

import math
import sys

import _checkout  # noqa: F401,I001  (this checkout's drumsim, not an installed one)
import numpy as np

sys.path.insert(0, str(_checkout.ROOT / "tests"))

import drumsim  # noqa: E402
import test_effects_drag as td  # noqa: E402
import test_effects_electrostatic as te  # noqa: E402
import test_effects_magnetic as tm  # noqa: E402
from drumsim.effects import drag as law  # noqa: E402
from drumsim.effects import electrostatic as el  # noqa: E402
from drumsim.effects import magnetic as mg  # noqa: E402
from drumsim.fields import Drag, Fluid, Magnetics  # noqa: E402

G = td.G
CUTOFF = te.CUTOFF


def settling(backend):
    out = []
    r = 5e-4
    res = td.run(td.lone_ball(td.GLYCEROL, r, "glass", duration=2e-3), backend)
    stokes = 2.0 * (2500.0 - td.GLYCEROL.density) * G * r * r / (9.0 * td.GLYCEROL.viscosity)
    out.append(("terminal speed, Stokes regime (Re 4e-4, Schiller-Naumann) vs Stokes' law",
                -res.velocities[-1, 0, 1] / stokes - 1, 0.01))
    res = td.run(td.lone_ball(td.GLYCEROL, r, "glass", duration=2e-3, drag=Drag(law="stokes", lubrication=True)),
                 backend)
    out.append(("terminal speed, law 'stokes' vs Stokes' law", -res.velocities[-1, 0, 1] / stokes - 1, 0.01))
    mix = Fluid("water-glycerol", density=1150.0, viscosity=8.5e-3)
    res = td.run(td.lone_ball(mix, 1e-3, duration=0.3, frame_dt=0.03), backend)
    v_t = law.terminal_velocity(1e-3, 7800.0, mix.density, mix.viscosity, G, law.SCHILLER_NAUMANN)
    out.append(("terminal speed at Re 101 vs Schiller-Naumann's balance", -res.velocities[-1, 0, 1] / v_t - 1, 0.01))
    neutral = drumsim.Material("floater", density=998.2, youngs_modulus=3e9, poisson_ratio=0.35, restitution=0.5,
                               friction=0.3)
    res = td.run(td.lone_ball(td.FLUIDS["water"], 0.003, neutral, duration=0.05), backend)
    out.append(("buoyancy at equal densities: largest speed [m/s] after 0.05 s", float(np.abs(res.velocities).max()),
                1e-12))
    return out


def coulomb(backend):
    q, r0 = 1e-8, 5e-3
    res = drumsim.run(te.two_balls(q, q, r0 - 2e-3), backend=backend, progress=False,
                      dt=1e-6 if backend == "pymunk" else None)
    sep = np.hypot(*(res.positions[:, 1] - res.positions[:, 0]).T)
    k_qq = te.K_VACUUM * q * q
    energy = res.kinetic_energy_translational + k_qq / sep
    mu = res.masses[0] / 2
    u = sep / r0
    t = math.sqrt(mu * r0 ** 3 / (2 * k_qq)) * (np.sqrt(u * (u - 1)) + np.log(np.sqrt(u) + np.sqrt(u - 1)))
    return [("Coulomb pair: kinetic + k q q / r, largest drift", float(np.max(np.abs(energy / energy[0] - 1))), 1e-3),
            ("Coulomb pair: time at each separation vs analytic (last frame)", float(t[-1] / res.times[-1] - 1), 1e-3)]


def cutoff():
    from drumsim.backends import field_kernels as fk
    from drumsim.backends.hertz_kernels import Balls, Pose
    from drumsim.initial import initial_balls, scene_geometry

    scene = drumsim.load_scene("charged_media")
    balls = initial_balls(scene, seed=1)
    n = balls.n
    pose = Pose(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    k = el.coulomb_constant(scene.fluid.relative_permittivity)
    bound = el.cutoff_error_bound(1e-9, 1e-9, float(balls.radii.min()), 2 * scene.chamber.radius,
                                  CUTOFF, k)
    out = []
    rng = np.random.default_rng(0)
    for label, q in (("like", np.full(n, 1e-9)), ("mixed", rng.choice([-1e-9, 1e-9], n))):
        f = {}
        for c in (0.0, CUTOFF):
            b = Balls(balls.positions.copy(), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros((n, 2)), np.zeros(n),
                      balls.radii, balls.masses, balls.inertias, balls.material)
            fk.electric_forces(b, b.v, pose, fk.build_terms(scene, balls, (0.0, 0.0), scene_geometry(scene))[1]
                               ._replace(q=q, cutoff=c), 0.0)
            f[c] = b.acc.copy()
        miss = np.hypot(*(f[0.0] - f[CUTOFF]).T)
        typical = np.median(np.hypot(*f[0.0].T))
        out.append((f"cut-off {CUTOFF * 1e3:g} mm vs exact, {label} charges: largest miss / bound",
                    float(miss.max() / bound), 1.0))
        out.append((f"   (largest miss / median exact force, {label})", float(miss.max() / typical), math.nan))
    return out


def magnetic(backend):
    b0, g, r = 0.05, 2.0, 1e-3
    m = 4.0 / 3.0 * math.pi * r ** 3 * 7800.0
    w = math.sqrt(mg.moment_coefficient(r, 3.0) * g * g / m)
    res = drumsim.run(tm.balls_in_field([(0.0, 0.0)], Magnetics({}, field=(0.0, b0), gradient=((0.0, g), (g, 0.0))),
                                        radius=r, duration=2.0 / w),
                      backend=backend, progress=False, dt=1e-3 / w if backend == "pymunk" else None)
    lag = 0.0 if backend == "hertz" else 0.5 * res.meta["dt"]
    x = res.positions[1:, 0, 0]
    expected = b0 / g * (np.cosh(w * (res.times[1:] - lag)) - 1.0)
    out = [("ball in a linear gradient: x(t) vs (B0/g)(cosh wt - 1), largest", float(np.max(np.abs(x / expected - 1))),
            1e-4 if backend == "hertz" else 1e-3)]
    for arrangement, factor, sign in (("aligned", 6.0, 1.0), ("side by side", 3.0, -1.0)):
        d, bb = 4 * r, 0.1
        pos = [(-d / 2, 0.0), (d / 2, 0.0)] if factor == 6.0 else [(0.0, -d / 2), (0.0, d / 2)]
        res = drumsim.run(tm.balls_in_field(pos, Magnetics({}, field=(bb, 0.0), dipoles=True, cutoff=10 * r), radius=r,
                                            duration=2e-4), backend=backend, progress=False)
        mom = mg.moment_coefficient(r, 3.0) * bb
        force = factor * mg.VACUUM_PERMEABILITY * mom ** 2 / (4.0 * math.pi * d ** 4)
        axis = 0 if factor == 6.0 else 1
        v = res.velocities[-1, 0, axis]
        out.append((f"induced dipoles {arrangement}: velocity gained vs F t / m", float(v / (sign * force * res.times[-1]
                                                                                          / res.masses[0]) - 1), 0.01))
    return out


def main() -> None:
    rows = []
    for backend in ("hertz", "pymunk"):
        for case in (settling, coulomb, magnetic):
            rows += [(backend, *r) for r in case(backend)]
    rows += [("kernel", *r) for r in cutoff()]
    print("| backend | case | error | tolerance in the test |")
    print("|---|---|---|---|")
    for backend, name, err, tol in rows:
        print(f"| {backend} | {name} | {err:.2e} | {tol:g} |")


if __name__ == "__main__":
    main()
