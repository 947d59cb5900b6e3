"""Rigid parts (issue 14): geometry against an independent construction, Hertz on a face and an edge,
rigid-body motion (energy, an incline), sliding work, and the intensity sums."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import drumsim
from drumsim.errors import SceneError
from drumsim.geometry import rounded_polygon_distance
from drumsim.materials import PRESETS
from drumsim.parts import part_outline
from drumsim.scene import Ball, Chamber, FlatWall, InitialState, Part, RadiusDistribution, Scene, Species

W, H, RHO = 0.04, 0.02, 0.004


def _independent_boundary(n_arc: int = 4000, n_line: int = 8000) -> np.ndarray:
    """Points on the rounded rectangle W x H with corner radius RHO, built from its definition
    (four lines and four quarter circles), not from drumsim.parts."""
    pts = []
    hx, hy = W / 2 - RHO, H / 2 - RHO
    for cx, cy, a0 in ((hx, hy, 0.0), (-hx, hy, math.pi / 2), (-hx, -hy, math.pi), (hx, -hy, 1.5 * math.pi)):
        a = a0 + np.linspace(0.0, math.pi / 2, n_arc)
        pts.append(np.stack([cx + RHO * np.cos(a), cy + RHO * np.sin(a)], axis=1))
    t = np.linspace(-1.0, 1.0, n_line)
    pts += [np.stack([hx * t, np.full_like(t, H / 2)], 1), np.stack([hx * t, np.full_like(t, -H / 2)], 1),
            np.stack([np.full_like(t, W / 2), hy * t], 1), np.stack([np.full_like(t, -W / 2), hy * t], 1)]
    return np.concatenate(pts)


def _inside_independent(x, y):
    hx, hy = W / 2 - RHO, H / 2 - RHO
    qx, qy = np.abs(x) - hx, np.abs(y) - hy
    return (np.abs(x) <= W / 2) & (np.abs(y) <= H / 2) & ~((qx > 0) & (qy > 0) & (qx ** 2 + qy ** 2 > RHO ** 2))


def test_distance_normal_curvature_against_an_independent_construction():
    o = part_outline(Part("p", size=(W, H), edge_radius=RHO))
    boundary = _independent_boundary()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.04, 0.04, (300, 2))
    for x, y in pts:
        d, nx, ny, kappa, feature, frac = rounded_polygon_distance(x, y, o.inner, o.rho)
        gaps = np.hypot(boundary[:, 0] - x, boundary[:, 1] - y)
        k = int(np.argmin(gaps))
        sign = -1.0 if _inside_independent(x, y) else 1.0
        assert d == pytest.approx(sign * gaps[k], abs=2e-6)  # the sampling: 1e-5 rad of arc, 5e-6 m of line
        if sign > 0 and gaps[k] > 1e-4:  # outside: the normal points from the nearest boundary point
            q = boundary[k]
            # the samples lie <= 4e-6 m apart: the nearest one's direction is off by up to ~that / gap
            assert np.hypot(nx - (x - q[0]) / gaps[k], ny - (y - q[1]) / gaps[k]) < 1e-5 / gaps[k]
            corner = abs(abs(q[0]) - W / 2) > 1e-9 and abs(abs(q[1]) - H / 2) > 1e-9
            assert kappa == (pytest.approx(1 / RHO) if corner else 0.0)
            assert (feature >= 4) == corner


def test_area_inertia_perimeter_against_a_grid():
    part = Part("p", size=(W, H), edge_radius=RHO)
    o = part_outline(part)
    h = 5e-5
    xs = np.arange(-W / 2, W / 2, h) + h / 2
    ys = np.arange(-H / 2, H / 2, h) + h / 2
    x, y = np.meshgrid(xs, ys)
    inside = _inside_independent(x, y)
    area = inside.sum() * h * h
    polar = ((x ** 2 + y ** 2) * inside).sum() * h * h
    assert o.area == pytest.approx(area, rel=2e-3)  # grid of 5e-5 m: the edge cells, ~1e-3
    assert o.polar_moment == pytest.approx(polar, rel=3e-3)
    assert o.perimeter == pytest.approx(2 * (W + H) - 8 * RHO + 2 * math.pi * RHO, rel=1e-12)
    m, inertia, t = o.mass_properties(7800.0, 0.01)
    assert (m, inertia, t) == (pytest.approx(7800 * o.area * 0.01), pytest.approx(7800 * o.polar_moment * 0.01), 0.01)
    # without a thickness, a round part weighs what a ball of its radius weighs
    r = part_outline(Part("r", shape="round", radius=0.01))
    assert r.mass_properties(7800.0, None)[0] == pytest.approx(4 / 3 * math.pi * 0.01 ** 3 * 7800, rel=1e-12)


def test_bad_parts_are_refused_with_the_field():
    with pytest.raises(SceneError, match="convex"):
        Part("p", shape="polygon", vertices=((0, 0), (0.02, 0), (0.005, 0.005), (0, 0.02)))
    with pytest.raises(SceneError, match="edge_radius"):
        Part("p", size=(0.01, 0.01), edge_radius=0.006)
    with pytest.raises(SceneError, match="mode"):
        Part("p", size=(0.01, 0.01), mode="loose")
    with pytest.raises(SceneError, match="takes size"):
        Part("p", shape="rectangle", radius=0.01)


def _material(name, e=1.0, mu=0.0, youngs=1e8, **kw):
    return dataclasses.replace(PRESETS["steel"], name=name, restitution=e, friction=mu, rolling_friction=0.0,
                               youngs_modulus=youngs, **kw)


def _open_scene(parts, balls=(), walls=(), effects=("gravity", "contact"), mat=None, gravity=(0.0, -9.80665)):
    mat = mat or _material("m")
    return Scene(name="t", chamber=Chamber(shape="open", material=mat.name, walls=tuple(walls)),
                 species=(Species("ball", RadiusDistribution.fixed(0.005), mat.name, count=0),), materials=(mat,),
                 effects=effects, parts=tuple(parts), initial=InitialState(balls=tuple(balls), settle_time=0.0),
                 gravity=gravity, duration=0.01, frame_dt=0.001)


@pytest.mark.parametrize("where", ["face", "edge"])
def test_a_ball_on_a_face_and_on_a_rounded_edge_has_hertz_peak_force(where):
    """Elastic impact of a ball on a fixed part: the largest overlap, hence the peak force
    F = 4/3 E* sqrt(R*) delta^1.5, is Hertz's with R* = r on a face and 1/(1/r + 1/rho) on an edge."""
    from drumsim.backends.hertz import HertzBackend
    from drumsim.effects.contact import effective_radius
    from drumsim.initial import initial_balls

    r, v = 0.005, 0.5
    part = Part("p", size=(W, H), edge_radius=RHO, material="m")
    o = part_outline(part)
    if where == "face":
        start, direction, rstar = np.array([0.0, H / 2 + r + 1e-4]), np.array([0.0, -1.0]), r
    else:
        c = o.inner[2]  # the top-right corner's centre
        u = c / np.linalg.norm(c)
        start, direction, rstar = c + (RHO + r + 1e-4) * u, -u, effective_radius(r, 1.0 / RHO)
    scene = _open_scene([part], [Ball("ball", tuple(start), tuple(v * direction))], gravity=(0.0, 0.0))
    sim = HertzBackend(scene, initial_balls(scene))
    sim.settle(0.0)
    mat = scene.material("m")
    e_star = 1.0 / (2 * (1 - mat.poisson_ratio ** 2) / mat.youngs_modulus)
    m = sim.m[0]
    peak = 0.0
    t = 0.0
    while t < 2e-3:
        t += sim.dt
        sim.advance(t)
        d = rounded_polygon_distance(sim.x[0, 0], sim.x[0, 1], o.inner, o.rho)[0]
        peak = max(peak, r - d)
    delta = (15 * m * v ** 2 / (16 * e_star * math.sqrt(rstar))) ** 0.4  # Hertz, m* = m (a fixed part)
    force = 4 / 3 * e_star * math.sqrt(rstar)
    assert force * peak ** 1.5 == pytest.approx(force * delta ** 1.5, rel=0.01)  # the 1 %
    assert abs(np.hypot(*sim.v[0]) - v) < 1e-3 * v  # e = 1: it rebounds at its speed


