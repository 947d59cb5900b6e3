"""The contract every backend meets, one body of tests run on each (the ``backend`` fixture).

Runs are kept short (a few hundred steps of the pymunk backend, ~0.1 s of simulated time); the
physics checks compare with analytic results (free flight, rest, restitution, rolling on an
incline) or with conservation laws (energy against the chamber's work).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import drumsim
from drumsim.backends import check_scene, get_backend
from drumsim.errors import BackendError, TimeStepError
from drumsim.geometry import WALL, to_body_frame
from drumsim.initial import initial_balls, scene_geometry
from drumsim.motion import Motion
from drumsim.scene import Ball, InitialState, RadiusDistribution, Species, bundled_scenes, load_scene

DRUM_SCENES = [s for s in bundled_scenes() if load_scene(s).chamber.shape != "open"]


def short(scene, settle: float = 0.05):
    """The scene with a short settle, so that a contract run costs little."""
    return replace(scene, initial=replace(scene.initial, settle_time=settle))


def energy_scale(result) -> float:
    """M g R [J]: the bed's potential-energy scale, for tolerances on energy."""
    g = math.hypot(*result.scene.gravity)
    return float(result.masses.sum()) * g * result.scene.chamber.radius


# ---------------------------------------------------------------------------------------------
# Every bundled drum scene runs, stays in its chamber, and balances its energy


@pytest.mark.parametrize("name", DRUM_SCENES)
def test_drum_scene_runs(backend, name):
    scene = short(load_scene(name))
    r = drumsim.run(scene, backend=backend, duration=0.1, frame_dt=0.02, progress=False)
    n, f = r.n_balls, r.n_frames
    assert n == scene.n_balls and f == 6
    # declared shapes and dtypes
    for field, shape in (("times", (f,)), ("positions", (f, n, 2)), ("velocities", (f, n, 2)), ("angles", (f, n)),
                         ("spins", (f, n)), ("radii", (n,)), ("masses", (n,)), ("inertias", (n,)),
                         ("chamber_angle", (f,)), ("chamber_offset", (f, 2)), ("chamber_angular_velocity", (f,)),
                         ("chamber_velocity", (f, 2)), ("kinetic_energy_translational", (f,)),
                         ("kinetic_energy_rotational", (f,)), ("potential_energy", (f,)), ("elastic_energy", (f,)),
                         ("chamber_work", (f,)), ("dissipated_energy", (f,)), ("chamber_torque", (f,))):
        arr = getattr(r, field)
        assert arr.shape == shape, field
        assert arr.dtype == np.float64, field
        assert np.all(np.isfinite(arr)), f"{field} has NaN or inf"
    assert r.species.shape == (n,) and r.species.dtype.kind == "i"
    np.testing.assert_allclose(r.times, 0.02 * np.arange(f), atol=r.meta["dt"])
    im = r.impacts
    m = len(im)
    assert im.time.shape == (m,) and im.position.shape == (m, 2) and im.normal_speed.shape == (m,)
    assert all(getattr(im, k).dtype == np.int64 for k in ("i", "j", "kind"))
    assert m > 0  # a turning bed always has contacts begin
    assert set(np.unique(im.kind)) <= {0, 1, 2}
    assert np.all(im.normal_speed >= 0) and np.all(np.isfinite(im.position))
    assert np.all((im.time >= 0) & (im.time <= r.times[-1] + r.meta["dt"]))
    geom = scene_geometry(scene)
    assert np.all((im.i >= 0) & (im.i < n))
    assert np.all(im.j[im.kind == 0] < n) and np.all(im.j[im.kind == 0] != im.i[im.kind == 0])
    assert np.all((im.j[im.kind > 0] >= 0) & (im.j[im.kind > 0] < geom.n_surfaces))
    assert np.array_equal(im.kind[im.kind > 0], geom.surface_class[im.j[im.kind > 0]])
    # no ball ever leaves the chamber
    for k in range(f):
        body = to_body_frame(r.positions[k], r.chamber_angle[k], r.chamber_offset[k])
        assert geom.inside(body).all(), f"frame {k}: balls {np.flatnonzero(~geom.inside(body))} left the chamber"
    # the chamber follows the scene's motion
    np.testing.assert_allclose(r.chamber_angle, scene.motion.angle(r.times), atol=1e-9)
    # energy: over every interval the balls gain at most what the chamber put in (dissipation only
    # grows). 1e-5 M g R is about the elastic energy a settled bed stores in Hertz contacts
    # (M g delta, delta / R ~ 2e-5 here), the scale of Verlet's energy error; pymunk stores none
    assert np.all(np.diff(r.dissipated_energy) >= -1e-5 * energy_scale(r)), np.diff(r.dissipated_energy)


