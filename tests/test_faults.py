"""Runs survive faults (issue 17): checkpoints fingerprinted and written atomically, resumes exact
and refused when they do not belong, Ctrl-C while settling, bad files and paths, budgets, the
health monitor stopping loudly with what to change. Hertz runs here are tiny drums of a few balls
and a few hundredths of a second: what is tested is the bookkeeping, on the real backend."""
from __future__ import annotations

import dataclasses
import importlib
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import drumsim
from drumsim import (Chamber, FrameRecorder, InitialState, Motion, RadiusDistribution, Rotation, Scene, Species)
from drumsim.backends.base import Backend, Frame
from drumsim.cli import main
from drumsim.errors import (BackendError, BudgetError, DrumsimError, HealthError, ResultFileError, RunError,
                            SceneError)
from drumsim.health import HealthLimits
from drumsim.result import Impacts, load_result

ROOT = Path(__file__).resolve().parents[1]


def tiny(name="tiny", count=8, rpm=60.0, settle=0.01, material="plastic_media", radius=0.02, ball=0.003) -> Scene:
    """A small turning drum of a few plastic balls: hertz steps it in well under a second."""
    return Scene(name=name, chamber=Chamber(radius=radius, material="steel"),
                 species=(Species("media", RadiusDistribution.fixed(ball), material, count=count),),
                 motion=Motion(rotation=Rotation.from_rpm(rpm)), initial=InitialState(settle_time=settle),
                 effects=("gravity", "contact", "friction"), duration=0.04, frame_dt=0.005)


def run(scene=None, **kw):
    kw.setdefault("progress", False)
    return drumsim.run(tiny() if scene is None else scene, **kw)


FIELDS = ("positions", "velocities", "angles", "spins", "chamber_work", "elastic_energy", "times")


def assert_identical(a, b):
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.impact_histogram.count() == b.impact_histogram.count()
    for name in ("time", "i", "j", "normal_speed"):
        assert np.array_equal(getattr(a.impacts, name), getattr(b.impacts, name)), name


# ---------------------------------------------------------------------------------------------
# Checkpoints: one file, fingerprinted, refused when it does not belong


