"""The run loop, Result, checkpoints and the CLI, tested on a fake backend whose answer is known in
closed form (free flight, and a made-up chamber load with known integrals), so that what is tested
is the loop and the bookkeeping, not physics; then a few of the same checks on the Hertz backend."""
from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import drumsim
from drumsim import (BACKENDS, Ball, BackendError, Chamber, InitialState, Motion, RadiusDistribution, Result,
                     Rotation, Scene, SceneError, Species, TimeStepError, Vibration, load_result, load_scene)
from drumsim.backends.base import Backend, BackendOption, Frame
from drumsim.cli import main
from drumsim.effects import EFFECTS
from drumsim.errors import DrumsimError
from drumsim.result import Impacts

HAVE_HERTZ = (Path(drumsim.__file__).parent / "backends" / "hertz.py").exists()


class FreeFlight(Backend):
    """Balls in free flight under the scene's gravity, at whole steps of ``dt``, in closed form:
    x = x0 + v0 t + g t^2 / 2, spin constant. The chamber moves as the scene says and takes a
    made-up load whose integrals are known: torque ``torque_rate * t`` (impulse torque_rate t^2 / 2)
    and power ``power_rate * t`` (work power_rate t^2 / 2). One impact row per ``advance``.

    ``FreeFlight.stop = (time, exception)`` makes the advance that would pass ``time`` stop half-way
    (at a whole step) and raise ``exception``, once.
    """

    name: ClassVar[str] = "fake_flight"
    supported_effects: ClassVar[frozenset[str]] = frozenset({"gravity", "contact"})
    provides: ClassVar[frozenset[str]] = frozenset({"elastic_energy", "chamber_work", "chamber_torque", "impacts",
                                                    "checkpoint"})
    options: ClassVar[dict[str, BackendOption]] = {
        "torque_rate": BackendOption(0.0, "d(torque)/dt [N m/s]", lambda v: isinstance(v, (int, float)), "a number"),
        "power_rate": BackendOption(0.0, "d(power)/dt [W/s]", lambda v: isinstance(v, (int, float)), "a number"),
    }
    stop: ClassVar[tuple[float, type[BaseException]] | None] = None

    def __init__(self, scene, balls, *, dt=None, options=None):
        super().__init__(scene, balls, dt=dt, options=options)
        self._dt = 1e-3 if dt is None else float(dt)
        self.x0, self.v0 = balls.positions.astype(float).copy(), balls.velocities.astype(float).copy()
        self.w0 = balls.spins.astype(float).copy()
        self.g = np.asarray(scene.gravity, dtype=float) if "gravity" in scene.effects else np.zeros(2)
        self.n = 0

    @property
    def dt(self):
        return self._dt

    @property
    def time(self):
        return self.n * self._dt

    @property
    def steps(self):
        return self.n

    def settle(self, duration):
        t = duration
        self.x0, self.v0 = self.x0 + self.v0 * t + 0.5 * self.g * t * t, self.v0 + self.g * t
        self.n = 0

    def advance(self, t_end):
        target = max(self.n, math.ceil(t_end / self._dt - 1e-9))
        stop = type(self).stop
        if stop is not None and target * self._dt > stop[0]:
            type(self).stop = None
            self.n = (self.n + target) // 2
            raise stop[1](f"stopped at t = {self.time} s as asked")
        self.n = target

    def frame(self):
        t, m = self.time, self.scene.motion
        k, c = self.option_values["torque_rate"], self.option_values["power_rate"]
        return Frame(time=t, positions=self.x0 + self.v0 * t + 0.5 * self.g * t * t,
                     velocities=self.v0 + self.g * t, angles=self.w0 * t, spins=self.w0.copy(),
                     chamber_angle=float(m.angle(t)), chamber_offset=m.offset(t),
                     chamber_angular_velocity=float(m.angular_velocity(t)), chamber_velocity=m.velocity(t),
                     elastic_energy=0.0, chamber_work=0.5 * c * t * t, chamber_angular_impulse=0.5 * k * t * t)

    def take_impacts(self):
        f = self.frame()
        return Impacts(time=np.array([f.time]), i=np.array([0]), j=np.array([1]), kind=np.array([1]),
                       normal_speed=np.array([np.linalg.norm(f.velocities[0])]), position=f.positions[:1].copy())

    def meta(self):
        return {**super().meta(), "model": "closed-form free flight"}

    def state(self):
        return {"steps": np.array([self.n]), "x0": self.x0.copy(), "v0": self.v0.copy()}

    def restore(self, state):
        self.n = int(state["steps"][0])
        self.x0, self.v0 = np.array(state["x0"]), np.array(state["v0"])


class NoState(FreeFlight):
    """Like FreeFlight, but cannot checkpoint (the Backend default)."""

    name = "fake_nostate"
    provides = FreeFlight.provides - {"checkpoint"}
    state = Backend.state
    restore = Backend.restore


class Everything(FreeFlight):
    """Claims every effect: the alternative an unsupported-effect message should name."""

    name = "fake_all"
    supported_effects = frozenset(EFFECTS)


