"""The contract every backend meets, as one public suite (scikit-learn's ``check_estimator``).

A third-party backend checks itself before it registers::

    from drumsim.testing import check_backend
    check_backend(MyBackend)        # raises AssertionError naming every check that failed

Each check is a plain function of a backend (class, or registered name) in :data:`CHECKS`; a
name with a bracket is one member of a family (``drum_scene_runs[rolling]``), so that a test
suite can run each as its own test (``tests/test_contract.py`` does, on every registered
backend). Runs are kept short (a few hundred steps of the pymunk backend, ~0.1 s of simulated
time); the physics checks compare with analytic results (free flight, rest, restitution, rolling
on an incline) or with conservation laws (energy against the chamber's work). Outputs a backend
does not declare (``Backend.provides``) must be NaN, never a made-up 0. Needs numpy only.
"""
from __future__ import annotations

import contextlib
import math
import re
from dataclasses import replace
from typing import Callable

import numpy as np

from .backends import check_scene, get_backend
from .backends.base import OUTPUTS, Backend, BackendOption
from .effects import EFFECTS
from .errors import BackendError, TimeStepError
from .geometry import WALL, to_body_frame
from .initial import initial_balls, scene_geometry
from .motion import Motion
from .recorders import FrameRecorder, ImpactRecorder
from .scene import Ball, InitialState, RadiusDistribution, Species, bundled_scenes, load_scene

#: name -> check(backend class). Read in order; see :func:`check_backend`.
CHECKS: dict[str, Callable[[type[Backend]], None]] = {}

#: the bundled drums, but free_parts (ceramic media in a steel barrel: a 3e-7 s hertz step, ~30 CPU s
#: for the check's 0.15 s; its free parts are checked by a_free_part_gains_the_chamber_work)
DRUM_SCENES = [s for s in bundled_scenes() if load_scene(s).chamber.shape != "open" and s != "free_parts"]


def all_impacts() -> list:
    """Recorders of every field and every contact as a row: the checks of contact records need
    all of them, not only the fast ones."""
    return [FrameRecorder(), ImpactRecorder(min_speed=0.0)]


def check_backend(backend: type[Backend] | str, only: list[str] | None = None) -> list[str]:
    """Run every check of :data:`CHECKS` (or those named in ``only``) on ``backend``; return the
    names run. Raises AssertionError listing each failed check and why, after running them all."""
    cls = get_backend(backend)
    names = list(CHECKS) if only is None else list(only)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise KeyError(f"unknown checks {unknown} (known: {', '.join(CHECKS)})")
    failures = []
    for name in names:
        try:
            CHECKS[name](cls)
        except Exception as exc:  # every failure is reported, not only the first
            failures.append(f"{name}: {type(exc).__name__}: {exc}")
    if failures:
        raise AssertionError(f"backend '{cls.name}' failed {len(failures)} of {len(names)} checks:\n"
                             + "\n".join(failures))
    return names


def run_check(backend: type[Backend] | str, name: str) -> None:
    """Run the one check ``name`` on ``backend`` (for a test suite's own reporting)."""
    CHECKS[name](get_backend(backend))


def _check(name: str, params: list | None = None):
    """Register a check (or a family, one per parameter) under ``name``."""
    def register(fn):
        if params is None:
            CHECKS[name] = fn
        else:
            for p in params:
                CHECKS[f"{name}[{p}]"] = lambda cls, p=p: fn(cls, p)
        return fn
    return register


@contextlib.contextmanager
def _raises(error: type[BaseException], match: str):
    """Assert that the block raises ``error`` with a message matching ``match`` (re.search)."""
    try:
        yield
    except error as exc:
        assert re.search(match, str(exc)), f"{type(exc).__name__} {str(exc)!r} does not match {match!r}"
        return
    raise AssertionError(f"{error.__name__} matching {match!r} was not raised")


def short(scene, settle: float = 0.05):
    """The scene with a short settle, so that a contract run costs little."""
    return replace(scene, initial=replace(scene.initial, settle_time=settle))


