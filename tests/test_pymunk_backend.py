"""What only the pymunk backend has to get right: its segmented wall, its step, its mapping of
the scene's materials and masses onto pymunk's rules."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import drumsim
from drumsim.backends import get_backend
from drumsim.errors import BackendError, TimeStepError
from drumsim.geometry import to_body_frame
from drumsim.initial import initial_balls, scene_geometry
from drumsim.motion import Motion, Rotation
from drumsim.scene import Ball, InitialState, RadiusDistribution, Species, load_scene

pytest.importorskip("pymunk")

PymunkBackend = get_backend("pymunk")


def build(scene, **kw):
    return PymunkBackend(scene, initial_balls(scene, 0), **kw)


def test_fast_balls_never_tunnel_through_the_segmented_wall():
    """Eight balls thrown outwards at 10 m/s (at wall vertices, chord midpoints and between) in a
    drum at rest bounce ~10 times each in 0.1 s; none ever gets past the wall."""
    base = load_scene("rolling")
    base = replace(base, chamber=replace(base.chamber, lifters=()))  # the smooth segmented wall alone
    R, radius = base.chamber.radius, 0.003

    def thrown(aims):
        # each starts at its own distance from the centre (7 mm apart) so that none overlap at t = 0
        balls = tuple(Ball("media", ((0.01 + 0.007 * k) * math.cos(a), (0.01 + 0.007 * k) * math.sin(a)),
                           (10 * math.cos(a), 10 * math.sin(a)))
                      for k, a in enumerate(aims))
        return replace(base, motion=Motion(),
                       species=(Species("media", RadiusDistribution.fixed(radius), "plastic_media", count=0),),
                       initial=InitialState(balls=balls))

    n_seg = build(thrown([0.0])).n_wall_segments  # the ring has a vertex at angle 0
    scene = thrown([0.0, math.pi / n_seg, 0.5 * math.pi / n_seg, 1.0, 2.0, 3.0, 4.0, 5.5])  # vertex, midpoint, ...
    r = drumsim.run(scene, backend="pymunk", duration=0.1, frame_dt=2e-4, progress=False)
    dist = np.hypot(r.positions[..., 0], r.positions[..., 1])
    # the wall is within half a sagitta (1 % r) of R; pymunk may leave its slop (5 % r) of overlap
    assert dist.max() <= R - radius + 0.06 * radius
    assert r.impact_histogram.count("ball-wall") >= 8 * 5  # contacts begun, fast or slow


def test_fast_lifters_at_froude_16_push_balls_without_tunnelling():
    """Lifters sweeping at 4 m/s into balls at rest: no ball crosses a (zero-thickness) lifter or
    the wall."""
    base = load_scene("cataracting")
    R = base.chamber.radius
    scene = replace(base, motion=Motion(rotation=Rotation.from_froude(16.0, R)),
                    species=(replace(base.species[0], fill=None, count=60),),
                    initial=replace(base.initial, settle_time=0.02))
    r = drumsim.run(scene, backend="pymunk", duration=0.1, frame_dt=0.005, progress=False)
    geom = scene_geometry(scene)
    for k in range(r.n_frames):
        body = to_body_frame(r.positions[k], r.chamber_angle[k], r.chamber_offset[k])
        assert geom.inside(body).all()
        clearance = np.array([geom.clearance(x, y) for x, y in body])
        # a ball that crossed a lifter would show an overlap near a whole radius; 0.2 r allows the
        # slop and a deep first touch at 4 m/s (0.1 r per step)
        assert np.all(clearance >= 0.8 * r.radii), (k, (clearance / r.radii).min())


def test_drum_segment_count_is_the_smallest_meeting_the_sagitta_rule():
    scene = load_scene("rolling")
    scene = replace(scene, chamber=replace(scene.chamber, lifters=()))  # only the wall's segments
    for frac in (0.01, 0.05):
        b = build(scene, options={"sagitta_fraction": frac})
        R, r_min = scene.chamber.radius, float(b.r.min())

        def sagitta(n):
            cs = math.cos(math.pi / n)
            return 2 * R * cs / (1 + cs) * (1 / cs - 1)

        n = b.n_wall_segments
        assert sagitta(n) <= frac * r_min < sagitta(n - 1)
        assert b.meta()["wall_segments"] == n and b.meta()["wall_sagitta"] == pytest.approx(sagitta(n))
        # the inner faces of the segments (line distance minus thickness) straddle R by s/2
        faces = []
        for shape in b.chamber.shapes:
            a, c = np.array(shape.a), np.array(shape.b)
            mid = 0.5 * (a + c)
            faces.append(np.hypot(*mid) - shape.radius)
        faces = np.array(faces)
        cs = math.cos(math.pi / n)
        assert np.allclose(faces, R - b.wall_deviation, rtol=0, atol=1e-12)
        assert faces.min() / cs - R == pytest.approx(b.wall_deviation, rel=1e-9)


def test_polygon_sides_are_exact():
    scene = load_scene("hexagonal_barrel")
    b = build(scene)
    geom = scene_geometry(scene)
    r_in = scene.chamber.inscribed_radius
    sides = [s for s in b.chamber.shapes if s.radius > 0]
    assert len(sides) == 6
    for shape in sides:
        mid = 0.5 * (np.array(shape.a) + np.array(shape.b))
        assert np.hypot(*mid) - shape.radius == pytest.approx(r_in, abs=1e-12)
    # lifters: zero-thickness segments exactly where the geometry has them
    lifters = [tuple(s.a) + tuple(s.b) for s in b.chamber.shapes if s.radius == 0]
    np.testing.assert_allclose(lifters, geom.segments[6:], atol=1e-15)


def test_balls_are_spheres_not_disks():
    scene = load_scene("hexagonal_barrel")
    balls = initial_balls(scene, 0)
    b = PymunkBackend(scene, balls)
    mass = np.array([body.mass for body in b.bodies])
    moment = np.array([body.moment for body in b.bodies])
    np.testing.assert_allclose(mass, balls.masses, rtol=1e-15)
    np.testing.assert_allclose(moment, 0.4 * balls.masses * balls.radii ** 2, rtol=1e-15)  # not 1/2 m r^2


def test_material_products_give_every_pair_value():
    """Mixed media and parts: the fitted shape values multiply to the scene's pair values, and the
    pairs they cannot give get a pre_solve handler with the exact values."""
    scene = load_scene("hexagonal_barrel")
    b = build(scene)
    mats = {m.name: m for m in scene.materials}
    balls = {scene.species_named(s.name).material for s in scene.species}
    walls = {scene.chamber.material}
    pairs = [((x, "b"), (y, "b")) for x in balls for y in balls if x <= y] + \
            [((x, "b"), (w, "w")) for x in balls for w in walls]
    for (x, kx), (y, ky) in pairs:
        want = scene.pair(mats[x].name, mats[y].name)
        key = f"{x}({kx})-{y}({ky})"
        if key in b.pair_handlers:
            got = b.pair_handlers[key]
            assert got == {"restitution": want.restitution, "friction": want.friction}
        else:
            assert b.elasticity[(kx, _index(scene, x))] * b.elasticity[(ky, _index(scene, y))] == \
                pytest.approx(want.restitution, rel=1e-9)
            assert b.friction[(kx, _index(scene, x))] * b.friction[(ky, _index(scene, y))] == \
                pytest.approx(want.friction, rel=1e-9)
    assert b.pair_handlers  # the arithmetic-mean rule cannot be a product for three materials


def _index(scene, name):
    return [m.name for m in scene.materials].index(name)


@pytest.mark.parametrize("name", ["cascading", "vibrating"])
def test_chamber_work_from_the_momentum_balance_is_the_sum_over_contacts(name):
    """The backend gets the chamber's work and angular impulse from the balls' momentum balance,
    never reading an impulse. Summed instead over every arbiter, at the points where pymunk
    applies each impulse, the same quantities are: J . (wall velocity) and (p - c) x J over the
    ball-wall contacts, plus pymunk's internal couple of each ball-ball contact, which applies J
    at a point on each ball, an overlap apart: (p_a - p_b) x J_a. Both routes agree to round-off
    (rtol 1e-9); the internal couple is checked to be a small part (< 1e-3). A turning drum (work
    by torque) and a shaken one (work by the wall's translation)."""
    import pymunk.batch as batch

    base = load_scene(name)
    motion = Motion(rotation=Rotation(omega=2.0)) if name == "cascading" else base.motion
    scene = replace(base, motion=motion, effects=("gravity", "contact", "friction"),
                    initial=replace(base.initial, settle_time=0.05))
    b = build(scene)
    b.settle(0.05)
    A = batch.ArbiterFields
    fields = A.BODY_A_ID | A.BODY_B_ID | A.TOTAL_IMPULSE | A.POINT_A_1 | A.POINT_B_1
    lay = batch.get_arbiter_layout(fields)
    chamber = b.chamber.id
    wall_work = wall_ang = internal_ang = internal_work = 0.0
    w0, a0 = b._work, b._ang_impulse
    for _ in range(150):
        b.advance(b.time + b.dt)
        buf = batch.Buffer()
        batch.get_space_arbiters(b.space, fields, buf)
        ints = np.frombuffer(buf.int_buf(), dtype=np.uint64).reshape(-1, lay.int_stride)
        floats = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, lay.float_stride)
        c = np.array(b.chamber.position)
        v_c, om = np.array(b.chamber.velocity), b.chamber.angular_velocity
        for row_i, row_f in zip(ints, floats):
            id_a, id_b = int(row_i[lay[A.BODY_A_ID][0]]), int(row_i[lay[A.BODY_B_ID][0]])
            j_a = row_f[lay[A.TOTAL_IMPULSE][0]:][:2]
            p_a, p_b = row_f[lay[A.POINT_A_1][0]:][:2], row_f[lay[A.POINT_B_1][0]:][:2]
            if chamber not in (id_a, id_b):  # the ball-ball couple, seen by the balance as external
                d = p_a - p_b
                couple = -(d[0] * j_a[1] - d[1] * j_a[0])  # on the chamber, as below
                internal_ang += couple
                internal_work -= om * couple
                continue
            j, p = (-j_a, p_b) if id_a == chamber else (j_a, p_a)  # on the ball, at its point
            r = p - c
            wall_work += j @ (v_c + om * np.array([-r[1], r[0]]))
            wall_ang -= r[0] * j[1] - r[1] * j[0]
    assert abs(wall_work) > 0 and abs(wall_ang) > 0
    assert b._work - w0 == pytest.approx(wall_work + internal_work, rel=1e-9)
    assert b._ang_impulse - a0 == pytest.approx(wall_ang + internal_ang, rel=1e-9)
    assert abs(internal_ang) < 1e-3 * abs(wall_ang)