class Chatter(FreeFlight):
    """Like FreeFlight, with CHATTER contacts begun per frame interval at the frame's time, their
    normal speeds spread over six decades (0 and 1e-5 .. 1 m/s), cycling through the classes
    ball-ball (ball 0 with 1), ball-wall (surface 0) and ball-part (surface 1, the obstacle of
    :func:`chatter_scene`)."""

    name = "fake_chatter"
    CHATTER = 14

    def take_impacts(self):
        k = np.arange(self.CHATTER)
        speed = np.where(k % 7 == 0, 0.0, 10.0 ** (1 - k % 7)) * (1 + 0.001 * (self.n % 7))
        kind = k % 3
        return Impacts(time=np.full(len(k), self.time), i=np.zeros(len(k), np.int64),
                       j=np.where(kind == 2, 1, np.where(kind == 1, 0, 1)).astype(np.int64),
                       kind=kind.astype(np.int64), normal_speed=speed, position=np.zeros((len(k), 2)))


class FramesOnly(FreeFlight):
    """Provides the frame and nothing else: no elastic energy, work, torque, impacts or checkpoint."""

    name = "fake_frames_only"
    provides = frozenset()

    def frame(self):
        f = super().frame()
        return dataclasses.replace(f, elastic_energy=math.nan, chamber_work=math.nan, chamber_angular_impulse=math.nan)

    take_impacts = Backend.take_impacts
    state = Backend.state
    restore = Backend.restore


@pytest.fixture(autouse=True)
def fakes(monkeypatch):
    for cls in (FreeFlight, NoState, Everything, Chatter, FramesOnly):
        monkeypatch.setitem(BACKENDS, cls.name, f"{__name__}:{cls.__name__}")
    monkeypatch.setattr(FreeFlight, "stop", None)


def flight() -> Scene:
    """Three balls thrown in an open chamber that turns and shakes (so its pose is recorded)."""
    return Scene(
        name="flight", chamber=Chamber(shape="open", material="steel"),
        species=(Species("ball", RadiusDistribution.fixed(0.005), "steel", count=0),
                 Species("bead", RadiusDistribution.fixed(0.002), "glass", count=0)),
        initial=InitialState(balls=(Ball("ball", (0.0, 0.0), (2.0, 2.0), spin=3.0),
                                    Ball("bead", (0.1, 0.0), (-1.0, 0.5), spin=-2.0),
                                    Ball("ball", (0.0, 0.2), radius=0.004))),
        motion=Motion(rotation=Rotation(2.0, ramp_time=0.05), vibrations=(Vibration((0.0, 0.001), 10.0),)),
        effects=("gravity", "contact"), duration=0.2, frame_dt=0.01,
    )


LOAD = {"torque_rate": 3.0, "power_rate": 5.0}
ARRAYS = [f.name for f in dataclasses.fields(Result)
          if f.name not in ("impacts", "impact_histogram", "parts", "contact_forces", "part_record", "part_contacts",
                            "meta")]  # the records (result._RECORDS), not arrays


def run_fake(scene=None, **kw):
    kw.setdefault("backend", "fake_flight")
    kw.setdefault("options", LOAD)
    kw.setdefault("progress", False)
    return drumsim.run(flight() if scene is None else scene, **kw)


def assert_same_run(a: Result, b: Result, rtol=0.0):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:  # a field not recorded
            assert x is None and y is None, name
            continue
        assert x.shape == y.shape and x.dtype == y.dtype, name
        if rtol:
            assert np.allclose(x, y, rtol=rtol, atol=rtol * max(1.0, np.nanmax(np.abs(x), initial=0.0)),
                               equal_nan=True), name
        else:
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name  # a quantity not provided is NaN
    for f in dataclasses.fields(Impacts):
        assert np.array_equal(getattr(a.impacts, f.name), getattr(b.impacts, f.name)), f.name
    for record in ("impact_histogram", "parts"):
        x, y = getattr(a, record), getattr(b, record)
        assert (x is None) == (y is None), record
        for f in dataclasses.fields(x) if x is not None else ():
            u, v = np.asarray(getattr(x, f.name)), np.asarray(getattr(y, f.name))
            assert np.array_equal(u, v, equal_nan=u.dtype.kind == "f"), f"{record}.{f.name}"


# ---------------------------------------------------------------------------------------------
# The Result