def energy_scale(result) -> float:
    """M g R [J]: the bed's potential-energy scale, for tolerances on energy."""
    g = math.hypot(*result.scene.gravity)
    return float(result.masses.sum()) * g * result.scene.chamber.radius


def _run(scene, cls, **kw):
    import drumsim

    kw.setdefault("progress", False)
    return drumsim.run(scene, backend=cls, **kw)


#: Result fields that are NaN unless the backend provides the output.
_OPTIONAL_FIELDS = {"elastic_energy": "elastic_energy", "chamber_work": "chamber_work",
                    "dissipated_energy": "chamber_work", "chamber_torque": "chamber_torque"}


# ---------------------------------------------------------------------------------------------
# What the backend declares


@_check("declarations")
def check_declarations(cls):
    assert isinstance(cls.name, str) and cls.name, "a backend has a registry name"
    assert issubclass(cls, Backend)
    assert set(cls.supported_effects) <= set(EFFECTS), f"unknown effects {set(cls.supported_effects) - set(EFFECTS)}"
    assert set(cls.provides) <= set(OUTPUTS), f"unknown outputs {set(cls.provides) - set(OUTPUTS)} (known: {list(OUTPUTS)})"
    for key, opt in cls.options.items():
        assert isinstance(opt, BackendOption), key
        opt.validate(key, cls.name, opt.default)  # every default is allowed


@_check("outputs_not_provided_are_nan")
def check_outputs_not_provided_are_nan(cls):
    """A frame value the backend does not provide is NaN (never a made-up 0); one it does is finite."""
    scene = load_scene("free_flight")
    sim = cls(scene, initial_balls(scene, 0))
    sim.settle(0.0)
    sim.advance(0.01)
    f = sim.frame()
    for output, value in (("elastic_energy", f.elastic_energy), ("chamber_work", f.chamber_work),
                          ("chamber_torque", f.chamber_angular_impulse)):
        if output in cls.provides:
            assert math.isfinite(value), f"{output} is provided but {value}"
        else:
            assert math.isnan(value), f"{output} is not provided (Backend.provides) but reads {value}, not NaN"


@_check("checkpoint_continues_exactly")
def check_checkpoint_continues_exactly(cls):
    """A backend that provides 'checkpoint' continues a ball in free flight exactly from its state."""
    if "checkpoint" not in cls.provides:
        return
    scene = load_scene("free_flight")
    a, b = (cls(scene, initial_balls(scene, 0)) for _ in range(2))
    a.settle(0.0)
    b.settle(0.0)
    a.advance(0.05)
    state = a.state()
    assert all(isinstance(v, np.ndarray) for v in state.values()), "state() gives arrays only"
    b.restore(state)
    a.advance(0.1)
    b.advance(0.1)
    fa, fb = a.frame(), b.frame()
    assert fa.time == fb.time and np.array_equal(fa.positions, fb.positions)
    assert np.array_equal(fa.velocities, fb.velocities) and np.array_equal(fa.angles, fb.angles)


# ---------------------------------------------------------------------------------------------
# Every bundled drum scene runs, stays in its chamber, and balances its energy