def _alone(backend, motion=None):
    mat = _material("elastic")
    part = Part("sq", size=(0.03, 0.02), edge_radius=0.002, material="elastic", mode="free", position=(0.0, 0.02),
                angle=0.3, velocity=(0.3, 0.0), spin=2.0)
    scene = Scene(name="alone", chamber=Chamber(shape="circle", radius=0.1, material="elastic"),
                  species=(Species("media", RadiusDistribution.fixed(0.003), "elastic", count=0),), materials=(mat,),
                  effects=("gravity", "contact"), parts=(part,), initial=InitialState(settle_time=0.0),
                  duration=0.4, frame_dt=0.005)
    if motion is not None:
        scene = dataclasses.replace(scene, motion=motion)
    return drumsim.run(scene, backend=backend, progress=False)


@pytest.mark.parametrize("backend, tol", [("hertz", 2e-3), ("pymunk", 3e-2)])
def test_a_free_part_alone_in_a_drum_conserves_energy(backend, tol):
    """e = 1, mu = 0: kinetic + potential (+ elastic) constant, relative to the largest kinetic
    energy. hertz: velocity Verlet's error, ~1e-4 per impact at dt_fraction 0.02, a few impacts;
    pymunk: its e = 1 is a velocity target with position correction (measured ~0.3 %)."""
    r = _alone(backend)
    ke = r.part_record.energies() - (-np.einsum("fk,k->f", r.part_record.positions[:, 0],
                                                r.part_record.gravity) * r.part_record.masses[0])
    assert len(r.part_contacts.of_kind("part-wall")) >= 3  # it does hit the wall
    e = r.total_energy
    assert np.max(np.abs(e - e[0])) < tol * ke.max()
    assert np.max(np.abs(r.dissipated_energy)) < tol * ke.max()