def test_chamber_body_lands_on_the_analytic_pose():
    scene = load_scene("vibrating")
    b = build(scene)
    b.settle(0.01)
    b.advance(0.0137)
    m = scene.motion
    assert b.chamber.angle == pytest.approx(float(m.angle(b.time)), abs=1e-12)
    np.testing.assert_allclose(tuple(b.chamber.position), m.offset(b.time), atol=1e-12)


def test_user_dt_above_the_tunnelling_limit_is_refused():
    scene = load_scene("rolling")
    limit = build(scene).meta()["dt_limit"]
    build(scene, dt=0.99 * limit)
    with pytest.raises(TimeStepError, match=r"tunnelling limit .* backend 'pymunk'.*r_min / v_max"):
        build(scene, dt=1.01 * limit)


@pytest.mark.parametrize("options", [{"iterations": 0}, {"substeps": 1.5}, {"sagitta_fraction": 0.0},
                                     {"solver": "fast"}, {"spatial_hash": 1}])
def test_bad_option_values_are_refused(options):
    with pytest.raises(BackendError, match="out of range"):
        build(load_scene("rolling"), options=options)


def test_knobs_are_recorded_in_meta():
    r = drumsim.run("free_flight", backend="pymunk", duration=0.02, options={"iterations": 30, "substeps": 2},
                    progress=False)
    m = r.meta
    assert m["iterations"] == 30 and m["substeps"] == 2 and m["pymunk_dt"] == pytest.approx(m["dt"] / 2)
    for key in ("collision_slop", "collision_bias", "bias_per_step", "wall_segments", "spatial_hash", "solver",
                "top_speed", "dt_limit", "shape_elasticity", "shape_friction", "pair_handlers"):
        assert key in m