@_check("drum_scene_runs", DRUM_SCENES)
def check_drum_scene_runs(cls, name):
    scene = short(load_scene(name))
    r = _run(scene, cls, duration=0.1, frame_dt=0.02, recorders=all_impacts())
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
        if _OPTIONAL_FIELDS.get(field, "") in cls.provides or field not in _OPTIONAL_FIELDS:
            assert np.all(np.isfinite(arr)), f"{field} has NaN or inf"
        else:  # not provided: NaN, never a made-up 0
            assert np.all(np.isnan(arr)), f"{field} is not provided but not NaN"
    assert r.species.shape == (n,) and r.species.dtype.kind == "i"
    np.testing.assert_allclose(r.times, 0.02 * np.arange(f), atol=r.meta["dt"])
    if "impacts" in cls.provides:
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
        # surface ids: the chamber's, then one per rigid part (class ball-part)
        classes = np.concatenate([geom.surface_class, np.full(len(scene.parts), 2)])
        assert np.all((im.j[im.kind > 0] >= 0) & (im.j[im.kind > 0] < len(classes)))
        assert np.array_equal(im.kind[im.kind > 0], classes[im.j[im.kind > 0]])
        # the histogram counts every row, in its class and frame interval
        hist = r.impact_histogram
        for code, cl in ((0, "ball-ball"), (1, "ball-wall"), (2, "ball-part")):
            assert hist.count(cl) == len(im.of_kind(cl)), cl
        frame_of = np.searchsorted(r.times, im.time, side="left")
        assert np.array_equal(hist.counts.sum(axis=(1, 2)), np.bincount(frame_of, minlength=f)[:f])
    # no ball ever leaves the chamber
    geom = scene_geometry(scene)
    for k in range(f):
        body = to_body_frame(r.positions[k], r.chamber_angle[k], r.chamber_offset[k])
        assert geom.inside(body).all(), f"frame {k}: balls {np.flatnonzero(~geom.inside(body))} left the chamber"
    # the chamber follows the scene's motion
    np.testing.assert_allclose(r.chamber_angle, scene.motion.angle(r.times), atol=1e-9)
    # energy: over every interval the balls gain at most what the chamber put in (dissipation only
    # grows). 1e-5 M g R is about the elastic energy a settled bed stores in Hertz contacts
    # (M g delta, delta / R ~ 2e-5 here), the scale of Verlet's energy error; pymunk stores none
    if "chamber_work" in cls.provides:
        assert np.all(np.diff(r.dissipated_energy) >= -1e-5 * energy_scale(r)), np.diff(r.dissipated_energy)


@_check("static_chamber_energy_does_not_grow")
def check_static_chamber_energy_does_not_grow(cls):
    """A settled bed in a chamber at rest: no work in, so the total energy cannot rise."""
    scene = short(replace(load_scene("rolling"), motion=Motion()), settle=0.3)
    r = _run(scene, cls, duration=0.1, frame_dt=0.01)
    if "chamber_work" in cls.provides:
        assert np.all(r.chamber_work == 0.0)
    # the same 1e-5 M g R as above (the elastic energy of the bed's contacts): no work in, no rise
    assert np.all(np.diff(r.total_energy) <= 1e-5 * energy_scale(r)), np.diff(r.total_energy)


@_check("equal_seeds_give_identical_results")
def check_equal_seeds_give_identical_results(cls):
    scene = short(load_scene("cascading"), settle=0.02)
    a, b = (_run(scene, cls, duration=0.02, frame_dt=0.01, seed=3, recorders=all_impacts()) for _ in range(2))
    for field in ("positions", "velocities", "angles", "spins", "chamber_work", "chamber_torque"):
        assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True), field
    assert np.array_equal(a.impacts.time, b.impacts.time) and np.array_equal(a.impacts.j, b.impacts.j)
    c = _run(scene, cls, duration=0.02, frame_dt=0.01, seed=4)
    assert not np.array_equal(a.positions, c.positions)


# ---------------------------------------------------------------------------------------------
# Refusals


@_check("unsupported_effect_is_refused_naming_the_alternative")
def check_unsupported_effect_is_refused_naming_the_alternative(cls):
    limited = type("Limited", (cls,), {"name": "limited", "supported_effects": frozenset({"gravity", "contact"})})
    with _raises(BackendError, r"cannot simulate 'friction', 'rolling'.*use backend="):
        check_scene(load_scene("rolling"), limited)


@_check("unknown_and_bad_options_are_refused")
def check_unknown_and_bad_options_are_refused(cls):
    with _raises(BackendError, "unknown option.*nonsense"):
        _run("free_flight", cls, options={"nonsense": 1})


@_check("too_large_time_step_is_refused")
def check_too_large_time_step_is_refused(cls):
    with _raises(TimeStepError, "dt 0.01 s is above"):
        _run(short(load_scene("rolling")), cls, dt=0.01, duration=0.02)