def test_result_shapes_dtypes_and_values():
    scene = flight()
    r = run_fake(scene)
    F, N = 21, 3  # frames at 0, 0.01, ..., 0.2 s
    assert (r.n_frames, r.n_balls) == (F, N)
    shapes = {
        "times": (F,), "positions": (F, N, 2), "velocities": (F, N, 2), "angles": (F, N), "spins": (F, N),
        "radii": (N,), "species": (N,), "masses": (N,), "inertias": (N,), "chamber_angle": (F,),
        "chamber_offset": (F, 2), "chamber_angular_velocity": (F,), "chamber_velocity": (F, 2),
        "kinetic_energy_translational": (F,), "kinetic_energy_rotational": (F,), "potential_energy": (F,),
        "elastic_energy": (F,), "chamber_work": (F,), "dissipated_energy": (F,), "chamber_torque": (F,),
        "effect_work": (F,),
    }
    assert set(shapes) == set(ARRAYS)
    for name, shape in shapes.items():
        arr = getattr(r, name)
        assert arr.shape == shape, name
        assert arr.dtype == (np.int64 if name == "species" else np.float64), name
    t = (10 * np.arange(F)) * 1e-3  # whole steps of the fake's 1 ms, as it computes them
    assert np.array_equal(r.times, t)
    assert np.array_equal(r.species, [0, 1, 0]) and np.array_equal(r.radii, [0.005, 0.002, 0.004])
    # free flight in closed form, the backend's own formula: the loop must carry it through untouched
    g = np.array(scene.gravity)
    x0, v0 = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.2]]), np.array([[2.0, 2.0], [-1.0, 0.5], [0.0, 0.0]])
    assert np.allclose(r.positions, x0 + v0 * t[:, None, None] + 0.5 * g * t[:, None, None] ** 2, rtol=0, atol=1e-15)
    assert np.array_equal(r.chamber_angle, scene.motion.angle(t))
    assert np.array_equal(r.chamber_offset, scene.motion.offset(t))
    # energies, from the sphere masses m = 4/3 pi r^3 rho and I = 2/5 m r^2, SI units
    rho = np.array([7800.0, 2500.0, 7800.0])
    m = 4 / 3 * np.pi * r.radii ** 3 * rho
    assert np.allclose(r.masses, m, rtol=1e-14) and np.allclose(r.inertias, 0.4 * m * r.radii ** 2, rtol=1e-14)
    v2 = (r.velocities ** 2).sum(axis=2)
    assert np.allclose(r.kinetic_energy_translational, 0.5 * (m * v2).sum(axis=1), rtol=1e-14)
    assert np.allclose(r.kinetic_energy_rotational, 0.5 * (r.inertias * r.spins ** 2).sum(axis=1), rtol=1e-14)
    assert np.allclose(r.potential_energy, -(m * (r.positions @ g)).sum(axis=1), rtol=1e-14, atol=1e-18)
    # free flight keeps kinetic + potential energy: the change is rounding, 1e-12 of the energy
    e = r.total_energy
    assert np.allclose(e, e[0], rtol=0, atol=1e-12 * abs(e).max())
    # the chamber load: work c t^2/2 all dissipated (energy is conserved); torque k t, whose mean over
    # [t_{k-1}, t_k] is k (t_{k-1} + t_k) / 2, 0 at frame 0
    assert np.allclose(r.chamber_work, 0.5 * 5.0 * t ** 2, rtol=1e-14)
    assert np.allclose(r.dissipated_energy, r.chamber_work, rtol=0, atol=1e-12 * abs(e).max())
    assert r.chamber_torque[0] == 0.0
    assert np.allclose(r.chamber_torque[1:], 3.0 * 0.5 * (t[1:] + t[:-1]), rtol=1e-12)
    assert len(r.impacts) == F and np.array_equal(r.impacts.time, t)


def test_meta_holds_what_made_the_run():
    scene = flight()
    r = run_fake(scene, seed=4)
    m = r.meta
    for key in ("backend", "dt", "steps", "wall_time", "effects", "seed", "drumsim_version", "scene"):
        assert key in m, key
    assert m["backend"] == "fake_flight" and m["dt"] == 1e-3 and m["steps"] == 200 and m["seed"] == 4
    assert m["effects"] == ["gravity", "contact"] and m["drumsim_version"] == drumsim.__version__
    assert m["wall_time"] >= 0 and m["complete"] is True and m["interrupted"] is False
    assert m["options"] == LOAD and m["model"] == "closed-form free flight"
    assert m["duration"] == 0.2 and m["frame_dt"] == 0.01 and m["dt_requested"] is False
    assert r.scene == scene
    json.dumps(m)  # plain JSON: nothing but what a .npz can hold without pickles


def test_frames_never_pass_the_duration():
    for duration in (0.25, 0.28):  # 2.5 and 2.8 frame intervals: a frame at 0.3 s would overshoot
        r = run_fake(duration=duration, frame_dt=0.1)
        assert np.allclose(r.times, [0.0, 0.1, 0.2]) and r.meta["duration"] == duration
    r = run_fake(duration=0.3, frame_dt=0.01)  # 0.3 / 0.01 = 29.999999999999996 in floating point
    assert r.n_frames == 31 and r.times[-1] == pytest.approx(0.3)


def test_scene_by_name_or_path(tmp_path):
    r = drumsim.run("free_flight", backend="fake_flight", progress=False)
    assert r.scene == load_scene("free_flight") and r.n_frames == 31
    path = tmp_path / "f.toml"
    flight().to_toml(path)
    assert run_fake(path).scene == flight()


def test_save_and_load_round_trip(tmp_path):
    r = run_fake()
    path = r.save(tmp_path / "run.npz")
    back = load_result(path)
    assert_same_run(r, back)
    assert back.meta == json.loads(json.dumps(r.meta)) == r.meta
    assert back.scene == r.scene
    with np.load(path, allow_pickle=False) as data:  # every entry reads without pickle
        for key in data.files:
            assert data[key].dtype != object, key
        assert set(ARRAYS) <= set(data.files)


# ---------------------------------------------------------------------------------------------
# Seeds and refusals


def drum() -> Scene:
    return Scene(name="drum", chamber=Chamber(radius=0.05),
                 species=(Species("media", RadiusDistribution.uniform(0.003, 0.004), "glass", count=12),),
                 effects=("gravity", "contact"), initial=InitialState(settle_time=0.01), duration=0.05, frame_dt=0.01)


def test_equal_seeds_give_identical_results():
    # the fake flies the balls through the drum's wall (free flight is all it does): health off
    a, b, c = (run_fake(drum(), seed=s, health=False) for s in (3, 3, 4))
    assert_same_run(a, b)
    assert not np.allclose(a.positions, c.positions)


