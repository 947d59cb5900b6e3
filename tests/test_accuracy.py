"""The accuracy-versus-cost study, softening, the integrator's order, the advisor and the presets.

References: Johnson, Contact Mechanics (1985), 11.1: an elastic Hertz impact at closing speed v lasts
t_c = 2 (delta_max / v) int_0^1 (1 - u^(5/2))^(-1/2) du = (4/5) B(2/5, 1/2) delta_max / v with
delta_max = (5 m* v^2 / (4 N0))^(2/5), N0 = (4/3) E* sqrt(R*), so that t_c goes as
(m*^2 / (R* E*^2 v))^(1/5) = E*^(-2/5) (...)^(1/5): softening E by k lengthens it by k^(2/5) (the
issue's k^(1/5) is the exponent of 1 / v, not of E); the Tsuji damping, whose coefficient is a
function of e alone, keeps the restitution.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import drumsim
from drumsim import accuracy
from drumsim.accuracy import AccuracyStudy, Setting, accuracy_cost, advise, load_study
from drumsim.effects.contact import effective_modulus, hertz_max_overlap, hertz_stiffness
from drumsim.errors import DrumsimError, SceneError

R, E, NU, V = 0.01, 48e9, 0.2, 10.0  # the wall_impact scene: a glass ball at 10 m/s on a glass wall


def _exact_contact_time(e_modulus: float, speed: float) -> float:
    from scipy.special import beta

    m = drumsim.load_scene("wall_impact").materials[0].density * 4 / 3 * math.pi * R ** 3
    n0 = hertz_stiffness(effective_modulus(e_modulus, NU, e_modulus, NU), R)
    return 0.8 * beta(0.4, 0.5) * hertz_max_overlap(m, n0, speed) / speed


def _impact(scene, speed, gap, dt=None):
    """Contact time [s] and restitution of one impact of the ball on the wall (free flight before
    and after is exact, so the contact's entry and exit times follow from the start and the end)."""
    ball = drumsim.Ball("glass", position=(-R - gap, 0.0), velocity=(speed, 0.0))
    t_end = gap / speed + 3 * _exact_contact_time(scene.materials[0].modulus, speed)
    scene = dataclasses.replace(scene, initial=drumsim.InitialState(balls=(ball,)), duration=t_end, frame_dt=t_end)
    r = drumsim.run(scene, dt=dt, progress=False)
    x, v = r.positions[-1, 0, 0], r.velocities[-1, 0, 0]
    return r.times[-1] - (x + R) / v - gap / speed, -v / speed


def _with_restitution(scene, e):
    return dataclasses.replace(scene, materials=tuple(dataclasses.replace(m, restitution=e) for m in scene.materials))


def test_verlet_contact_time_error_falls_as_the_step_squared():
    """Velocity Verlet is second order: an elastic impact's contact-time error falls 4x per halving
    of the step (log-log slope 2), averaged over three phases of the impact against the step grid."""
    scene = drumsim.load_scene("wall_impact")
    tc = _exact_contact_time(E, V)
    fractions = np.array([0.04, 0.02, 0.01, 0.005])
    errors = [np.mean([abs(_impact(scene, V, gap, f * tc)[0] / tc - 1) for gap in (1.0e-4, 1.5e-4, 2.0e-4)])
              for f in fractions]
    slope = np.polyfit(np.log(fractions), np.log(errors), 1)[0]
    # 1.9-2.1: the phase of the entry step adds an O(dt^2.5) term (the force's derivative grows as
    # sqrt(delta) from contact), measured slope 2.00; a first-order error would give 1
    assert 1.9 < slope < 2.1, (slope, errors)
    assert errors[-1] < 2e-5  # and it is small: 1.3e-5 measured at 0.005 t_c


@pytest.mark.parametrize("k", [10.0, 100.0, 1000.0])
def test_softening_lengthens_the_contact_time_by_k_to_the_two_fifths_and_keeps_the_restitution(k):
    """At 1 m/s (E / 1000 then overlaps 11 % of the radius) with each scene's automatic step."""
    elastic = drumsim.load_scene("wall_impact")
    soft = drumsim.soften(elastic, k)
    assert soft.materials[0].modulus == pytest.approx(E / k)
    # the gap scaled with the step (which follows t_c), so that both impacts start at one phase of
    # the step grid: the same dimensionless impact, up to round-off
    gap, scale = 1e-4, k ** 0.4
    tc_real, _ = _impact(elastic, 1.0, gap)
    tc_soft, _ = _impact(soft, 1.0, gap * scale)
    assert tc_soft / tc_real == pytest.approx(k ** 0.4, rel=1e-6)
    # 1e-3: a contact time is within 2e-4 of Hertz's at the automatic step (the test above)
    assert tc_soft == pytest.approx(_exact_contact_time(E / k, 1.0), rel=1e-3)
    for e in (0.3, 0.8):
        _, e_real = _impact(_with_restitution(elastic, e), 1.0, gap)
        _, e_soft = _impact(_with_restitution(soft, e), 1.0, gap * scale)
        assert e_soft == pytest.approx(e_real, rel=1e-6)
        # 1 %: the isolated-impact tolerance of the restitution tests
        assert e_soft == pytest.approx(e, rel=0.01)


def test_soften_keeps_rigid_surfaces_and_refuses_bad_factors():
    scene = drumsim.load_scene("rolling")
    rigid = dataclasses.replace(scene, materials=tuple(
        dataclasses.replace(m, youngs_modulus="rigid") if m.name == "rubber_liner" else m for m in scene.materials))
    soft = drumsim.soften(rigid, 100)
    mats = {m.name: m for m in soft.materials}
    assert mats["rubber_liner"].is_rigid
    assert mats["plastic_media"].modulus == pytest.approx(3.5e9 / 100)
    assert soft.name == "rolling (E / 100)"
    assert drumsim.soften(scene, 1) == scene
    only = {m.name: m for m in drumsim.soften(scene, 10, materials=("rubber_liner",)).materials}
    assert only["plastic_media"].modulus == 3.5e9 and only["rubber_liner"].modulus == pytest.approx(1e6)
    for bad in (0.5, math.inf, True, "10"):
        with pytest.raises(SceneError, match="soften: factor"):
            drumsim.soften(scene, bad)
    with pytest.raises(SceneError, match="not in the scene"):
        drumsim.soften(scene, 10, materials=("steel",))
    soft.to_toml()  # a softened scene is still a scene file


def test_default_settings_are_distinct_effective_settings_on_the_bundled_drums():
    """No two rows of the sweep are one run: each builds to its own step / softening / knobs."""
    from drumsim.backends import get_backend
    from drumsim.fidelity import effective_key

    for name in ("rolling", "cataracting", "part_in_drum"):
        scene = drumsim.load_scene(name)
        keys = []
        for s in [accuracy.REFERENCE, *accuracy.default_settings()]:
            sc = s.scene(scene)
            keys.append(effective_key(s, get_backend(s.backend)(sc, drumsim.initial_balls(sc, 0), options=s.options)))
        assert len(set(keys)) == len(keys), name


def test_quantity_names_expand_per_contact_class():
    rolling, part = drumsim.load_scene("rolling"), drumsim.load_scene("part_in_drum")
    assert accuracy.expand_quantities(["impact_energy_p90"], rolling) == ["impact_energy_p90_ball_ball",
                                                                           "impact_energy_p90_ball_wall"]
    assert accuracy.expand_quantities(["impact_rate_*"], part)[-1] == "impact_rate_ball_part"
    assert accuracy.expand_quantities(["impact_rate", "angle_of_repose"], rolling) == ["impact_rate",
                                                                                       "angle_of_repose"]
    with pytest.raises(DrumsimError, match="quantity 'repose' is unknown"):
        accuracy.expand_quantities(["repose"], rolling)
    assert not accuracy.is_relative("angle_of_repose") and accuracy.is_relative("impact_energy_p90_ball_wall")


# --- a study of a tiny drum ------------------------------------------------------------------------

TINY = """
name = "tiny"
duration = 1.0
frame_dt = 0.01
effects = ["gravity", "contact", "friction", "rolling"]

[chamber]
shape = "circle"
radius = 0.04
material = "liner"

[[chamber.lifters]]
height = 0.004
count = 6

[motion.rotation]
froude = 0.5

[[species]]
name = "media"
radius = { uniform = [0.0036, 0.0044] }
material = "media"
fill = 0.3

[materials.media]
density = 1800.0
youngs_modulus = 5e7
poisson_ratio = 0.3
restitution = 0.6
friction = 0.4
rolling_friction = 0.01

[materials.liner]
density = 1200.0
youngs_modulus = 1e7
poisson_ratio = 0.4
restitution = 0.5
friction = 0.6
rolling_friction = 0.01

[initial]
settle_time = 0.2
"""

QUANTITIES = ["angle_of_repose", "power_per_metre", "impact_speed_p50", "regime"]
#: a reduced sweep of both backends; the last hertz row is the first again under another label,
#: and E / 1000 lets the tiny drum's impacts overlap far beyond max_overlap (so it is not run)
TINY_SETTINGS = [accuracy.hertz_step(1.0), accuracy.hertz_step(0.25), Setting("same step again", "hertz",
                 {"dt_fraction": 0.2, "rayleigh_fraction": 0.5}, family="step"),
                 accuracy.hertz_step(0.5, soften=10.0), accuracy.hertz_step(0.5, soften=1000.0),
                 accuracy.pymunk_setting(0.5, 2), accuracy.pymunk_setting(0.1, 10)]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Seven settings (six after merging) and the reference, two seeds, 1.2 s each: ~25 CPU-s."""
    folder = tmp_path_factory.mktemp("tiny")
    path = folder / "tiny.toml"
    path.write_text(TINY)
    scene = drumsim.load_scene(str(path))
    study = accuracy_cost(scene, quantities=QUANTITIES, seeds=(0, 1), duration=1.0, settings=TINY_SETTINGS,
                          out=folder / "study")
    return scene, study, folder


def test_the_study_gives_a_finite_table_of_distinct_settings(tiny):
    scene, study, _ = tiny
    assert study.quantities == ["angle_of_repose", "power_per_metre", "impact_speed_p50_ball_ball",
                                "impact_speed_p50_ball_wall", "regime"]
    assert study.merged == {"same step again": "hertz 1 stable"}
    run = [r for r in study.rows if not r.failed]
    # refused, each with why: E / 1000 before it runs (the overlap its impacts would reach), pymunk at
    # step 0.5 x 2 iterations by the run's health monitor (its overlap on this soft drum, seed 0)
    assert [r.label for r in study.rows if r.failed] == ["hertz E / 1000, 0.5 stable", "pymunk step 0.5, 2 it"]
    assert "overlap" in study.row("hertz E / 1000, 0.5 stable").failed
    assert "run health" in study.row("pymunk step 0.5, 2 it").failed
    assert len({(r.setting.backend, r.setting.soften, round(r.dt, 12)) for r in run}) == len(run)
    for r in [study.reference, *run]:
        assert math.isfinite(r.cost) and r.cost > 0 and r.dt > 0 and len(r.cpu) == 2
        for name in study.quantities:
            e = r.errors[name]
            assert math.isfinite(e.error) and (name == "regime" or math.isfinite(e.se)), (r.label, name)
    assert study.reference.cost > study.row("hertz 1 stable").cost  # a 10x larger step is cheaper


def test_the_pareto_front_is_monotone(tiny):
    _, study, _ = tiny
    for name in study.quantities:
        front = study.pareto(name)
        assert front, name
        costs = [r.cost for r in front]
        bounds = [r.errors[name].bound for r in front]
        assert costs == sorted(costs) and all(b1 < b0 for b0, b1 in zip(bounds, bounds[1:])), name
        # every other row is dominated by one on the front: no cheaper and no more accurate
        for r in study.rows:
            if r.failed or r in front:
                continue
            assert any(f.cost <= r.cost and f.errors[name].bound <= r.errors[name].bound for f in front), (name, r.label)


def test_the_report_is_written_and_read_back(tiny):
    _, study, folder = tiny
    for f in ("report.md", "report.json", "accuracy_cost.png"):
        assert (folder / "study" / f).stat().st_size > 0
    again = load_study(folder / "study")
    assert isinstance(again, AccuracyStudy) and again.reading() == study.reading()
    assert [r.label for r in again.rows] == [r.label for r in study.rows]
    md = (folder / "study" / "report.md").read_text()
    assert "## Reading" in md and "hertz E / 1000" in md and "Pareto" in md


def test_the_advisor_picks_the_cheapest_setting_that_meets_every_tolerance(tiny):
    scene, study, _ = tiny
    # (the tiny drum's ball-wall impacts are too few in 1 s to decide 15 %: ~11 % standard error)
    tol = {"impact_speed_p50_ball_ball": 0.15, "regime": 0}
    advice = advise(scene, tol, study=study)
    assert advice.pick is not None, advice
    for name in ("impact_speed_p50_ball_ball", "regime"):
        assert advice.evidence[name]["verdict"] == "good enough"
    cheaper = [r for r in study.rows if not r.failed and r.cost < advice.pick.cost]
    for r in cheaper:  # nothing cheaper meets them all
        assert any(r.errors[n].meets(t).verdict != "good enough" for n, t in advice.tolerances.items())
    assert advice.speedup > 1 and advice.expected_cpu_time == pytest.approx(advice.pick.cost * 1.2)
    assert "cheapest setting shown to meet" in str(advice)
    # rerun on other seeds, the pick meets its tolerances within the stated standard error
    check = advice.check(scene, seeds=(7, 8))
    assert all(c["within"] for c in check.values()), check


def test_the_advisor_refuses_what_the_study_did_not_measure(tiny):
    scene, study, _ = tiny
    with pytest.raises(DrumsimError, match="did not measure com_radius"):
        advise(scene, {"com_radius": 0.02}, study=study)
    with pytest.raises(DrumsimError, match="tolerance angle_of_repose = -1"):
        advise(scene, {"angle_of_repose": -1}, study=study)
    with pytest.raises(DrumsimError, match="is of scene 'tiny', not 'rolling'"):
        advise("rolling", {"angle_of_repose": 1}, study=study)


def test_command_line_advises_from_a_saved_study(tiny, capsys):
    from drumsim.cli import main

    _, _, folder = tiny
    assert main(["advise", str(folder / "tiny.toml"), "--study", str(folder / "study"),
                 "--tolerance", "impact_speed_p50_ball_ball=15%", "--tolerance", "regime=0"]) == 0
    out = capsys.readouterr().out
    assert "tiny: for" in out and "evidence" in out
    assert main(["advise", str(folder / "tiny.toml"), "--study", str(folder / "study"), "--tolerance", "x"]) == 2


def test_a_budget_too_small_is_refused_with_the_estimate(tiny):
    scene, _, _ = tiny
    with pytest.raises(DrumsimError, match="budget 1 CPU-s buys"):
        accuracy_cost(scene, quantities=["regime"], budget=1.0, seeds=(0, 1), settings=TINY_SETTINGS[:1])


# --- fidelity presets ------------------------------------------------------------------------------


def test_every_preset_has_a_guarantee_a_setting_and_its_evidence():
    from drumsim.fidelity import FIDELITY

    assert len(FIDELITY) >= 2
    for p in FIDELITY.values():
        assert p.guarantee and p.cost and p.evidence and p.settings
        # each guarantee is a set of the study's tolerances, but the reference's: it is the yardstick
        assert p.tolerances or p.settings == {"hertz": accuracy.REFERENCE}
        accuracy.expand_quantities(list(p.tolerances), drumsim.load_scene("rolling"))  # names the study knows
        for backend, s in p.settings.items():
            assert s.backend == backend
            drumsim.get_backend(backend).resolve_options(s.options)  # valid knobs


def test_a_preset_resolves_to_its_knobs_and_softening(monkeypatch):
    from drumsim import fidelity

    preset = fidelity.Fidelity("test", "a test", {"regime": 0.0},
                               {"hertz": accuracy.hertz_step(0.5, soften=10.0), "pymunk": accuracy.pymunk_setting(0.5, 2)},
                               "cheap", "here")
    monkeypatch.setitem(fidelity.FIDELITY, "test", preset)
    scene = drumsim.load_scene("rolling")
    soft, opts, name = fidelity.resolve(scene, "hertz", {"fidelity": "test", "chunk": 100})
    assert name == "test" and opts == {"dt_fraction": 0.1, "rayleigh_fraction": 0.25, "chunk": 100}
    assert soft == drumsim.soften(scene, 10.0)
    same, opts, _ = fidelity.resolve(scene, "pymunk", {"fidelity": "test", "iterations": 2})
    assert same is scene and opts == {"step_fraction": 0.5, "iterations": 2}
    assert fidelity.resolve(scene, "hertz", {"chunk": 5}) == (scene, {"chunk": 5}, None)
    with pytest.raises(drumsim.BackendError, match="fidelity 'test' sets iterations = 2"):
        fidelity.resolve(scene, "pymunk", {"fidelity": "test", "iterations": 10})
    with pytest.raises(drumsim.BackendError, match="fidelity 'nope' is not a preset"):
        fidelity.resolve(scene, "pymunk", {"fidelity": "nope"})
    monkeypatch.setitem(fidelity.FIDELITY, "hertz only", dataclasses.replace(preset, name="hertz only", settings={
        "hertz": preset.settings["hertz"]}))
    with pytest.raises(drumsim.BackendError, match="no setting for backend 'pymunk'"):
        fidelity.resolve(scene, "pymunk", {"fidelity": "hertz only"})
    # run and plan go through it: the plan's step is the preset's
    plan = drumsim.plan(scene, backend="hertz", options={"fidelity": "test"}, calibrate=False)
    direct = drumsim.plan(drumsim.soften(scene, 10.0), backend="hertz", options=preset.settings["hertz"].options,
                          calibrate=False)
    assert plan.dt == direct.dt


def test_run_with_a_fidelity_preset_keeps_its_name(monkeypatch, tmp_path):
    from drumsim import fidelity
    from drumsim.cli import main

    monkeypatch.setitem(fidelity.FIDELITY, "test", fidelity.Fidelity(
        "test", "a test", {"regime": 0.0}, {"pymunk": accuracy.pymunk_setting(0.5, 2)}, "cheap", "here"))
    scene = dataclasses.replace(drumsim.load_scene("rolling"), initial=drumsim.InitialState(settle_time=0.02))
    r = drumsim.run(scene, backend="pymunk", duration=0.04, options={"fidelity": "test"}, progress=False)
    assert r.meta["fidelity"] == "test" and r.meta["options"]["iterations"] == 2
    path = tmp_path / "s.toml"
    scene.to_toml(path)
    assert main(["run", str(path), "--backend", "pymunk", "--duration", "0.04", "--fidelity", "test",
                 "--no-progress"]) == 0


def test_command_line_runs_a_study(tiny, monkeypatch, capsys):
    """`drumsim accuracy` end to end, on two cheap pymunk settings of the tiny drum."""
    from drumsim.cli import main

    _, _, folder = tiny
    monkeypatch.setattr(accuracy, "REFERENCE", accuracy.pymunk_setting(0.1, 10))
    monkeypatch.setattr(accuracy, "default_settings", lambda: [accuracy.pymunk_setting(0.5, 2)])
    out = folder / "cli"
    assert main(["accuracy", str(folder / "tiny.toml"), "--seeds", "2", "--duration", "0.5", "--quantities",
                 "regime", "impact_speed_p50", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "pymunk step 0.5, 2 it" in text and (out / "report.md").exists()
    assert load_study(out).command.startswith("drumsim accuracy ")
