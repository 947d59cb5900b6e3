"""The effects beyond contact as a whole: compiled out when absent, changing nothing at zero
strength, their cost reported, their bundled scenes running and drawn."""
from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

import drumsim
from drumsim.effects import EFFECTS
from drumsim.fields import Electrostatics, Fluid, LineMagnet, Magnetics
from drumsim.testing import short

FIELD_EFFECTS = ("drag", "electrostatic", "magnetic")
NEW_SCENES = ("wet_barrel", "charged_media", "magnetic_finishing")


def small_rolling():
    scene = drumsim.load_scene("rolling")
    return short(scene, settle=0.02)


def test_effects_are_registered_with_their_modules():
    import importlib

    for name in FIELD_EFFECTS:
        module = importlib.import_module(f"drumsim.effects.{EFFECTS[name].module}")
        assert module.__doc__ and EFFECTS[name].summary
        for backend in ("hertz", "pymunk"):
            assert name in drumsim.get_backend(backend).supported_effects


@pytest.mark.parametrize("extra", [
    # drag in a vacuum (no density, no viscosity), and balls of no susceptibility in a field
    dict(effects=("drag", "magnetic"), fluid=Fluid("vacuum", density=0.0, viscosity=0.0),
         magnetic=Magnetics({"media": 0.0}, field=(0.02, 0.05), gradient=((1.0, 0.3), (0.3, -1.0)),
                            magnets=(LineMagnet((0.0, -0.15), (0.0, 80.0)),), dipoles=True)),
    # uncharged balls in a field, and no charged surface
    dict(effects=("electrostatic",), electrostatic=Electrostatics(charges={"media": 0.0}, field=(1e5, -2e5))),
], ids=["drag+magnetic", "electrostatic"])
def test_an_effect_at_zero_strength_changes_nothing_on_hertz(extra):
    """The bundled rolling drum with drag, electrostatic or magnetic forces at zero strength runs
    bit-identically to the drum without them (the terms add exact zeros, and change no step)."""
    base = small_rolling()
    extra = dict(extra)
    scene = dataclasses.replace(base, effects=base.effects + extra.pop("effects"), **extra)
    a, b = (drumsim.run(s, duration=0.02, frame_dt=0.01, progress=False) for s in (base, scene))
    assert a.meta["dt"] == b.meta["dt"]
    for field in ("positions", "velocities", "angles", "spins", "chamber_work", "elastic_energy"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.all(b.effect_work == 0.0) and np.all(np.isnan(a.effect_work))


def test_an_absent_effect_is_compiled_out():
    """A scene without the effects passes None for them: the compiled step's signature says so,
    one specialisation per set of effects (hertz_kernels' docstring)."""
    from drumsim.backends import hertz_kernels as k

    drumsim.run(small_rolling(), duration=0.001, frame_dt=0.001, progress=False)
    sigs = [s for s in k.run_steps.signatures]
    plain = [s for s in sigs if all(str(t) == "none" for t in s[-5:-1])]  # lub, drag, elec, magn
    assert plain, sigs


@pytest.mark.parametrize("name", NEW_SCENES)
def test_bundled_effect_scenes_run_and_export_gifs(tmp_path, name):
    """Each new bundled scene runs (hertz, briefly) with every effect it lists, says what each cost,
    keeps its energy books, and draws a GIF."""
    from PIL import Image

    scene = short(drumsim.load_scene(name), settle=0.01)
    res = drumsim.run(scene, duration=0.01, frame_dt=0.005, progress=False)
    meta = res.meta
    assert meta["effects_ran"] == list(scene.effects)
    cost = meta["effect_cost"]
    assert set(cost) == {e for e in scene.effects if e in ("gravity", "contact", *FIELD_EFFECTS)} | {"other"}
    assert all(v >= 0.0 for v in cost.values()) and sum(cost.values()) == pytest.approx(1.0)
    assert all(cost[e] > 0.0 for e in scene.effects if e in FIELD_EFFECTS)
    assert np.all(np.isfinite(res.effect_work))
    path = drumsim.export_gif(res, tmp_path / f"{name}.gif", size=(120, 120))
    with Image.open(path) as im:
        assert im.n_frames == res.n_frames


def test_pymunk_reports_the_cost_of_each_effect():
    scene = short(drumsim.load_scene("magnetic_finishing"), settle=0.01)
    res = drumsim.run(scene, backend="pymunk", duration=0.05, frame_dt=0.01, progress=False)
    cost = res.meta["effect_cost"]
    assert {"drag", "magnetic", "contact", "other"} == set(cost)
    assert sum(cost.values()) == pytest.approx(1.0) and min(cost.values()) >= 0.0


def test_effect_work_survives_a_checkpoint(tmp_path):
    """A run interrupted at a checkpoint and resumed gives the charges and the effects' work of
    the run straight through."""
    scene = short(drumsim.load_scene("charged_media"), settle=0.01)
    whole = drumsim.run(scene, duration=0.004, frame_dt=0.002, progress=False)
    part = drumsim.run(scene, duration=0.002, frame_dt=0.002, progress=False, checkpoint=tmp_path / "c.npz")
    resumed = drumsim.run(resume=tmp_path / "c.npz", duration=0.004, progress=False)
    assert part.n_frames == 2
    np.testing.assert_array_equal(resumed.effect_work, whole.effect_work)
    assert resumed.meta["electrostatic"]["final_charges"] == whole.meta["electrostatic"]["final_charges"]


def test_the_health_monitor_counts_the_effects_work():
    """A field that speeds the balls up does work: the energy budget takes it in, so that a turning
    magnetic field (magnetic_finishing) is not taken for energy made from nothing."""
    from drumsim.backends.base import Frame
    from drumsim.errors import HealthError
    from drumsim.health import HealthMonitor, energy_scale
    from drumsim.initial import initial_balls

    scene = drumsim.load_scene("magnetic_finishing")
    balls = initial_balls(scene, 0)
    n = len(balls.radii)
    m = scene.motion

    def frame(t, speed, effect_work):
        v = np.zeros((n, 2))
        v[:, 0] = speed
        return Frame(t, balls.positions, v, np.zeros(n), np.zeros(n), float(m.angle(t)),
                     np.asarray(m.offset(t), float), 0.0, np.zeros(2), elastic_energy=0.0, chamber_work=0.0,
                     effect_work=effect_work)

    scale = energy_scale(scene, balls.masses)
    speed = np.sqrt(2 * 0.2 * scale / balls.masses.sum())  # kinetic energy: a fifth of the scale
    gained = 0.5 * balls.masses.sum() * speed ** 2
    backend = types.SimpleNamespace(dt=1e-6)  # the monitor reads the step for its advice only
    ok = HealthMonitor(scene, balls, backend)
    ok.check(frame(0.0, 0.0, 0.0))
    ok.check(frame(0.1, speed, gained))
    assert ok.worst["energy_error"] < 1e-12  # the budget balances to round-off
    blind = HealthMonitor(scene, balls, backend)
    blind.check(frame(0.0, 0.0, math.nan))
    with pytest.raises(HealthError, match="made from nothing"):  # without it: 20 % of the scale from nothing
        blind.check(frame(0.1, speed, math.nan))


def test_free_rigid_parts_with_a_field_effect_are_refused():
    """The fluid and the fields act on the balls only: a free part would move as if they were absent."""
    scene = drumsim.load_scene("free_parts")
    with pytest.raises(drumsim.SceneError, match="act on the balls only, not on rigid parts"):
        dataclasses.replace(scene, effects=(*scene.effects, "drag"), fluid=Fluid("water", 998.0, 1.0e-3))