def test_state_restores_a_free_ball_exactly():
    scene = load_scene("free_flight")
    a, b = build(scene), build(scene)
    a.settle(0.0)
    b.settle(0.0)
    a.advance(0.05)
    b.restore(a.state())
    a.advance(0.1)
    b.advance(0.1)
    fa, fb = a.frame(), b.frame()
    assert fa.time == fb.time and np.array_equal(fa.positions, fb.positions)
    assert np.array_equal(fa.velocities, fb.velocities) and np.array_equal(fa.angles, fb.angles)


def test_a_scene_without_contact_pays_for_no_contact_code():
    """Gravity alone: no shapes, no arbiters to read, no kernel; the ball still flies its parabola."""
    scene = replace(load_scene("free_flight"), effects=("gravity",))
    b = build(scene)
    assert b._kern is None and not b.space.shapes
    r = drumsim.run(scene, backend="pymunk", progress=False)
    assert len(r.impacts) == 0 and np.all(r.chamber_work == 0.0)
    v0 = np.array(scene.initial.balls[0].velocity)
    np.testing.assert_allclose(r.velocities[:, 0], v0 + np.outer(r.times, scene.gravity), atol=1e-9)


def test_the_adapters_reads_leave_pymunks_trajectory_bit_identical():
    """A drum at rest without rolling resistance: the adapter only reads pymunk's state and
    arbiters (pymunk.batch) and reduces them, so its balls must follow raw pymunk stepping the
    same space exactly, to the last bit (a read that perturbed the solver would show here)."""
    scene = load_scene("rolling")
    scene = replace(scene, motion=Motion(), effects=tuple(e for e in scene.effects if e != "rolling"))
    b = build(scene)
    raw = b.raw_space()
    for _ in range(300):  # 0.1 s: the bed falls and settles, every ball in contact
        b.advance(b.time + b.dt)
        raw.step(b.meta()["pymunk_dt"])
    mine = b.frame()
    theirs = [body for body in raw.bodies if body.body_type == body.DYNAMIC]
    assert len(b.take_impacts()) > 100  # the kernel did reduce contacts meanwhile
    assert np.array_equal(mine.positions, np.array([body.position for body in theirs]))
    assert np.array_equal(mine.spins, np.array([body.angular_velocity for body in theirs]))