@pytest.mark.parametrize("backend, tol", [("hertz", 2e-3), ("pymunk", 3e-2)])
def test_the_chamber_work_on_a_free_part_is_its_energy_gain(backend, tol):
    """e = 1, mu = 0 in a shaken drum: the chamber's work on the part is all the energy it gains
    (nothing dissipated); pymunk's work is the momentum balance, the part a dynamic body in it."""
    from drumsim.motion import Motion, Vibration

    r = _alone(backend, Motion(vibrations=(Vibration((0.004, 0.004), 12.0),)))
    assert np.ptp(r.chamber_work) > 0.05 * np.ptp(r.total_energy)  # the chamber does work
    gain = r.total_energy - r.total_energy[0]
    assert np.max(np.abs(r.chamber_work - gain)) < tol * np.max(np.abs(gain))


def _incline(theta_deg, mu, backend, duration=0.15, size=0.02):
    th = math.radians(theta_deg)
    u, n = np.array([math.cos(th), -math.sin(th)]), np.array([math.sin(th), math.cos(th)])
    wall = FlatWall(tuple(-0.5 * u), tuple(0.5 * u))
    mat = _material("m", e=0.1, mu=mu, youngs=1e8)
    centre = (size / 2) * n  # the square rests on its face
    part = Part("sq", size=(size, size), material="m", mode="free", position=tuple(centre), angle=-th)
    scene = dataclasses.replace(_open_scene([part], walls=[wall], effects=("gravity", "contact", "friction"), mat=mat),
                                duration=duration, frame_dt=0.005)
    return drumsim.run(scene, backend=backend, progress=False), u, th