def test_static_chamber_energy_does_not_grow(backend):
    """A settled bed in a chamber at rest: no work in, so the total energy cannot rise."""
    scene = short(replace(load_scene("rolling"), motion=Motion()), settle=0.3)
    r = drumsim.run(scene, backend=backend, duration=0.1, frame_dt=0.01, progress=False)
    assert np.all(r.chamber_work == 0.0)
    # the same 1e-5 M g R as above (the elastic energy of the bed's contacts): no work in, no rise
    assert np.all(np.diff(r.total_energy) <= 1e-5 * energy_scale(r)), np.diff(r.total_energy)


def test_equal_seeds_give_identical_results(backend):
    scene = short(load_scene("cascading"), settle=0.02)
    a, b = (drumsim.run(scene, backend=backend, duration=0.02, frame_dt=0.01, seed=3, progress=False)
            for _ in range(2))
    for field in ("positions", "velocities", "angles", "spins", "chamber_work", "chamber_torque"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.array_equal(a.impacts.time, b.impacts.time) and np.array_equal(a.impacts.j, b.impacts.j)
    c = drumsim.run(scene, backend=backend, duration=0.02, frame_dt=0.01, seed=4, progress=False)
    assert not np.array_equal(a.positions, c.positions)


# ---------------------------------------------------------------------------------------------
# Refusals


def test_unsupported_effect_is_refused_naming_the_alternative(backend):
    cls = get_backend(backend)
    limited = type("Limited", (cls,), {"name": "limited", "supported_effects": frozenset({"gravity", "contact"})})
    with pytest.raises(BackendError, match=r"cannot simulate 'friction', 'rolling'.*use backend="):
        check_scene(load_scene("rolling"), limited)


def test_unknown_and_bad_options_are_refused(backend):
    with pytest.raises(BackendError, match="unknown option.*nonsense"):
        drumsim.run("free_flight", backend=backend, options={"nonsense": 1}, progress=False)


def test_too_large_time_step_is_refused(backend):
    with pytest.raises(TimeStepError, match="dt 0.01 s is above"):
        drumsim.run(short(load_scene("rolling")), backend=backend, dt=0.01, duration=0.02, progress=False)


# ---------------------------------------------------------------------------------------------
# Physics any correct backend reproduces


def test_free_flight_is_a_parabola(backend):
    scene = load_scene("free_flight")
    r = drumsim.run(scene, backend=backend, progress=False)
    t = r.times
    g = scene.gravity[1]
    x0, v0 = np.array(scene.initial.balls[0].position), np.array(scene.initial.balls[0].velocity)
    expected = x0 + v0 * t[:, None] + 0.5 * np.array([0.0, g]) * t[:, None] ** 2
    # a first-order (symplectic Euler) integrator lags the parabola by g t dt / 2; Verlet is exact
    bound = 0.5 * abs(g) * t * r.meta["dt"] + 1e-9
    assert np.all(np.abs(r.positions[:, 0, 1] - expected[:, 1]) <= bound)
    np.testing.assert_allclose(r.positions[:, 0, 0], expected[:, 0], atol=1e-9)
    np.testing.assert_allclose(r.velocities[:, 0], v0 + np.outer(t, [0.0, g]), atol=1e-9)
    np.testing.assert_allclose(r.angles[:, 0], scene.initial.balls[0].spin * t, atol=1e-9)
    assert len(r.impacts) == 0


def test_ball_rests_on_the_drum_floor(backend):
    base = load_scene("rolling")
    radius, R = 0.003, base.chamber.radius
    start = -R + radius + 1e-4  # dropped from 0.1 mm
    scene = replace(base, motion=Motion(), chamber=replace(base.chamber, lifters=()),  # a smooth floor
                    species=(Species("media", RadiusDistribution.fixed(radius), "plastic_media", count=0),),
                    initial=InitialState(balls=(Ball("media", (0.0, start)),)))
    r = drumsim.run(scene, backend=backend, duration=0.3, frame_dt=0.01, progress=False)
    y = r.positions[:, 0, 1]
    # 6 % of r: pymunk leaves up to its slop (5 % r) of overlap and its segmented wall is within
    # 0.5 % r of the circle; Hertz's static overlap (m g / N0)^(2/3) is ~6e-4 r here
    tol = 0.06 * radius
    assert np.all(y <= start + 1e-9) and np.all(y >= -R + radius - tol)
    assert abs(y[-1] - (-R + radius)) <= tol
    assert abs(r.positions[-1, 0, 0]) <= tol
    assert np.hypot(*r.velocities[-1, 0]) < 1e-3  # at rest after 0.3 s of damped bounces


def test_a_ball_sliding_on_the_drum_wall_makes_no_impacts(backend):
    """A frictionless ball released 10 degrees up the wall of a drum at rest slides to and fro
    across the bottom, pressed on by its weight: after it first touches, it makes no impact on
    the drum's circle. Allowed: contact records slower than 1 % of its top speed. pymunk's wall is
    ~130 segments, and the ball hops over each joint, a kink of 2 pi / n = 2.8 deg, within its slop;
    the records of those hops must measure the approach to the circle (< 0.6 % seen), not to the
    facet (5 %) nor count each joint as a new touch."""
    base = load_scene("rolling")
    radius, R, start = 0.003, base.chamber.radius, math.radians(10.0)
    lever = R - radius  # touching the wall
    scene = replace(base, motion=Motion(), chamber=replace(base.chamber, lifters=()), effects=("gravity", "contact"),
                    species=(Species("media", RadiusDistribution.fixed(radius), "plastic_media", count=0),),
                    initial=InitialState(balls=(Ball("media", (lever * math.sin(start), -lever * math.cos(start))),)))
    r = drumsim.run(scene, backend=backend, duration=1.0, frame_dt=0.01, progress=False)
    polar = np.arctan2(r.positions[:, 0, 0], -r.positions[:, 0, 1])
    assert polar.min() < -0.8 * start  # swung across the bottom (and back)
    assert np.all(np.hypot(*r.positions[:, 0].T) > R - radius - 0.06 * radius)  # on the wall throughout
    top_speed = math.sqrt(2 * abs(scene.gravity[1]) * lever * (1 - math.cos(start)))
    imp = r.impacts
    assert len(imp) >= 1 and imp.time[0] < 1e-3 and np.all(imp.kind == WALL)
    assert np.all(imp.normal_speed[1:] < 0.01 * top_speed)


@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_restitution_of_a_wall_impact(backend, e):
    base = load_scene("wall_impact")
    scene = replace(base, materials=tuple(replace(m, restitution=e) if m.name == "glass_elastic" else m
                                          for m in base.materials))
    r = drumsim.run(scene, backend=backend, duration=2e-4, frame_dt=1e-5, progress=False)
    v_in = scene.initial.balls[0].velocity[0]
    measured = -r.velocities[-1, 0, 0] / v_in
    # pymunk: restitution is a velocity target of the one contact (2 %); Hertz: the damping is solved
    # for e to 1e-6 and the rest is the time step (1 %)
    tol = {"hertz": 0.01}.get(backend, 0.02)
    assert abs(measured - e) <= tol * e, measured
    assert abs(r.velocities[-1, 0, 1]) < 1e-9 * v_in  # head-on, frictionless: no sideways kick
    wall = r.impacts.of_kind("ball-wall")
    assert len(wall) >= 1
    assert abs(wall.normal_speed[0] - v_in) <= 0.01 * v_in  # the first touch closes at 10 m/s


def test_sphere_rolls_down_the_incline_at_five_sevenths_g_sin_theta(backend):
    scene = load_scene("incline")
    r = drumsim.run(scene, backend=backend, progress=False)
    w = scene.chamber.walls[0]
    d = np.subtract(w.end, w.start)
    u = d / np.linalg.norm(d)  # downhill
    theta = math.atan2(-d[1], d[0])
    g = math.hypot(*scene.gravity)
    keep = r.times >= 0.05  # after the touch-down transient
    v_along = r.velocities[keep, 0] @ u
    a = np.polyfit(r.times[keep], v_along, 1)[0]
    # no-slip rolling of a solid sphere (I = 2/5 m r^2): a = 5/7 g sin(theta); 1 % for the
    # discretised contact over 50 frames (sliding would give g (sin - mu cos) = 0.61 of it)
    assert a == pytest.approx(5.0 / 7.0 * g * math.sin(theta), rel=0.01)
    radius = r.radii[0]
    # rolling without slip: the contact point is at rest, v + omega r = 0 (2 % of v)
    assert np.all(np.abs(v_along + r.spins[keep, 0] * radius) <= 0.02 * np.abs(v_along) + 1e-4)


def test_initial_balls_are_spheres(backend):
    scene = load_scene("hexagonal_barrel")
    b = initial_balls(scene, 0)
    np.testing.assert_allclose(b.inertias, 0.4 * b.masses * b.radii ** 2)