# ---------------------------------------------------------------------------------------------
# Physics any correct backend reproduces


@_check("free_flight_is_a_parabola")
def check_free_flight_is_a_parabola(cls):
    scene = load_scene("free_flight")
    r = _run(scene, cls, recorders=all_impacts())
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
    assert len(r.impacts) == 0 or "impacts" not in cls.provides


@_check("ball_rests_on_the_drum_floor")
def check_ball_rests_on_the_drum_floor(cls):
    base = load_scene("rolling")
    radius, R = 0.003, base.chamber.radius
    start = -R + radius + 1e-4  # dropped from 0.1 mm
    scene = replace(base, motion=Motion(), chamber=replace(base.chamber, lifters=()),  # a smooth floor
                    species=(Species("media", RadiusDistribution.fixed(radius), "plastic_media", count=0),),
                    initial=InitialState(balls=(Ball("media", (0.0, start)),)))
    r = _run(scene, cls, duration=0.3, frame_dt=0.01)
    y = r.positions[:, 0, 1]
    # 6 % of r: pymunk leaves up to its slop (5 % r) of overlap and its segmented wall is within
    # 0.5 % r of the circle; Hertz's static overlap (m g / N0)^(2/3) is ~6e-4 r here
    tol = 0.06 * radius
    assert np.all(y <= start + 1e-9) and np.all(y >= -R + radius - tol)
    assert abs(y[-1] - (-R + radius)) <= tol
    assert abs(r.positions[-1, 0, 0]) <= tol
    assert np.hypot(*r.velocities[-1, 0]) < 1e-3  # at rest after 0.3 s of damped bounces


@_check("a_ball_sliding_on_the_drum_wall_makes_no_impacts")
def check_a_ball_sliding_on_the_drum_wall_makes_no_impacts(cls):
    """A frictionless ball released 10 degrees up the wall of a drum at rest slides to and fro
    across the bottom, pressed on by its weight: after it first touches, it makes no impact on
    the drum's circle. Allowed: contact records slower than 1 % of its top speed. pymunk's wall is
    ~130 segments, and the ball hops over each joint, a kink of 2 pi / n = 2.8 deg, within its slop;
    the records of those hops must measure the approach to the circle (< 0.6 % seen), not to the
    facet (5 %) nor count each joint as a new touch."""
    if "impacts" not in cls.provides:
        return
    base = load_scene("rolling")
    radius, R, start = 0.003, base.chamber.radius, math.radians(10.0)
    lever = R - radius  # touching the wall
    scene = replace(base, motion=Motion(), chamber=replace(base.chamber, lifters=()), effects=("gravity", "contact"),
                    species=(Species("media", RadiusDistribution.fixed(radius), "plastic_media", count=0),),
                    initial=InitialState(balls=(Ball("media", (lever * math.sin(start), -lever * math.cos(start))),)))
    r = _run(scene, cls, duration=1.0, frame_dt=0.01, recorders=all_impacts())
    polar = np.arctan2(r.positions[:, 0, 0], -r.positions[:, 0, 1])
    assert polar.min() < -0.8 * start  # swung across the bottom (and back)
    assert np.all(np.hypot(*r.positions[:, 0].T) > R - radius - 0.06 * radius)  # on the wall throughout
    top_speed = math.sqrt(2 * abs(scene.gravity[1]) * lever * (1 - math.cos(start)))
    imp = r.impacts
    assert len(imp) >= 1 and imp.time[0] < 1e-3 and np.all(imp.kind == WALL)
    assert np.all(imp.normal_speed[1:] < 0.01 * top_speed)