def test_the_kernels_work_arrays_grown_mid_run_change_nothing():
    """The kernel's reused work arrays (pymunk_kernels.new_scratch) started too small and grown on
    the first step give the same run, bit for bit, as ones large enough from the start."""
    from drumsim.backends.pymunk_kernels import new_scratch

    scene = load_scene("rolling")
    a, b = build(scene), build(scene)
    b._scratch = new_scratch(1, len(b._torque), b.n)
    for sim in (a, b):
        sim.settle(0.02)
        sim.advance(0.02)
    fa, fb = a.frame(), b.frame()
    assert len(b._scratch[2]) > 1
    assert np.array_equal(fa.positions, fb.positions) and np.array_equal(fa.spins, fb.spins)
    ia, ib = a.take_impacts(), b.take_impacts()
    assert len(ia) > 0 and np.array_equal(ia.position, ib.position) and np.array_equal(ia.normal_speed, ib.normal_speed)


def assert_the_same_run(a, b):
    """Settle and run both adapters alike; the same balls, chamber work, torques and impacts to
    the last bit. Returns their last frames."""
    for sim in (a, b):
        sim.settle(0.02)
        sim.advance(0.03)
    fa, fb = a.frame(), b.frame()
    for key in ("positions", "velocities", "angles", "spins"):
        assert np.array_equal(getattr(fa, key), getattr(fb, key)), key
    assert fa.chamber_work == fb.chamber_work and np.array_equal(a._torque, b._torque)
    ia, ib = a.take_impacts(), b.take_impacts()
    assert len(ia) > 0 and np.array_equal(ia.position, ib.position) and np.array_equal(ia.normal_speed, ib.normal_speed)
    return fa, fb