def _arrays(path):
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _write(path, arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def test_a_checkpoint_holds_its_state_and_resumes_exactly(tmp_path):
    whole = run()
    ck = tmp_path / "ck.npz"
    drumsim.run(tiny(), duration=0.02, checkpoint=ck, progress=False)
    data = _arrays(ck)
    assert "state_json" in data and any(k.startswith("state.") for k in data)
    assert not (tmp_path / "ck.state.npz").exists()
    resumed = drumsim.run(resume=ck, duration=0.04, progress=False)
    assert_identical(resumed, whole)


def test_another_runs_state_is_refused_not_crashed_on(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    run(checkpoint=a, duration=0.02)
    run(tiny("other", rpm=90.0), checkpoint=b, duration=0.02)  # same ball count, another scene
    mixed = {k: v for k, v in _arrays(a).items() if not k.startswith("state")}
    mixed.update({k: v for k, v in _arrays(b).items() if k.startswith("state")})
    _write(a, mixed)
    with pytest.raises(RunError, match="belongs to another run"):
        drumsim.run(resume=a, progress=False)
    # the layout before issue 17, a state beside the frames, copied from another scene: the
    # restored backend does not give back the checkpoint's last frame
    _write(a, {k: v for k, v in mixed.items() if not k.startswith("state")})
    _write(tmp_path / "a.state.npz", {k[6:]: v for k, v in _arrays(b).items() if k.startswith("state.")})
    with pytest.raises(RunError, match="does not give back its last frame"):
        drumsim.run(resume=a, progress=False)
    # ... or, with another number of balls, is refused before any kernel reads it
    c = tmp_path / "c.npz"
    run(tiny("more", count=12), checkpoint=c, duration=0.02)
    _write(tmp_path / "a.state.npz", {k[6:]: v for k, v in _arrays(c).items() if k.startswith("state.")})
    with pytest.raises(BackendError, match="another scene's state"):
        drumsim.run(resume=a, progress=False)


@pytest.mark.parametrize("key", ["nb_j", "wc_s"])
def test_a_state_whose_lists_point_past_the_scene_is_refused_before_the_kernels_read_it(tmp_path, key):
    # a hand-edited or corrupted state of the right shapes: its neighbour (wall) list names a ball
    # (surface) this scene does not have, which the kernels would read out of bounds (the SIGSEGV of
    # issue 17); the layout before issue 17 (state beside the frames, no fingerprint) reaches restore
    a = tmp_path / "a.npz"
    run(checkpoint=a, duration=0.02)
    data = _arrays(a)
    _write(a, {k: v for k, v in data.items() if not k.startswith("state")})
    state = {k[6:]: v.copy() for k, v in data.items() if k.startswith("state.")}
    used = state["nb_start"][-1] if key == "nb_j" else int(state["wc_n"].max())
    assert used > 0  # the settled bed has contacts listed, so the edit lands in the used part
    if key == "nb_j":
        state["nb_j"][0] = 10_000
    else:
        state["wc_s"][int(np.argmax(state["wc_n"])), 0] = 10_000
    _write(tmp_path / "a.state.npz", state)
    with pytest.raises(BackendError, match="neighbour or wall lists do not fit"):
        drumsim.run(resume=a, progress=False)


def test_a_stale_state_is_refused(tmp_path):
    early, late = tmp_path / "early.npz", tmp_path / "late.npz"
    run(checkpoint=early, duration=0.01)
    run(checkpoint=late, duration=0.02)
    stale = {k: v for k, v in _arrays(late).items() if not k.startswith("state")}
    stale.update({k: v for k, v in _arrays(early).items() if k.startswith("state")})
    _write(late, stale)
    with pytest.raises(RunError, match="stale state"):
        drumsim.run(resume=late, progress=False)


@pytest.mark.parametrize("given, needle", [
    (dict(scene="rolling"), "scene 'rolling'"),
    (dict(backend="pymunk"), "backend 'pymunk'"),
    (dict(seed=5), "seed 5"),
    (dict(options={"chunk": 7}), "options"),
    (dict(frame_dt=0.01), "frame_dt 0.01"),
    (dict(dt=1e-6), "dt 1e-06"),
])
def test_values_that_conflict_with_the_checkpoint_are_refused(tmp_path, given, needle):
    ck = tmp_path / "ck.npz"
    run(checkpoint=ck, duration=0.01)
    with pytest.raises(RunError, match="conflict|A resumed run continues") as info:
        drumsim.run(resume=ck, progress=False, **given)
    assert needle in str(info.value)


def test_the_checkpoints_own_values_are_accepted_beside_resume(tmp_path):
    ck = tmp_path / "ck.npz"
    run(checkpoint=ck, duration=0.01, seed=3)
    r = drumsim.run(tiny(), backend="hertz", seed=3, frame_dt=0.005, resume=ck, progress=False)
    assert r.meta["complete"] and r.meta["seed"] == 3


def test_the_cli_refuses_conflicting_values_with_resume(tmp_path, capsys):
    ck = tmp_path / "ck.npz"
    run(checkpoint=ck, duration=0.01)
    assert main(["run", "--resume", str(ck), "--seed", "4", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drumsim: error:") and "seed 4" in err and "Traceback" not in err
    assert main(["run", "--resume", str(ck), "--backend", "pymunk", "--no-progress"]) == 2
    assert "backend 'pymunk'" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# Exact resume, and options that only affect speed


def test_hertz_resumes_bit_identically_from_every_frame(tmp_path, monkeypatch):
    """A kill can leave the last checkpoint written at any frame: resuming from each gives the
    uninterrupted run, bit for bit, impact rows and histogram included (no duplicates)."""
    run_module = importlib.import_module("drumsim.run")  # the module; drumsim.run is the function
    whole = run()
    saved = []
    save = run_module.save_checkpoint

    def keep(path, result, state):
        out = save(path, result, state)
        copy = tmp_path / f"at{result.n_frames}.npz"
        shutil.copy(out, copy)
        saved.append(copy)
        return out

    monkeypatch.setattr(run_module, "save_checkpoint", keep)
    run(checkpoint=tmp_path / "ck.npz", checkpoint_every=0.005)
    monkeypatch.undo()
    assert len(saved) >= 7
    for ck in saved:
        resumed = drumsim.run(resume=ck, progress=False)
        assert_identical(resumed, whole)


def test_options_that_only_affect_speed_do_not_change_results(monkeypatch):
    from drumsim.backends.hertz import HertzBackend

    ref = run(options={"chunk": 2000})
    for chunk in (1, 7, 777):
        assert_identical(run(options={"chunk": chunk}), ref)
    # buffers that start tiny and grow mid-call (impact rows, neighbour pairs)
    init = HertzBackend.__init__

    def small_buffers(self, *a, **kw):
        init(self, *a, **kw)
        self.imp = np.zeros((1, 7))
        for name in ("nb_j", "nb_h", "nb_on"):
            setattr(self, name, getattr(self, name)[:2].copy())
        self._spare = None

    monkeypatch.setattr(HertzBackend, "__init__", small_buffers)
    assert_identical(run(), ref)


def test_free_flight_does_not_depend_on_the_chunk():
    scene = dataclasses.replace(drumsim.load_scene("free_flight"), effects=("gravity",))
    a = drumsim.run(scene, options={"chunk": 2000}, progress=False)
    b = drumsim.run(scene, options={"chunk": 3}, progress=False)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)


def test_pymunk_resume_is_exact_to_the_checkpoint_and_close_after(tmp_path):
    """pymunk keeps its solver's warm-start impulses out of reach: a resume starts without them, so
    it agrees with the uninterrupted run to the solver's tolerance (measured in the note of issue 17)."""
    scene = tiny(count=20)
    whole = drumsim.run(scene, backend="pymunk", progress=False)
    ck = tmp_path / "ck.npz"
    drumsim.run(scene, backend="pymunk", duration=0.02, checkpoint=ck, progress=False)
    resumed = drumsim.run(resume=ck, progress=False, duration=0.04)
    k = load_result(ck).n_frames
    assert np.array_equal(resumed.positions[:k], whole.positions[:k])
    # the next frame: 5 ms = 25 steps later, within a thousandth of a radius
    assert np.abs(resumed.positions[k] - whole.positions[k]).max() < 1e-3 * 0.003


# ---------------------------------------------------------------------------------------------
# Atomic writes, kills, bad files


def test_a_failed_write_leaves_the_previous_file_whole(tmp_path, monkeypatch):
    path = tmp_path / "r.npz"
    first = run(duration=0.01)
    first.save(path)
    import drumsim.result as result_module

    def half_then_fail(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt

    monkeypatch.setattr(result_module.np, "savez_compressed", half_then_fail)
    with pytest.raises(KeyboardInterrupt):
        run(duration=0.02).save(path)
    monkeypatch.undo()
    assert load_result(path).n_frames == first.n_frames
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]  # no temporary file left


CHILD = textwrap.dedent("""
    import os, sys, time, numpy as np
    sys.path.insert(0, {root!r})
    import drumsim, drumsim.result as res
    sys.path.insert(0, {tests!r})
    from test_faults import tiny
    writes = [0]
    real = np.savez_compressed
    def slow(fh, **arrays):
        writes[0] += 1
        if writes[0] == 3:       # the third checkpoint: write half of it, then hang (a slow disk)
            fh.write(b"PK\\x03\\x04 half")
            fh.flush()
            open({flag!r}, "w").close()
            time.sleep(60)
        return real(fh, **arrays)
    res.np.savez_compressed = slow
    drumsim.run(tiny(), checkpoint={ck!r}, checkpoint_every=0.005, progress=False)
""")


def test_a_kill_during_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path):
    ck, flag = tmp_path / "ck.npz", tmp_path / "writing"
    code = CHILD.format(root=str(ROOT), tests=str(ROOT / "tests"), flag=str(flag), ck=str(ck))
    child = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.time() + 300
        while not flag.exists():
            assert child.poll() is None, "the child ended before the third checkpoint"
            assert time.time() < deadline
            time.sleep(0.05)
        child.send_signal(signal.SIGKILL)
        child.wait()
    finally:
        if child.poll() is None:
            child.kill()
    kept = load_result(ck)
    assert kept.n_frames == 2  # the second checkpoint (frames 0, 1), whole
    assert_identical(drumsim.run(resume=ck, progress=False), run())


@pytest.mark.parametrize("content", [b"", b"x" * 1000, b"PK\x03\x04" + b"\0" * 100, "truncate"])
def test_truncated_or_corrupted_files_give_drumsims_error(tmp_path, content, capsys):
    path = tmp_path / "bad.npz"
    if content == "truncate":
        run(duration=0.01).save(path)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    else:
        path.write_bytes(content)
    with pytest.raises(ResultFileError, match="not a readable drumsim result|not a drumsim result"):
        load_result(path)
    with pytest.raises(ResultFileError):
        drumsim.run(resume=path, progress=False)
    assert main(["run", "--resume", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drumsim: error:") and "Traceback" not in err


def test_a_missing_file_or_a_folder_gives_drumsims_error(tmp_path):
    with pytest.raises(ResultFileError, match="no such result file"):
        load_result(tmp_path / "none.npz")
    with pytest.raises(ResultFileError, match="not a file"):
        load_result(tmp_path)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ResultFileError, match="not a drumsim result"):
        load_result(tmp_path / "other.npz")


# ---------------------------------------------------------------------------------------------
# Ctrl-C while settling


def test_ctrl_c_while_settling_returns_and_the_checkpoint_restarts(tmp_path, monkeypatch):
    from drumsim.backends.hertz import HertzBackend

    def interrupted(self, duration):
        raise KeyboardInterrupt

    settle = HertzBackend.settle
    monkeypatch.setattr(HertzBackend, "settle", interrupted)
    ck = tmp_path / "ck.npz"
    with pytest.warns(UserWarning, match="while settling"):
        partial = run(checkpoint=ck)
    assert partial.n_frames == 0 and partial.meta["interrupted"] and not partial.meta["complete"]
    monkeypatch.setattr(HertzBackend, "settle", settle)
    assert_identical(drumsim.run(resume=ck, progress=False), run())


# ---------------------------------------------------------------------------------------------
# Budgets, output paths, the command line


def test_a_plan_past_the_budget_is_refused_with_its_estimate(monkeypatch):
    plan_module = importlib.import_module("drumsim.plan")  # the module; drumsim.plan is the function
    monkeypatch.setattr(plan_module, "BUDGET", plan_module.Budget(steps=1000))
    with pytest.raises(BudgetError, match=r"steps \(dt = .* budget 1e\+03\).*allow_long=True") as info:
        run()
    assert "steps" in str(info.value)
    assert run(allow_long=True).meta["complete"]
    p = drumsim.plan(tiny(), calibrate=False)
    assert p.over_budget and "budget" in str(p)


def test_runaway_scenes_are_refused_before_they_start():
    # 1e6 s of settling: 1e10 steps; the budget says so before a step is taken
    with pytest.raises(BudgetError, match="steps"):
        run(dataclasses.replace(tiny(), initial=InitialState(settle_time=1e6)))
    # 290 000 balls from a fill (radius ratio 1000): refused before placing them
    big = Scene(name="powder", chamber=Chamber(radius=0.1),
                species=(Species("p", RadiusDistribution.fixed(1e-4), "glass", fill=0.35),))
    with pytest.raises(BudgetError, match="balls"):
        drumsim.run(big, progress=False)
    with pytest.raises(BudgetError, match="balls"):
        drumsim.plan(big)
    # 1e7 frames of 8 balls: 9 GB in memory, past the budget (and so are its 2e9 steps)
    with pytest.raises(BudgetError, match="in memory.*FrameRecorder"):
        run(tiny(count=8), duration=1000.0, frame_dt=1e-4)


def test_memory_stays_bounded_when_frames_are_streamed(tmp_path, monkeypatch):
    plan_module = importlib.import_module("drumsim.plan")
    # 9 frames of 8 balls: 8.3 kB with the frames in memory, 4.9 kB streamed (series and histogram)
    monkeypatch.setattr(plan_module, "BUDGET", plan_module.Budget(memory=6000))
    with pytest.raises(BudgetError, match="in memory"):
        run()
    streamed = run(recorders=[FrameRecorder(path=tmp_path / "frames")])
    assert streamed.meta["complete"] and isinstance(streamed.positions, np.memmap)


def test_output_paths_are_checked_before_the_run(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(drumsim, "run", lambda *a, **k: calls.append(1))
    for bad in (["--out", str(tmp_path / "no" / "such" / "dir" / "r.npz")], ["--out", str(tmp_path)],
                ["--gif", str(tmp_path / "missing" / "a.gif")], ["--checkpoint", str(tmp_path)]):
        assert main(["run", "free_flight", "--no-progress", *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("drumsim: error:") and "Traceback" not in err
    assert not calls  # refused before any run started
    monkeypatch.undo()
    with pytest.raises(RunError, match="folder"):
        drumsim.run(tiny(), checkpoint=tmp_path, progress=False)


@pytest.mark.parametrize("args, needle", [
    (["--seed", "-1"], "seed -1"),
    (["--option", "impact_speed=Infinity"], "impact_speed"),
    (["--option", "chunk=0"], "chunk"),
    (["--duration", "nan"], "duration"),
    (["--frame-dt", "1e-300"], "frame_dt"),
])
def test_bad_command_lines_end_in_drumsims_error(capsys, args, needle):
    assert main(["run", "wall_impact", "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drumsim: error:") and needle in err and "Traceback" not in err


def test_bad_scene_files_end_in_drumsims_error(tmp_path, capsys):
    folder = tmp_path / "scene_dir"
    folder.mkdir()
    latin = tmp_path / "latin.toml"
    latin.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    deep = tmp_path / "deep.toml"
    deep.write_text("name = 'x'\nduration = " + "[" * 5000 + "]" * 5000 + "\n")
    for path, needle in ((folder, "folder"), (latin, "not UTF-8"), (deep, "deeply")):
        with pytest.raises(SceneError, match=needle):
            drumsim.load_scene(path)
        assert main(["run", str(path), "--no-progress"]) == 2
        assert "Traceback" not in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# The health monitor


def test_a_step_forced_above_the_stable_limit_is_caught(tmp_path):
    from drumsim.backends.hertz import HertzBackend, time_step_limits
    from drumsim.initial import initial_balls

    scene = tiny(count=12)
    limit = time_step_limits(scene, initial_balls(scene))["dt_limit"]
    with pytest.raises(HealthError) as info:
        run(scene, dt=8 * limit, options={"debug_unchecked_dt": True}, duration=0.2)
    message = str(info.value)
    assert "run health" in message and "above the stable limit" in message and f"{limit:.4g}" in message
    health = info.value.partial_result.meta["health"]
    assert health["breach"] in ("overlap", "non-finite", "energy")
    assert health["max_overlap"] > 0.25 or health["non_finite"] or health["energy_error"] > 0.05
    assert issubclass(HealthError, DrumsimError) and HertzBackend.name == "hertz"
    (tmp_path / "forced_unstable_message.txt").write_text(message)


class Teleport(Backend):
    """A backend that is fine until ``at`` seconds, then does what ``fault`` says: 'escape' (ball 2
    jumps outside the drum), 'nan' (ball 1's velocity becomes NaN) or 'energy' (every ball speeds up
    with no work done)."""

    name = "fake_teleport"
    supported_effects = frozenset({"gravity", "contact", "friction"})
    provides = frozenset({"chamber_work", "elastic_energy"})
    fault, at = "escape", 0.02

    def __init__(self, scene, balls, *, dt=None, options=None):
        super().__init__(scene, balls, dt=dt, options=options)
        self.x, self.v, self.t = balls.positions.copy(), np.zeros_like(balls.positions), 0.0

    dt = property(lambda self: 1e-3)
    time = property(lambda self: self.t)
    steps = property(lambda self: int(round(self.t / 1e-3)))

    def settle(self, duration):
        self.t = 0.0

    def advance(self, t_end):
        self.t = t_end
        if self.t >= self.at:
            if self.fault == "escape":
                self.x[2] = (0.5, 0.5)
            elif self.fault == "nan":
                self.v[1] = np.nan
            else:
                self.v[:] = 3.0

    def frame(self):
        n = len(self.x)
        return Frame(self.t, self.x.copy(), self.v.copy(), np.zeros(n), np.zeros(n), 0.0, np.zeros(2), 0.0,
                     np.zeros(2), elastic_energy=0.0, chamber_work=0.0)


@pytest.mark.parametrize("fault, needle", [("escape", "ball 2 .* left the chamber"),
                                           ("nan", "velocities of ball 1 .* became non-finite"),
                                           ("energy", "energy budget broke")])
def test_the_monitor_stops_a_run_that_goes_wrong_and_keeps_its_frames(monkeypatch, fault, needle):
    from drumsim.backends import BACKENDS

    monkeypatch.setitem(BACKENDS, Teleport.name, f"{__name__}:Teleport")
    monkeypatch.setattr(Teleport, "fault", fault)
    with pytest.raises(HealthError, match=needle) as info:
        run(backend="fake_teleport")
    message = str(info.value)
    assert "t = 0.02 s" in message and "What to change" in message
    partial = info.value.partial_result
    assert partial.n_frames == 5 and partial.meta["health"]["breach"] == info.value.breach.kind
    # health=False records the figures and lets the run go on
    r = run(backend="fake_teleport", health=False)
    assert r.meta["complete"] and r.meta["health"]["breach"] == info.value.breach.kind


def test_every_result_records_its_health(backend):
    r = drumsim.run(tiny(), backend=backend, progress=False)
    h = r.meta["health"]
    assert h["frames"] == r.n_frames and not h["non_finite"] and h["escaped"] == 0
    assert 0 < h["max_overlap"] < 0.25 and 0 <= h["energy_error"] < 0.05
    assert h["limits"]["overlap"] == 0.25


def test_pymunk_has_the_same_health_check():
    with pytest.raises(HealthError, match="step_fraction") as info:
        run(backend="pymunk", health=HealthLimits(overlap=1e-6))
    assert info.value.breach.kind == "overlap"


def test_pymunk_says_when_the_stiffness_it_ignores_would_matter():
    soft = dataclasses.replace(drumsim.PRESETS["plastic_media"], name="gel", youngs_modulus=1e5)
    with pytest.warns(UserWarning, match="ignores the contacts' stiffness"):
        r = run(dataclasses.replace(tiny(), materials=(soft,), species=(
            dataclasses.replace(tiny().species[0], material="gel"),)), backend="pymunk")
    assert "stiffness" in r.meta["ignored"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert run(backend="pymunk").meta["ignored"] is None  # plastic media on steel: rigid enough


def test_placement_keeps_out_of_lifter_bars_and_parts():
    from drumsim.geometry import to_body_frame
    from drumsim.initial import scene_geometry

    base = drumsim.load_scene("hexagonal_barrel")
    wide = dataclasses.replace(base.chamber.lifters[0], width=0.03)
    scene = dataclasses.replace(base, chamber=dataclasses.replace(base.chamber, lifters=(wide,)))
    balls = drumsim.initial_balls(scene)
    geom = scene_geometry(scene)
    assert len(geom.bars) == 3
    body = to_body_frame(balls.positions, float(scene.motion.angle(0.0)), scene.motion.offset(0.0))
    assert geom.inside(body).all()
    clearance, _ = geom.nearest(body)
    assert np.all(clearance >= balls.radii)  # no ball touches a surface at placement
    # a ball centre in a bar is outside the chamber
    centre = geom.bars[0].mean(axis=0)
    assert not geom.inside(centre[None])[0]


@pytest.mark.parametrize("name", ["rolling", "part_in_drum", "planetary_barrel", "cataracting"])
def test_every_fill_validation_accepts_is_placed(name):
    """For a bed of one size class (every radius within 20 % of the largest: every bundled drum but
    the hexagonal barrel) validation refuses exactly what placement cannot place."""
    base = drumsim.load_scene(name)
    for fill in (0.5, 0.7, 0.8, 0.83, 0.85):
        species = tuple(dataclasses.replace(s, fill=fill) if s.fill is not None else s for s in base.species)
        try:
            scene = dataclasses.replace(base, species=species)
        except SceneError as exc:
            assert "cannot fit" in str(exc) and ("room for only" in str(exc) or "allowed: at most" in str(exc))
            continue
        assert drumsim.initial_balls(scene).n == scene.n_balls


def test_placement_of_several_size_classes_says_how_much_fits():
    base = drumsim.load_scene("hexagonal_barrel")  # media of 3.5-4.5 mm (two classes) and 9 mm parts
    species = (dataclasses.replace(base.species[0], fill=0.7), base.species[1])
    with pytest.raises(SceneError, match=r"cannot fit: \d+ balls .* only \d+ are free .* lower count or fill"):
        drumsim.initial_balls(dataclasses.replace(base, species=species))


def test_a_fill_of_exactly_the_limit_is_not_refused_by_rounding():
    from drumsim.scene import MAX_FILL

    scene = Scene(name="full", chamber=Chamber(radius=0.05),
                  species=(Species("m", RadiusDistribution.uniform(0.00095, 0.00105), "glass", fill=MAX_FILL),))
    assert scene.n_balls > 0