def test_unknown_backend_lists_the_available_ones():
    with pytest.raises(BackendError) as info:
        run_fake(backend="bullet")
    message = str(info.value)
    assert "'bullet'" in message and "available:" in message
    for name in ("hertz", "pymunk", "fake_flight"):
        assert name in message


def test_unsupported_effect_names_the_backend_that_can():
    scene = dataclasses.replace(flight(), effects=("gravity", "contact", "friction"))
    with pytest.raises(BackendError) as info:
        run_fake(scene)
    message = str(info.value)
    assert "'fake_flight' cannot simulate 'friction'" in message
    assert "supports: contact, gravity" in message and "use backend='fake_all'" in message
    assert run_fake(scene, backend="fake_all").n_frames == 21


@pytest.mark.parametrize("kw, error, needles", [
    ({"duration": -1.0}, SceneError, ["duration -1.0 s", "> 0"]),
    ({"duration": 0.0}, SceneError, ["duration 0.0 s", "> 0"]),
    ({"duration": math.nan}, SceneError, ["duration nan s", "> 0"]),
    ({"duration": math.inf}, SceneError, ["duration inf s", "finite"]),
    ({"duration": "long"}, SceneError, ["duration 'long'", "number of seconds"]),
    ({"frame_dt": 0.0}, SceneError, ["frame_dt 0.0 s", "(0, duration = 0.2 s]"]),
    ({"frame_dt": 0.5}, SceneError, ["frame_dt 0.5 s", "(0, duration = 0.2 s]"]),
    ({"frame_dt": 1e-4}, DrumsimError, ["frame_dt 0.0001 s", "time step 0.001 s", "allowed: frame_dt >= dt"]),
    ({"dt": -1e-3}, TimeStepError, ["dt -0.001 s", "> 0"]),
    ({"dt": 0.0}, TimeStepError, ["dt 0.0 s", "> 0"]),
    ({"options": {"torque": 1.0}}, BackendError, ["unknown option(s) torque", "options: torque_rate, power_rate"]),
    ({"options": {"torque_rate": "fast"}}, BackendError, ["torque_rate = 'fast'", "allowed: a number"]),
])
def test_bad_run_arguments_are_refused_clearly(kw, error, needles):
    with pytest.raises(error) as info:
        run_fake(**kw)
    for needle in needles:
        assert needle in str(info.value), str(info.value)


# ---------------------------------------------------------------------------------------------
# Interrupts and errors


def test_ctrl_c_returns_the_frames_so_far():
    FreeFlight.stop = (0.105, KeyboardInterrupt)  # inside the advance to 0.11 s
    with pytest.warns(UserWarning, match=r"interrupted at t = 0\.105 s; returning the 11 frames"):
        r = run_fake()
    assert r.n_frames == 11 and r.times[-1] == pytest.approx(0.1)
    assert r.meta["interrupted"] is True and r.meta["complete"] is False
    assert_same_run(r, _first_frames(run_fake(), 11), rtol=1e-12)


def _first_frames(r: Result, k: int) -> Result:
    h = r.impact_histogram
    return dataclasses.replace(r, **{n: getattr(r, n)[:k] for n in ARRAYS if getattr(r, n).shape[:1] == r.times.shape},
                               impacts=r.impacts.select(slice(0, k)),
                               impact_histogram=dataclasses.replace(h, counts=h.counts[:k], energy=h.energy[:k]))


def test_an_error_mid_run_carries_the_partial_result():
    FreeFlight.stop = (0.055, RuntimeError)
    with pytest.raises(RuntimeError, match="stopped at") as info:
        run_fake()
    partial = info.value.partial_result
    assert partial.n_frames == 6 and partial.meta["complete"] is False and partial.meta["interrupted"] is False
    assert_same_run(partial, _first_frames(run_fake(), 6), rtol=1e-12)


def test_an_error_before_the_first_frame_still_carries_a_result():
    FreeFlight.stop = (-1.0, RuntimeError)
    with pytest.raises(RuntimeError) as info:
        run_fake()
    assert info.value.partial_result.n_frames == 0 and info.value.partial_result.positions.shape == (0, 3, 2)


# ---------------------------------------------------------------------------------------------
# Checkpoint and resume


def test_resume_after_ctrl_c_continues_to_the_uninterrupted_run(tmp_path):
    whole = run_fake()
    path = tmp_path / "ck.npz"
    FreeFlight.stop = (0.155, KeyboardInterrupt)
    with pytest.warns(UserWarning):
        partial = run_fake(checkpoint=path)
    assert partial.n_frames == 16
    # the checkpoint pairs the 16 frames with the state at the last of them, not the state caught
    # half-way through the interrupted advance (step 155)
    with np.load(path) as data:  # the checkpoint holds the backend state beside the frames
        assert int(data["state.steps"][0]) == 150
    resumed = drumsim.run(resume=path, progress=False)
    assert resumed.meta["complete"] and not resumed.meta["interrupted"]
    assert resumed.meta["steps"] == whole.meta["steps"] and resumed.meta["options"] == LOAD
    # the torque of the earlier frames is rebuilt from their mean torques: rounding only
    assert_same_run(resumed, whole, rtol=1e-12)
    assert np.array_equal(resumed.positions, whole.positions)


