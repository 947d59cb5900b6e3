"""Magnetisable balls in external fields (effect 'magnetic', drumsim.effects.magnetic) against
analytic results, on every backend.

The scenes list the effects the bundled magnetic_finishing scene lists (gravity, contact,
friction, rolling, drag, magnetic) so that they share its compiled kernel; their fluid is a vacuum
(density and viscosity 0: no drag, no buoyancy) and gravity is off where it is not wanted.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import drumsim
from drumsim.effects import magnetic as law
from drumsim.errors import SceneError
from drumsim.fields import Fluid, LineMagnet, Magnetics
from drumsim.scene import Ball, Chamber, InitialState, RadiusDistribution, Scene, Species

MAGNETIC = ("gravity", "contact", "friction", "rolling", "drag", "magnetic")
VACUUM = Fluid("vacuum", density=0.0, viscosity=0.0)
MU0 = law.VACUUM_PERMEABILITY


def balls_in_field(positions, magnetics: Magnetics, radius: float = 1e-3, duration: float = 1e-3,
                   chi: float = 3.0) -> Scene:
    return Scene(name="magnetic", chamber=Chamber(shape="open", material="steel"),
                 species=(Species("ball", RadiusDistribution.fixed(radius), "steel", count=0),),
                 initial=InitialState(balls=tuple(Ball("ball", p) for p in positions)), effects=MAGNETIC,
                 fluid=VACUUM, magnetic=dataclasses.replace(magnetics, susceptibility={"ball": chi}),
                 gravity=(0.0, 0.0), duration=duration, frame_dt=duration / 10)


def test_a_ball_in_a_linear_gradient_moves_as_the_formula_says(backend):
    """B = (g y, B0 + g x) (a gradient [[0, g], [g, 0]]): F = kappa G B gives x'' = (kappa g / m) (B0 + g x),
    so from rest at the origin x(t) = (B0 / g) (cosh(w t) - 1), w^2 = kappa g^2 / m; y stays 0. Within
    1e-4 on hertz (velocity Verlet at its step); on pymunk, whose first-order step (taken at
    1/1000 of 1/w) lags by half a step (x_n = a h^2 n (n - 1) / 2 under a constant force), at
    t - h/2 within 1e-3."""
    b0, g = 0.05, 2.0
    mag = Magnetics({}, field=(0.0, b0), gradient=((0.0, g), (g, 0.0)))
    r = 1e-3
    m = 4.0 / 3.0 * math.pi * r ** 3 * drumsim.PRESETS["steel"].density
    w = math.sqrt(law.moment_coefficient(r, 3.0) * g * g / m)
    scene = balls_in_field([(0.0, 0.0)], mag, radius=r, duration=2.0 / w)
    res = drumsim.run(scene, backend=backend, progress=False, dt=1e-3 / w if backend == "pymunk" else None)
    x = res.positions[:, 0]
    lag = 0.0 if backend == "hertz" else 0.5 * res.meta["dt"]
    expected = b0 / g * (np.cosh(w * (res.times - lag)) - 1.0)
    np.testing.assert_allclose(x[1:, 0], expected[1:], rtol=1e-4 if backend == "hertz" else 1e-3)
    assert np.all(np.abs(x[:, 1]) < 1e-12)


@pytest.mark.parametrize("arrangement", ["aligned", "side by side"])
def test_two_induced_dipoles_attract_along_the_field_and_repel_side_by_side(backend, arrangement):
    """Two steel balls 4 radii apart in a uniform field B0 take moments m = kappa B0 each; along the
    field they attract with 6 mu_0 m^2 / (4 pi d^4), side by side they repel with 3 mu_0 m^2 /
    (4 pi d^4): the velocity each gains over a run in which d changes by < 1e-3 (the force by < 0.4 %)
    is F t / m within 1 %."""
    r, b0 = 1e-3, 0.1
    d = 4 * r
    field = (b0, 0.0)
    along = arrangement == "aligned"
    pos = [(-d / 2, 0.0), (d / 2, 0.0)] if along else [(0.0, -d / 2), (0.0, d / 2)]
    scene = balls_in_field(pos, Magnetics({}, field=field, dipoles=True, cutoff=10 * r), radius=r, duration=2e-4)
    res = drumsim.run(scene, backend=backend, progress=False)
    moment = law.moment_coefficient(r, 3.0) * b0
    force = (6.0 if along else 3.0) * MU0 * moment ** 2 / (4.0 * math.pi * d ** 4)
    m, t = res.masses[0], res.times[-1]
    v = res.velocities[-1]
    axis = 0 if along else 1
    sign = 1.0 if along else -1.0  # ball 0 sits at the negative end: attraction moves it towards +
    assert abs(res.positions[-1, 1, axis] - res.positions[-1, 0, axis] - d) < 1e-3 * d
    assert v[0, axis] == pytest.approx(sign * force * t / m, rel=0.01)
    assert v[1, axis] == pytest.approx(-sign * force * t / m, rel=0.01)
    assert np.allclose(v[:, 1 - axis], 0.0, atol=1e-12)


def test_line_magnet_field_is_a_free_space_field():
    """A line magnet's gradient is the derivative of its field (central differences, to 1e-7),
    divergence- and curl-free, and its field on its axis is mu_0 m / (2 pi d^2)."""
    mx, my = 80.0, -30.0
    for p in ((0.03, 0.01), (-0.02, 0.05), (0.0, -0.04)):
        bx, by, gxx, gxy, gyy = law.line_magnet_field(*p, mx, my)
        h = 1e-8
        num = np.array([[(law.line_magnet_field(p[0] + h, p[1], mx, my)[c] - law.line_magnet_field(p[0] - h, p[1], mx, my)[c]) / (2 * h),
                         (law.line_magnet_field(p[0], p[1] + h, mx, my)[c] - law.line_magnet_field(p[0], p[1] - h, mx, my)[c]) / (2 * h)]
                        for c in (0, 1)])
        np.testing.assert_allclose(num, [[gxx, gxy], [gxy, gyy]], rtol=1e-6, atol=1e-7 * abs(gxx))
    d = 0.05
    bx, by, gxx, _, gyy = law.line_magnet_field(d, 0.0, 100.0, 0.0)
    assert bx == pytest.approx(MU0 * 100.0 / (2 * math.pi * d * d)) and by == 0.0 and gxx + gyy == pytest.approx(0.0)


def test_field_turning_with_the_chamber_and_on_its_own():
    """The force in a field that turns with the chamber (angle theta) and at omega on top is the
    lab force of the unturned field, turned: F(x) = R F0(R^-1 x), R the rotation by theta + omega t."""
    from drumsim.backends import field_kernels as fk
    from drumsim.backends.hertz_kernels import Balls, Pose
    from drumsim.initial import initial_balls, scene_geometry

    mag = Magnetics({"ball": 3.0}, field=(0.02, 0.01), gradient=((1.0, 0.5), (0.5, -1.0)),
                    magnets=(LineMagnet((0.0, -0.08), (0.0, 50.0)),), dipoles=True)
    x = np.array([[0.01, 0.02], [-0.015, 0.005], [0.02, -0.01]])
    theta, omega, t = 0.7, 3.0, 0.1
    turn = theta + omega * t
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s], [s, c]])

    def forces(frame, om, angle, pos):
        scene = balls_in_field([tuple(p) for p in pos], dataclasses.replace(mag, frame=frame, omega=om))
        balls = initial_balls(scene, 0)
        b = Balls(pos.copy(), np.zeros_like(pos), np.zeros(3), np.zeros(3), np.zeros_like(pos), np.zeros(3),
                  balls.radii, balls.masses, balls.inertias, balls.material)
        term = fk.build_terms(scene, balls, (0.0, 0.0), scene_geometry(scene))[2]
        pose = Pose(math.cos(angle), math.sin(angle), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        fk.magnetic_forces(t, b, b.v, pose, term, 0.0)
        return b.acc

    turned = forces("chamber", omega, theta, x)
    still = forces("lab", 0.0, 0.0, x @ rot)  # the same balls in the unturned field's frame
    np.testing.assert_allclose(turned, still @ rot.T, rtol=1e-12, atol=1e-12 * np.abs(still).max())


def test_dipole_cutoff_within_its_bound():
    """Dipole forces with the default cut-off (four diameters) against a cut-off that takes every
    pair: the difference on every ball below the stated bound."""
    from drumsim.backends import field_kernels as fk
    from drumsim.backends.hertz_kernels import Balls, Pose
    from drumsim.initial import initial_balls, scene_geometry

    scene = drumsim.load_scene("magnetic_finishing")
    scene = dataclasses.replace(scene, magnetic=dataclasses.replace(scene.magnetic, magnets=(), field=(0.0, 0.05)))
    balls = initial_balls(scene, 0)
    n = balls.n
    pose = Pose(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = {}
    term0 = fk.build_terms(scene, balls, (0.0, 0.0), scene_geometry(scene))[2]
    for cutoff in (term0.cutoff, 1.0):
        b = Balls(balls.positions.copy(), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros((n, 2)), np.zeros(n),
                  balls.radii, balls.masses, balls.inertias, balls.material)
        fk.magnetic_forces(0.0, b, b.v, pose, term0._replace(cutoff=cutoff), 0.0)
        out[cutoff] = b.acc.copy()
    miss = np.hypot(*(out[1.0] - out[term0.cutoff]).T)
    moment = law.moment_coefficient(float(balls.radii.max()), 3.0) * 0.05
    bound = law.dipole_cutoff_error_bound(moment, float(balls.radii.min()), term0.cutoff)
    assert 0.0 < miss.max() <= bound


def test_magnetic_data_is_validated_and_round_trips():
    base = drumsim.load_scene("magnetic_finishing")
    text = base.to_toml()
    assert "rpm = 120" in text  # kept as written
    assert Scene.from_dict(tomllib.loads(text)) == base
    with pytest.raises(SceneError, match=r"gradient .* must be symmetric \(curl B = 0\) and traceless"):
        Magnetics({}, gradient=((1.0, 0.0), (0.0, 1.0)))
    with pytest.raises(SceneError, match=r"susceptibility of 'pins' 1000.0 must be in \[-1.5, 3\].*sphere_susceptibility"):
        Magnetics({"pins": 1000.0})
    with pytest.raises(SceneError, match=r"magnets\[0\]: position \[0.0, 0.01\] m .* inside the chamber"):
        dataclasses.replace(base, magnetic=dataclasses.replace(base.magnetic, magnets=(LineMagnet((0.0, 0.01), (1.0, 0.0)),)))
    with pytest.raises(SceneError, match=r"frame 'turret' is unknown \(allowed: lab, chamber\)"):
        Magnetics({}, frame="turret")
    assert law.sphere_susceptibility(1e9) == pytest.approx(3.0) and law.sphere_susceptibility(1e-3) == pytest.approx(1e-3, rel=1e-3)