@_check("restitution_of_a_wall_impact", [0.3, 0.5, 0.9])
def check_restitution_of_a_wall_impact(cls, e):
    base = load_scene("wall_impact")
    scene = replace(base, materials=tuple(replace(m, restitution=e) if m.name == "glass_elastic" else m
                                          for m in base.materials))
    r = _run(scene, cls, duration=2e-4, frame_dt=1e-5, recorders=all_impacts())
    v_in = scene.initial.balls[0].velocity[0]
    measured = -r.velocities[-1, 0, 0] / v_in
    # pymunk: restitution is a velocity target of the one contact (2 %); Hertz: the damping is solved
    # for e to 1e-6 and the rest is the time step (1 %)
    tol = {"hertz": 0.01}.get(cls.name, 0.02)
    assert abs(measured - e) <= tol * e, measured
    assert abs(r.velocities[-1, 0, 1]) < 1e-9 * v_in  # head-on, frictionless: no sideways kick
    if "impacts" in cls.provides:
        wall = r.impacts.of_kind("ball-wall")
        assert len(wall) >= 1
        assert abs(wall.normal_speed[0] - v_in) <= 0.01 * v_in  # the first touch closes at 10 m/s


@_check("sphere_rolls_down_the_incline_at_five_sevenths_g_sin_theta")
def check_sphere_rolls_down_the_incline_at_five_sevenths_g_sin_theta(cls):
    scene = load_scene("incline")
    r = _run(scene, cls)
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
    expected = 5.0 / 7.0 * g * math.sin(theta)
    assert abs(a - expected) <= 0.01 * abs(expected), (a, expected)
    radius = r.radii[0]
    # rolling without slip: the contact point is at rest, v + omega r = 0 (2 % of v)
    assert np.all(np.abs(v_along + r.spins[keep, 0] * radius) <= 0.02 * np.abs(v_along) + 1e-4)


@_check("initial_balls_are_spheres")
def check_initial_balls_are_spheres(cls):
    scene = load_scene("hexagonal_barrel")
    b = initial_balls(scene, 0)
    np.testing.assert_allclose(b.inertias, 0.4 * b.masses * b.radii ** 2)


@_check("a_free_part_gains_the_chamber_work")
def check_a_free_part_gains_the_chamber_work(cls):
    """A free elastic, frictionless part alone in a shaken drum gains exactly the chamber's work
    (to 3 % of its largest gain: pymunk's e = 1 is a velocity target; hertz is within 1e-4), stays
    inside, and meets the wall as part-wall contact rows; a backend without 'parts' refuses parts."""
    from .materials import PRESETS
    from .motion import Vibration
    from .scene import Chamber, Part, Scene

    mat = replace(PRESETS["steel"], name="elastic", restitution=1.0, friction=0.0, rolling_friction=0.0,
                  youngs_modulus=1e8)
    part = Part("plate", size=(0.03, 0.02), edge_radius=0.002, material="elastic", mode="free",
                position=(0.0, 0.02), angle=0.3, velocity=(0.3, 0.0), spin=2.0)
    scene = Scene(name="part_alone", chamber=Chamber(shape="circle", radius=0.1, material="elastic"),
                  species=(Species("media", RadiusDistribution.fixed(0.003), "elastic", count=0),),
                  materials=(mat,), effects=("gravity", "contact"), parts=(part,),
                  motion=Motion(vibrations=(Vibration((0.004, 0.004), 12.0),)),
                  initial=InitialState(settle_time=0.0), duration=0.3, frame_dt=0.005)
    if "parts" not in cls.provides:
        with _raises(BackendError, "rigid parts"):
            _run(scene, cls)
        return
    r = _run(scene, cls)
    rec = r.part_record
    assert rec is not None and rec.positions.shape == (r.n_frames, 1, 2)
    assert len(r.part_contacts.of_kind("part-wall")) >= 2
    body = [to_body_frame(rec.positions[k, 0], r.chamber_angle[k], r.chamber_offset[k]) for k in range(r.n_frames)]
    assert np.all(np.hypot(*np.transpose(body)) < 0.1)
    if "chamber_work" in cls.provides:
        gain = r.total_energy - r.total_energy[0]
        assert np.max(np.abs(r.chamber_work - gain)) < 0.03 * np.max(np.abs(gain))