def test_resume_from_a_periodic_checkpoint_after_a_crash(tmp_path):
    whole = run_fake()
    path = tmp_path / "ck.npz"
    FreeFlight.stop = (0.155, RuntimeError)
    with pytest.raises(RuntimeError):
        run_fake(checkpoint=path, checkpoint_every=0.05)
    saved = load_result(path)
    assert saved.n_frames == 15 and saved.meta["complete"] is False  # written after frames 5, 10, 15
    resumed = drumsim.run(resume=path, progress=False)
    assert_same_run(resumed, whole, rtol=1e-12)
    # chamber torque and dissipated energy continue smoothly across the join at frame 15
    t = whole.times
    assert np.allclose(resumed.chamber_torque[1:], 3.0 * 0.5 * (t[1:] + t[:-1]), rtol=1e-12)
    assert np.allclose(resumed.dissipated_energy, 0.5 * 5.0 * t ** 2, rtol=0, atol=1e-12)


def test_resume_runs_on_to_a_longer_duration(tmp_path):
    path = tmp_path / "ck.npz"
    first = run_fake(duration=0.1, checkpoint=path)
    assert first.meta["complete"] and first.n_frames == 11
    longer = drumsim.run(resume=path, duration=0.2, progress=False)
    assert longer.meta["duration"] == 0.2
    assert_same_run(longer, run_fake(), rtol=1e-12)
    with pytest.raises(SceneError, match=r"duration 0.05 s is shorter than the 0.1 s"):
        drumsim.run(resume=path, duration=0.05, progress=False)


def test_resume_keeps_a_requested_time_step(tmp_path):
    path = tmp_path / "ck.npz"
    FreeFlight.stop = (0.105, KeyboardInterrupt)
    with pytest.warns(UserWarning):
        run_fake(dt=2e-3, checkpoint=path)
    resumed = drumsim.run(resume=path, progress=False)
    assert resumed.meta["dt"] == 2e-3 and resumed.meta["dt_requested"] is True and resumed.meta["steps"] == 100
    assert_same_run(resumed, run_fake(dt=2e-3), rtol=1e-12)


def test_resume_needs_a_backend_state(tmp_path):
    path = tmp_path / "ck.npz"
    run_fake(backend="fake_nostate", checkpoint=path)
    assert path.exists() and not (tmp_path / "ck.state.npz").exists()
    with np.load(path) as data:
        assert not any(k.startswith("state.") for k in data.files)
    with pytest.raises(BackendError, match="no backend state"):
        drumsim.run(resume=path, progress=False)


# ---------------------------------------------------------------------------------------------
# The command line and the cost of importing drumsim