@pytest.mark.parametrize("backend", ["hertz", "pymunk"])
def test_a_square_part_slides_down_an_incline_at_g_sin_minus_mu_cos(backend):
    r, u, th = _incline(30.0, 0.2, backend)
    t = r.times
    s = (r.part_record.positions[:, 0] - r.part_record.positions[0, 0]) @ u
    late = t > 0.03  # after the contact has settled
    a = np.polyfit(t[late], s[late], 2)[0] * 2
    expected = 9.80665 * (math.sin(th) - 0.2 * math.cos(th))
    assert a == pytest.approx(expected, rel=0.02)  # the fit over 0.12 s of frames; settling of the soft contact
    assert np.ptp(r.part_record.angles[:, 0]) < 0.02  # it slides, it does not tip


def test_a_square_part_tips_over_beyond_its_tipping_angle():
    """mu = 1.5 holds it from sliding; a square tips when tan(theta) > 1 (45 deg)."""
    stays, _, _ = _incline(40.0, 1.5, "hertz", duration=0.25)
    tips, _, _ = _incline(50.0, 1.5, "hertz", duration=0.25)
    assert np.ptp(stays.part_record.angles[:, 0]) < 0.01
    assert np.ptp(tips.part_record.angles[:, 0]) > math.pi / 4


@pytest.mark.parametrize("backend", ["hertz", "pymunk"])
def test_a_corner_landing_on_a_ledge_beside_the_centroid_stays_on_top(backend):
    """A plate hangs beside a ledge (a two-sided segment) with one corner over its top and its
    centroid below the ledge's line: the corner lands on the top and the plate slides off its end;
    fixed walls do no work, so its energy never rises (hertz once took the side from the centroid:
    the corner went through the ledge and the plate was thrown at metres a second)."""
    mat = _material("m", e=0.5, mu=0.3, youngs=1e8)
    th = math.pi / 6
    u, n = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    size = (0.03, 0.004)
    corner = np.array([0.0015, 0.0015])  # over the ledge, 1.5 mm above it
    centre = corner - size[0] / 2 * u + size[1] / 2 * n  # (-0.0125, -0.0043): below the ledge's line
    part = Part("plate", size=size, edge_radius=0.0005, material="m", mode="free", position=tuple(centre), angle=th)
    ledge = FlatWall((0.0, 0.0), (0.02, 0.0))
    scene = dataclasses.replace(_open_scene([part], walls=[ledge], effects=("gravity", "contact", "friction"),
                                            mat=mat), duration=0.08, frame_dt=0.002)
    r = drumsim.run(scene, backend=backend, progress=False)
    assert len(r.part_contacts.of_kind("part-wall")) >= 1  # the corner does land on the ledge
    scale = r.part_record.masses[0] * 9.80665 * size[0]  # m g L [J]
    e = r.part_record.energies()  # kinetic + potential: from rest, clear of the ledge, it can only fall
    assert np.max(e - e[0]) < 1e-2 * scale  # no work from fixed walls; 1 %: the soft contact's integration
    a = r.part_record.angles[:, 0]
    ua, na = np.stack([np.cos(a), np.sin(a)], 1), np.stack([-np.sin(a), np.cos(a)], 1)
    c = r.part_record.positions[:, 0] + size[0] / 2 * ua - size[1] / 2 * na  # the nominal corner
    over = (c[:, 0] > 0.0) & (c[:, 0] < 0.02)
    assert over.sum() >= 10  # it slides along the top for ~30 ms (both backends) before falling off its end
    # over the ledge the corner stays on top: a rounded corner resting there puts the nominal one
    # at most (sqrt 2 - 1) rho below the line
    assert c[over, 1].min() > -0.0005