@pytest.mark.parametrize("name", ["rolling", "wet_barrel", "free_parts"])
def test_in_place_body_transfers_give_the_run_pymunk_batch_gives(name):
    """The adapter's reads and writes in place in Chipmunk's body structs (pymunk_bodies.DirectBodies)
    against the same through pymunk.batch: the rolling torques (rolling), the drag forces and torques
    (wet_barrel), the parts' angles (free_parts); the same run to the last bit."""
    scene = load_scene(name)
    direct, batch = build(scene), build(scene, options={"body_transfers": "batch"})
    assert direct.transfers.direct and not batch.transfers.direct
    fa, fb = assert_the_same_run(direct, batch)
    assert np.any(direct._torque != 0.0)  # rolling resistance did write torques
    if fa.parts is not None:
        assert np.array_equal(fa.parts.angles, fb.parts.angles)
    assert direct.meta()["body_transfers"].startswith("in place") and batch.meta()["body_transfers"] == "pymunk.batch"


def test_body_transfers_read_and_write_what_pymunks_getters_and_setters_do():
    import pymunk

    from drumsim.backends.pymunk_bodies import BatchBodies, DirectBodies, direct_access_verified

    space = pymunk.Space()
    bodies = [pymunk.Body(1.0 + k, 0.5 + k) for k in range(4)] + [pymunk.Body(body_type=pymunk.Body.KINEMATIC)]
    for k, b in enumerate(bodies):
        b.position, b.velocity, b.angle, b.angular_velocity = (k, -2.0 * k), (0.5 * k, 3.0), 0.1 * k, -k
        space.add(b, pymunk.Circle(b, 0.1))
    assert direct_access_verified(space, bodies)
    names = ("angle", "position", "velocity", "angular_velocity")
    assert np.array_equal(DirectBodies(space, bodies).reader(names)(), BatchBodies(space, bodies).reader(names)())
    torque, force = np.arange(5.0) - 2.0, np.arange(10.0).reshape(5, 2)
    direct = DirectBodies(space, bodies)
    direct.writer("torque", torque)()
    direct.writer("force", force)()
    assert [b.torque for b in bodies] == torque.tolist()
    assert [tuple(b.force) for b in bodies] == [tuple(f) for f in force.tolist()]


def test_in_place_transfers_are_not_used_where_they_are_not_verified(monkeypatch):
    """Another cpBody layout (a wrong offset) or a space that puts bodies to sleep (where waking
    them matters): the probe says no and the adapter falls back to pymunk.batch."""
    import pymunk

    from drumsim.backends import pymunk_bodies

    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    space.add(body)
    assert pymunk_bodies.direct_access_verified(space, [body])
    space.sleep_time_threshold = 0.5
    assert not pymunk_bodies.direct_access_verified(space, [body])
    space.sleep_time_threshold = math.inf
    monkeypatch.setitem(pymunk_bodies.WORD, "torque", 17)
    assert not pymunk_bodies.direct_access_verified(space, [body])
    assert not build(load_scene("rolling")).transfers.direct