def test_cli_lists_the_scenes(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == drumsim.bundled_scenes()


def test_cli_run_with_a_bad_scene_name_exits_2(capsys):
    assert main(["run", "no_such_scene", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drumsim: error:") and "'no_such_scene'" in err and "bundled:" in err


@pytest.mark.parametrize("args, needle", [
    (["--backend", "bullet"], "available:"),
    (["--duration", "-1"], "duration -1.0 s"),
    (["--option", "torque"], "NAME=VALUE"),
])
def test_cli_run_with_bad_arguments_exits_2(capsys, args, needle):
    assert main(["run", "free_flight", "--backend", "fake_flight", "--no-progress", *args]) == 2
    assert needle in capsys.readouterr().err


def test_cli_run_prints_a_summary_and_saves(tmp_path, capsys):
    out = tmp_path / "r.npz"
    code = main(["run", "free_flight", "--backend", "fake_flight", "--no-progress", "--duration", "0.1",
                 "--option", "power_rate=2.0", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "free_flight" in text and "fake_flight" in text and "saved" in text
    saved = load_result(out)
    assert saved.n_frames == 11 and saved.meta["options"]["power_rate"] == 2.0


def test_cli_resumes_a_checkpoint(tmp_path, capsys):
    path = tmp_path / "ck.npz"
    FreeFlight.stop = (0.105, KeyboardInterrupt)
    with pytest.warns(UserWarning):
        run_fake(checkpoint=path)
    out = tmp_path / "done.npz"
    assert main(["run", "--resume", str(path), "--no-progress", "--out", str(out)]) == 0
    assert "backend fake_flight" in capsys.readouterr().out  # the checkpoint's backend, not the default
    assert_same_run(load_result(out), run_fake(), rtol=1e-12)


def test_cli_backends_lists_every_registered_backend(capsys, monkeypatch):
    monkeypatch.setitem(BACKENDS, "fake_broken", "no_such_module_anywhere:Backend")
    assert main(["backends"]) == 0
    text = capsys.readouterr().out
    for name in drumsim.available_backends():
        assert f"{name}:" in text
    assert "fake_flight: effects contact, gravity" in text and "torque_rate = 0.0" in text
    assert "fake_broken: unavailable (BackendError" in text and "cannot be loaded" in text


def test_import_drumsim_is_cheap():
    # nor does reading a backend's declarations (run does it for every backend to name an alternative)
    code = ("import sys, drumsim\n"
            "drumsim.load_scene('rolling'); drumsim.bundled_scenes()\n"
            "[drumsim.get_backend(name) for name in drumsim.available_backends()]\n"
            "print(sorted(m for m in ('numba', 'pymunk', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# ---------------------------------------------------------------------------------------------
# The same loop on the Hertz backend, tiny scenes


hertz = pytest.mark.skipif(not HAVE_HERTZ, reason="drumsim/backends/hertz.py not written yet")


@hertz
def test_hertz_result_round_trips_and_repeats(tmp_path):
    a = drumsim.run("impact_pair", backend="hertz", progress=False)
    assert a.meta["backend"] == "hertz" and a.scene == load_scene("impact_pair")
    assert a.positions.shape == (a.n_frames, 2, 2) and len(a.impacts) >= 1
    assert_same_run(a, load_result(a.save(tmp_path / "h.npz")))
    assert_same_run(a, drumsim.run("impact_pair", backend="hertz", progress=False))


@hertz
def test_hertz_resume_after_ctrl_c_gives_the_uninterrupted_run(tmp_path, monkeypatch):
    from drumsim.backends.hertz import HertzBackend

    whole = drumsim.run("impact_pair", backend="hertz", progress=False)
    advance = HertzBackend.advance
    calls = {"n": 0}

    def interrupted_advance(self, t_end):
        calls["n"] += 1
        if calls["n"] == 15:  # mid-impact: contact histories and neighbour lists must survive
            advance(self, 0.5 * (self.time + t_end))
            raise KeyboardInterrupt
        advance(self, t_end)

    monkeypatch.setattr(HertzBackend, "advance", interrupted_advance)
    path = tmp_path / "ck.npz"
    with pytest.warns(UserWarning):
        partial = drumsim.run("impact_pair", backend="hertz", progress=False, checkpoint=path)
    monkeypatch.setattr(HertzBackend, "advance", advance)
    assert partial.n_frames == 14 and partial.elastic_energy[-1] > 0  # the checkpoint is mid-contact
    resumed = drumsim.run(resume=path, progress=False)
    assert resumed.meta["steps"] == whole.meta["steps"]
    assert_same_run(resumed, whole, rtol=1e-12)
    # restored from its whole state, a deterministic backend takes the very same steps
    for name in ("positions", "velocities", "spins", "elastic_energy", "chamber_work"):
        assert np.array_equal(getattr(resumed, name), getattr(whole, name)), name


def test_resuming_a_completed_run_returns_it_unchanged(tmp_path):
    """A finished checkpoint holds every frame; resuming it adds none (frames land up to a step
    past their nominal time on real backends, which must not read as 'longer than asked')."""
    path = tmp_path / "done.npz"
    scene = drumsim.load_scene("impact_pair")
    first = drumsim.run(scene, duration=4e-5, frame_dt=1e-5, progress=False, checkpoint=path)
    again = drumsim.run(resume=path, progress=False)
    np.testing.assert_array_equal(again.times, first.times)
    np.testing.assert_array_equal(again.positions, first.positions)


# ---------------------------------------------------------------------------------------------
# Recorders: what a run keeps, and what it costs


from drumsim import FrameRecorder, ImpactRecorder, Obstacle, PartTally, RecorderError  # noqa: E402
from drumsim.result import ImpactHistogram, reference_impact_speed  # noqa: E402


def chatter_scene() -> Scene:
    """flight() in a chamber with one wall (surface 0) and one part (surface 1)."""
    base = flight()
    chamber = Chamber(shape="open", material="steel", walls=(drumsim.FlatWall((-1.0, -1.0), (1.0, -1.0)),),
                      obstacles=(Obstacle((0.5, 0.5), 0.01, "steel", name="gear"),))
    return dataclasses.replace(base, chamber=chamber)


def run_chatter(**kw):
    return run_fake(chatter_scene(), backend="fake_chatter", **kw)


def test_default_recorders_keep_fast_rows_and_count_every_contact():
    everything = run_chatter(recorders=[FrameRecorder(), ImpactRecorder(min_speed=0.0), PartTally()])
    r = run_chatter()
    F, per_frame = r.n_frames, Chatter.CHATTER
    speed = reference_impact_speed(r.radii, r.scene.gravity)
    assert r.impacts.min_speed == speed and everything.impacts.min_speed == 0.0
    assert len(everything.impacts) == F * per_frame  # the fake's every contact
    # rows: exactly the contacts at least sqrt(2 g r) fast, in order
    fast = everything.impacts.above(speed)
    assert 0 < len(r.impacts) == len(fast) < len(everything.impacts)
    for name in ("time", "i", "j", "kind", "normal_speed", "position"):
        assert np.array_equal(getattr(r.impacts, name), getattr(fast, name)), name
    # the histogram counts every contact, fast or slow, in its frame, class and speed bin: as binning
    # the complete rows afterwards does
    expected = ImpactHistogram.from_impacts(everything.impacts, everything.times, everything.masses)
    assert np.array_equal(r.impact_histogram.counts, expected.counts) and r.impact_histogram.count() == F * per_frame
    np.testing.assert_allclose(r.impact_histogram.energy, expected.energy, rtol=1e-12)
    assert np.array_equal(everything.impact_histogram.counts, expected.counts)
    # resting contacts (0 m/s) and those at 1e-5 m/s land in the underflow bin (< 1e-4 m/s): 4 a frame
    assert r.impact_histogram.total()[:, 0].sum() == F * 4 and r.impact_histogram.total()[:, -1].sum() == 0
    # the metric reads the rows above the speed, and refuses to read below it
    from drumsim import metrics

    assert metrics.reference_impact_speed(r) == speed
    a = metrics.impact_spectrum(r, start=0.0, min_speed=speed).classes
    b = metrics.impact_spectrum(everything, start=0.0, min_speed=speed).classes
    assert all(a[c].count == b[c].count and a[c].energy_rate == b[c].energy_rate for c in a)
    with pytest.raises(DrumsimError, match=r"min_speed 0 m/s is below the 0.26\d+ m/s .*impact_histogram"):
        metrics.impact_spectrum(r, min_speed=0.0)


def test_part_tallies_are_kept_by_part():
    everything = run_chatter(recorders=[FrameRecorder(), ImpactRecorder(min_speed=0.0)])
    r = run_chatter()
    t = r.parts
    assert t.names == ("gear",) and t.contacts.shape == (r.n_frames, 1)
    part = everything.impacts.of_kind("ball-part")
    assert np.all(part.j == 1)
    assert t.contacts.sum() == len(part) and t.impacts.sum() == len(part.above(t.min_speed))
    assert t.impact_energy.sum() == pytest.approx(part.energies(r.masses).sum(), rel=1e-12)
    frame_of = np.searchsorted(r.times, part.time, side="left")
    assert np.array_equal(t.contacts[:, 0], np.bincount(frame_of, minlength=r.n_frames))
    assert np.nanmax(t.max_speed) == part.normal_speed.max()
    assert r.parts.totals()["gear"]["contacts"] == len(part)
    assert "gear: " in r.summary() and run_fake().parts is None  # no parts, no tally


def test_recorders_round_trip_through_save_and_load(tmp_path):
    r = run_chatter()
    back = load_result(r.save(tmp_path / "r.npz"))
    assert_same_run(r, back)
    assert back.impacts.min_speed == r.impacts.min_speed and back.parts.names == ("gear",)
    assert back.meta["recorders"] == r.meta["recorders"] and repr(back) == repr(r)


def test_chosen_fields_keep_every_energy():
    whole = run_fake()
    r = run_fake(recorders=[FrameRecorder(fields=("positions",))])
    assert r.velocities is None and r.spins is None and r.angles is None
    assert np.array_equal(r.positions, whole.positions)
    for name in ("kinetic_energy_translational", "kinetic_energy_rotational", "potential_energy",
                 "dissipated_energy", "chamber_torque"):
        assert np.array_equal(getattr(r, name), getattr(whole, name)), name
    assert r.impacts.min_speed == math.inf and r.impact_histogram is None  # no ImpactRecorder: none kept
    assert "impacts    not recorded" in r.summary()


def test_a_result_without_some_fields_round_trips(tmp_path):
    r = run_fake(recorders=[FrameRecorder(fields=("positions", "spins"))])
    back = load_result(r.save(tmp_path / "r.npz"))
    assert back.velocities is None and back.angles is None
    assert_same_run(back, r)


def test_memory_per_frame_is_stated():
    r = run_fake()
    n = r.n_balls
    assert r.meta["bytes_per_frame"]["FrameRecorder"] == 8 * n * (2 + 2 + 1 + 1) + 8 * 14  # 14 series (effect_work)
    assert r.meta["bytes_per_frame"]["ImpactRecorder"] == 4 * 3 * (31 + 1) + 8 * 3  # int32 counts, float energies


def test_streamed_frames_are_the_same_frames(tmp_path):
    whole = run_fake()
    folder = tmp_path / "frames"
    r = run_fake(recorders=[FrameRecorder(path=folder), ImpactRecorder()])
    assert r.meta["bytes_per_frame"]["FrameRecorder"] == 8 * 14  # the frames are on disk
    for name in ("positions", "velocities", "angles", "spins"):
        arr = getattr(r, name)
        assert isinstance(arr, np.memmap) and not arr.flags.writeable, name
        assert np.array_equal(arr, getattr(whole, name)), name
        on_disk = np.load(folder / f"{name}.npy", allow_pickle=False)  # a plain .npy file
        assert np.array_equal(on_disk, getattr(whole, name)), name
    assert_same_run(r, whole)
    back = load_result(r.save(tmp_path / "run.npz"))
    assert isinstance(back.positions, np.memmap)
    assert_same_run(back, whole)
    with np.load(tmp_path / "run.npz", allow_pickle=False) as data:
        assert "positions" not in data.files and "times" in data.files
    # a second run into the same folder leaves the first one's frames as they were
    again = run_fake(options={"torque_rate": 1.0, "power_rate": 0.0}, duration=0.1,
                     recorders=[FrameRecorder(path=folder)])
    assert again.n_frames == 11 and np.array_equal(r.positions, whole.positions)


def test_a_streamed_run_interrupted_and_resumed_gives_the_uninterrupted_run(tmp_path):
    whole = run_fake()
    path, folder = tmp_path / "ck.npz", tmp_path / "frames"
    FreeFlight.stop = (0.105, KeyboardInterrupt)
    with pytest.warns(UserWarning):
        partial = run_fake(checkpoint=path, recorders=[FrameRecorder(path=folder), ImpactRecorder()])
    assert partial.n_frames == 11 and np.load(folder / "positions.npy").shape == (11, 3, 2)  # cut to the frames
    resumed = drumsim.run(resume=path, progress=False)
    assert resumed.meta["recorders"][0]["path"] == str(folder.resolve())
    assert np.load(folder / "positions.npy").shape == (21, 3, 2)
    assert_same_run(resumed, whole, rtol=1e-12)


def test_recorders_are_refused_clearly():
    with pytest.raises(BackendError, match=r"'fake_frames_only' does not provide impacts, which ImpactRecorder needs "
                                           r"\(provides: none\); use backend="):
        run_fake(backend="fake_frames_only", recorders=[ImpactRecorder()])
    with pytest.raises(RecorderError, match=r"fields \['speed'\] are unknown \(allowed: positions, velocities"):
        FrameRecorder(fields=("positions", "speed"))
    with pytest.raises(RecorderError, match="every -1 s must be > 0"):
        FrameRecorder(every=-1)
    with pytest.raises(RecorderError, match="min_speed -1 m/s must be >= 0"):
        ImpactRecorder(min_speed=-1)
    with pytest.raises(RecorderError, match=r"frame_dt 0.02 s and FrameRecorder\(every=0.01\) differ"):
        run_fake(frame_dt=0.02, recorders=[FrameRecorder(every=0.01)])
    with pytest.raises(RecorderError, match="2 FrameRecorders"):
        run_fake(recorders=[FrameRecorder(), FrameRecorder()])
    assert run_fake(recorders=[FrameRecorder(every=0.02)]).n_frames == 11  # every sets the frames


def test_a_backend_that_provides_only_frames_gives_nan_not_zero():
    r = run_fake(backend="fake_frames_only")
    assert r.meta["provides"] == [] and [c["type"] for c in r.meta["recorders"]] == ["FrameRecorder"]
    for name in ("elastic_energy", "chamber_work", "dissipated_energy", "chamber_torque"):
        assert np.all(np.isnan(getattr(r, name))), name
    # kinetic + potential energy are the run's own, and with no elastic energy the total is their sum
    whole = run_fake()
    assert np.array_equal(r.kinetic_energy_translational, whole.kinetic_energy_translational)
    assert np.array_equal(r.total_energy, whole.kinetic_energy_translational + whole.kinetic_energy_rotational
                          + whole.potential_energy)
    assert "impacts    not recorded" in r.summary() and "elastic energy not provided" in r.summary()


# ---------------------------------------------------------------------------------------------
# Result.from_trajectory, summary and repr


def test_from_trajectory_rebuilds_a_run_from_its_frames():
    """Another code's dump: frames and the scene only. Energies are the run's; what the dump does
    not hold (elastic energy, chamber work and torque) is NaN; the chamber's pose is the scene's."""
    r = run_fake()
    dump = Result.from_trajectory(r.times, r.positions, r.velocities, r.angles, r.spins, radii=r.radii,
                                  species=r.species, scene=r.scene)
    for name in ("kinetic_energy_translational", "kinetic_energy_rotational", "potential_energy",
                 "masses", "inertias"):
        np.testing.assert_allclose(getattr(dump, name), getattr(r, name), rtol=1e-13, atol=1e-18, err_msg=name)
    np.testing.assert_allclose(dump.chamber_angle, r.chamber_angle, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dump.chamber_offset, r.chamber_offset, rtol=0, atol=1e-15)
    for name in ("elastic_energy", "chamber_work", "dissipated_energy", "chamber_torque"):
        assert np.all(np.isnan(getattr(dump, name))), name
    assert dump.impacts.min_speed == math.inf and dump.impact_histogram is None  # none recorded
    assert dump.meta["scene"] == r.meta["scene"]
    with pytest.raises(DrumsimError, match="give masses"):
        Result.from_trajectory(r.times, r.positions, radii=r.radii)
    # with the chamber's work, the dissipated energy follows: work - change of kinetic + potential
    worked = Result.from_trajectory(r.times, r.positions, r.velocities, r.angles, r.spins, radii=r.radii,
                                    species=r.species, scene=r.scene, chamber_work=r.chamber_work)
    np.testing.assert_allclose(worked.dissipated_energy, r.dissipated_energy, rtol=0, atol=1e-15)


def test_summary_is_what_drumsim_run_prints(capsys):
    r = run_fake(duration=0.1)
    assert main(["run", "free_flight", "--backend", "fake_flight", "--no-progress", "--duration", "0.1"]) == 0
    printed = capsys.readouterr().out
    summary = drumsim.run("free_flight", backend="fake_flight", duration=0.1, progress=False).summary()
    # the same lines but the wall times
    strip = lambda text: [line for line in text.splitlines() if not line.startswith("time")]  # noqa: E731
    assert strip(printed) == strip(summary)
    labels = [line.split()[0] for line in r.summary().splitlines() if line[:1] != " "]
    assert labels == ["scene", "effects", "time", "energy", "impacts", "health"]  # health: issue 17


def test_repr_is_short():
    r = run_chatter()
    text = repr(r)
    assert len(text) < 200 and "flight" in text and "fake_chatter" in text and "21 frames" in text
    assert len(repr(r.impacts)) < 80 and len(repr(r.impact_histogram)) < 120 and len(repr(r.parts)) < 80


def test_the_scene_is_rebuilt_once(monkeypatch):
    r = run_fake()
    calls = []
    from_dict = Scene.from_dict
    monkeypatch.setattr(Scene, "from_dict", classmethod(lambda cls, d: calls.append(1) or from_dict(d)))
    assert r.scene is r.scene and r.scene == flight()
    assert len(calls) == 1