@pytest.mark.parametrize("backend", ["hertz", "pymunk"])
def test_sliding_work_is_normal_force_times_slip_times_time(backend):
    """A frictionless ball pressed on a fixed part's face by its weight slides at constant v:
    the recorded sum F_n |v_t| dt is m g v T (the normal impulse over T is m g T, less the change
    of its vertical momentum, which the damping brings to ~0)."""
    v, r = 0.2, 0.005
    mat = _material("m", e=0.1, mu=0.0, youngs=1e8)
    part = Part("plate", size=(0.2, 0.02), material="m", position=(0.0, 0.0))
    ball = Ball("ball", (-0.08, 0.01 + r), (v, 0.0))
    scene = dataclasses.replace(_open_scene([part], [ball], mat=mat), duration=0.4, frame_dt=0.01)
    res = drumsim.run(scene, backend=backend, progress=False)
    g = 9.80665
    k = res.times > 0.1 + 1e-9  # the frame intervals after the first bounce has died away
    first = np.flatnonzero(k)[0] - 1  # the frame the window's first interval starts at
    work = res.part_record.sliding_work[k, 0].sum()
    T = res.times[-1] - res.times[first]
    vy = res.velocities[:, 0, 1]
    expected = res.masses[0] * v * (g * T + (vy[-1] - vy[first]))
    assert work == pytest.approx(expected, rel=0.005)  # the 0.5 %
    assert np.all(np.abs(res.velocities[k, 0, 0] - v) < 1e-6)  # frictionless: the slip stays v


def test_intensity_sums_and_records_add_up():
    """On a short run of the bundled fixture: per-cell values add up to the totals (faces + edges),
    the per-length values times the cell lengths give back the cells, and the part's impact records
    agree with the impact rows of the ball-part class (two independent paths)."""
    from drumsim.metrics.parts import part_intensity

    res = drumsim.run("part_fixture", backend="pymunk", duration=0.4, progress=False)
    x = part_intensity(res, start=0.1)["fixture"]
    for key in ("impact_rate", "energy_rate", "load", "sliding_power"):
        total = x.totals[key]
        assert total["faces"] + total["edges"] == pytest.approx(total["all"], rel=1e-12)
        assert getattr(x, key).sum() == pytest.approx(total["all"], rel=1e-12)
        per = x.per_length(key)
        ok = np.isfinite(per)
        assert np.allclose(per[ok] * x.cell_length[ok], getattr(x, key)[ok])
    rows = res.part_contacts.of_kind("media-part")
    v = res.impacts.min_speed
    win = (rows.time > x.start) & (rows.time <= x.start + x.duration + 1e-12)
    assert x.impact_rate.sum() * x.duration == pytest.approx(win.sum(), abs=1e-9)
    imp = res.impacts.of_kind("ball-part")
    assert sorted(imp.time[imp.normal_speed >= v]) == sorted(rows.time[rows.normal_speed >= v])
    tally = res.parts.totals()["fixture"]
    assert tally["impacts"] == int((rows.normal_speed >= res.parts.min_speed).sum())


def test_parts_round_trip_through_toml_and_npz(tmp_path):
    scene = drumsim.load_scene("free_parts")
    again = Scene.from_dict(scene.to_dict())
    assert again == scene and len(again.parts) == 3
    res = drumsim.run("rounded_vs_sharp", backend="pymunk", duration=0.05, progress=False)
    back = drumsim.load_result(res.save(tmp_path / "r.npz"))
    assert back.part_record.names == ("rounded", "sharp")
    assert np.array_equal(back.part_record.sliding_work, res.part_record.sliding_work)
    assert len(back.part_contacts) == len(res.part_contacts)
    # placement: no ball starts inside a part
    from drumsim.initial import initial_balls, part_clearance

    balls = initial_balls(scene, seed=3)
    assert np.all(part_clearance(scene, balls.positions) >= balls.radii)