def test_body_transfers_option_is_validated():
    with pytest.raises(BackendError, match="body_transfers.*'auto' or 'batch'"):
        build(load_scene("rolling"), options={"body_transfers": "fast"})


@pytest.mark.parametrize("name", ["rolling", "wet_barrel", "cataracting"])
def test_in_place_arbiter_reads_give_the_run_pymunk_batch_gives(name):
    """The adapter's arbiters read in place from Chipmunk's structs (pymunk_arbiters.DirectArbiters)
    against the same through pymunk.batch: with rolling torques from the impulses (rolling), with
    collision handlers for the wet restitution (wet_barrel), without rolling (cataracting, no impulse
    column); the same run to the last bit, and the in-place reader never had to fall back."""
    scene = load_scene(name)
    direct, batch = build(scene), build(scene, options={"arbiter_reads": "batch"})
    assert direct.arbiters.direct and not batch.arbiters.direct
    assert_the_same_run(direct, batch)
    assert direct.arbiters.direct and direct.arbiters.reason == ""
    assert direct.meta()["arbiter_reads"].startswith("in place") and batch.meta()["arbiter_reads"] == "pymunk.batch"


def test_in_place_arbiter_rows_are_pymunk_batchs_and_fall_back_where_they_could_differ(monkeypatch):
    """The probe space (handlers both ways round, a cached arbiter) agrees; rows beyond the reader's
    first capacity are all read; a wrong struct offset is caught by the first read's check against
    pymunk.batch, which then serves every read; a wrong user-data offset, or a field the direct
    reader does not know (the parts' contact points), gives pymunk.batch from the start."""
    import pymunk
    import pymunk.batch

    from drumsim.backends import pymunk_arbiters as pa

    assert pa.probe_agrees()
    space = pymunk.Space()
    space.gravity = (0.0, -9.81)
    space.add(pymunk.Segment(space.static_body, (-50.0, 0.0), (50.0, 0.0), 0.1))
    bodies = []
    for k in range(12):  # a row of touching balls on the floor: 23 arbiters
        b = pymunk.Body(1.0, 0.5)
        b.position = (1.95 * k, 0.95)
        space.add(b, pymunk.Circle(b, 1.0))
        bodies.append(b)
    space.step(0.01)
    A = pymunk.batch.ArbiterFields
    fields = A.BODY_A_ID | A.BODY_B_ID | A.IS_FIRST_CONTACT | A.NORMAL | A.TOTAL_IMPULSE
    ref = pa.BatchArbiters(space, fields).read()
    assert len(ref[0]) == 23
    reader = pa.arbiter_reads(space, bodies, fields)
    assert reader.direct
    reader._grow(4)
    assert pa.same_rows(reader.read(), ref) and reader.direct and len(reader._ai) >= 23

    wrong = pa.DirectArbiters(space, fields)
    wrong._offsets[4] += 8  # the normal read from the wrong word
    assert pa.same_rows(wrong.read(), ref) and not wrong.direct and "differed" in wrong.reason
    assert pa.same_rows(wrong.read(), ref)
    assert not pa.arbiter_reads(space, bodies, fields | A.POINT_A_1).direct
    from drumsim.backends import pymunk_bodies

    monkeypatch.setattr(pymunk_bodies, "USER_DATA_BYTE", pymunk_bodies.USER_DATA_BYTE + 8)
    assert not pa.arbiter_reads(space, bodies, fields).direct


def test_arbiter_reads_option_is_validated():
    with pytest.raises(BackendError, match="arbiter_reads.*'auto' or 'batch'"):
        build(load_scene("rolling"), options={"arbiter_reads": "fast"})
