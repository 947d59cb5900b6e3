"""The scene module: loading, TOML round trip, validation messages, chamber motion, materials and
the seeded placement of balls. Pure data and numpy; no backend runs here."""
from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

import drumsim
from drumsim import (Ball, Chamber, FlatWall, InitialState, Lifter, Material, Motion, Obstacle, Oscillation,
                     PairOverride, RadiusDistribution, Rotation, Scene, SceneError, Species, Vibration,
                     bundled_scenes, load_scene)
from drumsim.geometry import to_body_frame
from drumsim.initial import initial_balls, scene_geometry
from drumsim.materials import PRESETS, pair_properties
from drumsim.motion import STANDARD_GRAVITY
from drumsim.scene import MAX_FILL, RANDOM_CLOSE_PACKING_2D

# A small valid scene as a TOML-shaped dict; each bad-input case below breaks one thing in a copy.
BASE = {
    "name": "probe",
    "duration": 0.5,
    "frame_dt": 0.01,
    "chamber": {"shape": "circle", "radius": 0.05, "material": "steel"},
    "motion": {"rotation": {"rpm": 30.0}},
    "species": [{"name": "media", "radius": 0.003, "material": "glass", "fill": 0.3}],
}


def kitchen_sink() -> Scene:
    """A scene that uses every optional field, so that the round trip has something to lose."""
    ceramic = Material("my_ceramic", density=2400.0, youngs_modulus=60e9, poisson_ratio=0.21,
                       restitution=0.65, friction=0.45, rolling_friction=0.01, source="a test value")
    return Scene(
        name="sink", description='every field, "quoted"\nand on two lines',
        chamber=Chamber(shape="polygon", radius=0.1, sides=8, orientation=0.1, material="rubber_liner",
                        depth=0.02,
                        lifters=(Lifter(height=0.01, angle=0.3, count=4, width=0.004), Lifter(height=0.006)),
                        obstacles=(Obstacle(center=(0.0, 0.04), radius=0.012, material="steel", name="shaft"),),
                        walls=(FlatWall(start=(-0.05, -0.06), end=(0.05, -0.06), material="glass"),)),
        species=(Species("media", RadiusDistribution.normal(0.003, 0.0002), "my_ceramic", fill=0.2),
                 Species("parts", RadiusDistribution.uniform(0.005, 0.006), "steel", count=3)),
        motion=Motion(rotation=Rotation(1.5, ramp_time=0.3),
                      oscillations=(Oscillation(0.2, 1.5, phase=0.4),),
                      vibrations=(Vibration((0.0, 0.001), 20.0), Vibration((0.0005, 0.0), 7.0, phase=1.0))),
        effects=("gravity", "contact", "friction", "rolling"),
        materials=(ceramic,),
        pairs=(PairOverride(("steel", "my_ceramic"), friction=0.3), PairOverride(("steel", "steel"), restitution=0.8)),
        gravity=(0.5, -9.0),
        initial=InitialState(settle_time=0.2),
        duration=0.7, frame_dt=0.005,
    )


def explicit_balls() -> Scene:
    return Scene(
        name="balls", chamber=Chamber(shape="open", material="steel",
                                      walls=(FlatWall((-1.0, 0.0), (1.0, -0.2)),)),
        species=(Species("ball", RadiusDistribution.fixed(0.01), "steel", count=0),),
        initial=InitialState(balls=(Ball("ball", (0.0, 0.1), velocity=(1.0, -2.0), spin=3.0),
                                    Ball("ball", (0.05, 0.1), radius=0.004))),
        effects=("gravity", "contact"), duration=0.1, frame_dt=0.01,
    )


def from_base(mutate) -> Scene:
    d = copy.deepcopy(BASE)
    mutate(d)
    return Scene.from_dict(d)


# ---------------------------------------------------------------------------------------------
# Loading and the TOML round trip


def test_bundled_scenes_are_listed_and_load():
    names = bundled_scenes()
    assert {"rolling", "free_flight", "impact_pair", "hexagonal_barrel"} <= set(names)
    for name in names:
        scene = load_scene(name)
        assert scene.name == name
        assert scene.n_balls >= 1


@pytest.mark.parametrize("name", bundled_scenes())
def test_bundled_scene_round_trips_through_toml(name):
    scene = load_scene(name)
    assert Scene.from_dict(tomllib.loads(scene.to_toml())) == scene


@pytest.mark.parametrize("make", [kitchen_sink, explicit_balls])
def test_every_field_round_trips_through_toml(make):
    scene = make()
    again = Scene.from_dict(tomllib.loads(scene.to_toml()))
    assert again == scene
    assert again.motion == scene.motion and again.pairs == scene.pairs  # the parts equality hides in


@pytest.mark.parametrize("make", [kitchen_sink, explicit_balls])
def test_round_trip_through_a_file(tmp_path, make):
    scene = make()
    path = tmp_path / "my_scene.toml"
    scene.to_toml(path)
    assert load_scene(path) == scene
    assert load_scene(str(path)) == scene


def test_numpy_numbers_in_a_python_built_scene_write_to_toml():
    scene = Scene(name="np", chamber=Chamber(radius=np.float64(0.05)),
                  species=(Species("m", RadiusDistribution.fixed(np.float64(0.003)), "steel", count=np.int64(12)),))
    again = Scene.from_dict(tomllib.loads(scene.to_toml()))
    assert again == scene and type(again.species[0].count) is int


def test_scene_is_frozen_and_changed_by_replace():
    import dataclasses

    scene = load_scene("rolling")
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.duration = 3.0  # type: ignore[misc]
    longer = dataclasses.replace(scene, duration=3.0)
    assert longer.duration == 3.0 and scene.duration != 3.0


def test_rotation_speed_given_as_rpm_froude_or_fraction_in_a_file():
    g = 5.0  # a non-standard gravity: froude must use |gravity| of the scene, not 9.81
    speeds = {
        "rpm": ({"rpm": 30.0}, math.pi),
        "froude": ({"froude": 0.2}, math.sqrt(0.2 * g / 0.05)),
        "critical_fraction": ({"critical_fraction": 0.5}, 0.5 * math.sqrt(g / 0.05)),
        "omega": ({"omega": 2.5}, 2.5),
    }
    for key, (table, omega) in speeds.items():
        scene = from_base(lambda d: (d.__setitem__("motion", {"rotation": table}),
                                     d.__setitem__("gravity", [0.0, -g])))
        assert scene.motion.rotation.omega == pytest.approx(omega, rel=1e-12), key


# ---------------------------------------------------------------------------------------------
# Bad input: a SceneError whose message names the field, the value and the allowed range


def _set_species(key, value):
    return lambda d: d["species"][0].__setitem__(key, value)


def _set_material(key, value):
    def mutate(d):
        d["materials"] = {"glass": {"preset": "glass", key: value}}
    return mutate


def _count(n):
    def mutate(d):
        d["species"][0].pop("fill")
        d["species"][0]["count"] = n
    return mutate


BAD = {
    # case: (mutation, substrings the message must contain: field, value, allowed range)
    "radius zero": (_set_species("radius", 0.0), ["media", "radius", "0 m", "must be > 0"]),
    "radius negative": (_set_species("radius", -0.002), ["media", "radius", "-0.002", "must be > 0"]),
    "uniform below zero": (_set_species("radius", {"uniform": [-0.001, 0.002]}), ["radius", "-0.001", "> 0", "uniform"]),
    "uniform inverted": (_set_species("radius", {"uniform": [0.003, 0.002]}), ["radius", "[0.003, 0.002]", "low < high"]),
    "normal reaches zero": (_set_species("radius", {"normal": {"mean": 0.003, "std": 0.0015}}),
                            ["radius", "-0.0015", "> 0", "normal"]),
    "normal std negative": (_set_species("radius", {"normal": {"mean": 0.003, "std": -0.001}}),
                            ["std", "-0.001", ">= 0"]),
    "radius a string": (_set_species("radius", "3 mm"), ["radius", "'3 mm'", "must be a number"]),
    "radius a boolean": (_set_species("radius", True), ["radius", "True", "must be a number"]),
    "poisson 0.5": (_set_material("poisson_ratio", 0.5), ["glass", "poisson_ratio", "0.5", "[0, 0.5)"]),
    "poisson negative": (_set_material("poisson_ratio", -0.1), ["poisson_ratio", "-0.1", "[0, 0.5)"]),
    "restitution 0": (_set_material("restitution", 0.0), ["restitution", "0.0", "(0, 1]"]),
    "restitution above 1": (_set_material("restitution", 1.2), ["restitution", "1.2", "(0, 1]"]),
    "friction negative": (_set_material("friction", -0.1), ["friction", "-0.1", ">= 0"]),
    "youngs modulus a string": (_set_material("youngs_modulus", "63e9"), ["youngs_modulus", "'63e9'", "number"]),
    "density infinite": (_set_material("density", math.inf), ["density", "inf", "finite"]),
    "pair friction negative": (lambda d: d.__setitem__("pairs", [{"materials": ["glass", "steel"], "friction": -1.0}]),
                               ["glass-steel", "friction", "-1.0", ">= 0"]),
    "fill above MAX_FILL": (_set_species("fill", 0.9), ["media", "fill", "0.9", f"(0, {MAX_FILL}]"]),
    "fill zero": (_set_species("fill", 0.0), ["fill", "0.0", f"(0, {MAX_FILL}]"]),
    "count too many for the bed": (_count(400), ["cannot fit", "bed", "allowed: at most 85.0%"]),
    "count negative": (_count(-1), ["count", "-1", ">= 0"]),
    "count fractional": (_count(2.5), ["count", "2.5", "whole number"]),
    "count a boolean": (_count(True), ["count", "True", "must be a number"]),
    "count and fill": (_set_species("count", 10), ["media", "exactly one of count", "fill"]),
    "unknown effect": (lambda d: d.__setitem__("effects", ["gravity", "contact", "magnetism"]),
                       ["effects", "'magnetism'", "allowed: gravity, contact, friction, rolling"]),
    "effects a string": (lambda d: d.__setitem__("effects", "gravity"), ["effects", "'gravity'", "list"]),
    "friction without contact": (lambda d: d.__setitem__("effects", ["gravity", "friction"]),
                                 ["'friction'", "needs 'contact'"]),
    "unknown motion key": (lambda d: d["motion"].__setitem__("spin", {"omega": 1.0}),
                           ["motion", "unknown key(s) spin", "allowed: rotation, oscillation, vibration"]),
    "two rotation speeds": (lambda d: d["motion"]["rotation"].__setitem__("froude", 0.3),
                            ["motion.rotation", "exactly one of", "rpm = 30.0", "froude = 0.3"]),
    "no rotation speed": (lambda d: d["motion"].__setitem__("rotation", {"ramp_time": 0.2}),
                          ["motion.rotation", "exactly one of omega (rad/s), rpm, froude, critical_fraction"]),
    "negative froude": (lambda d: d["motion"].__setitem__("rotation", {"froude": -0.1}),
                        ["froude", "-0.1", ">= 0"]),
    "negative ramp": (lambda d: d["motion"]["rotation"].__setitem__("ramp_time", -1.0),
                      ["ramp_time", "-1.0", ">= 0"]),
    "oscillation frequency 0": (lambda d: d["motion"].__setitem__("oscillation", {"amplitude": 0.1, "frequency": 0.0}),
                                ["motion.oscillation", "frequency 0.0 Hz", "> 0"]),
    "vibration amplitude of 3": (lambda d: d["motion"].__setitem__("vibration", {"amplitude": [0.0, 0.1, 0.0],
                                                                                  "frequency": 5.0}),
                                 ["motion.vibration", "amplitude", "[ax, ay]"]),
    "unknown chamber shape": (lambda d: d["chamber"].__setitem__("shape", "triangle"),
                              ["chamber.shape", "'triangle'", "allowed: circle, polygon, open"]),
    "polygon of 2 sides": (lambda d: d["chamber"].update(shape="polygon", sides=2), ["chamber.sides", "2", ">= 3"]),
    "chamber radius negative": (lambda d: d["chamber"].__setitem__("radius", -0.05), ["chamber.radius", "-0.05", "> 0"]),
    "missing scene name": (lambda d: d.pop("name"), ["missing key(s) name"]),
    "empty scene name": (lambda d: d.__setitem__("name", ""), ["name", "non-empty"]),
    "scene name a number": (lambda d: d.__setitem__("name", 7), ["name", "7", "must be a string"]),
    "obstacle does not fit": (lambda d: d["chamber"].__setitem__("obstacles", [{"center": [0.0, -0.035], "radius": 0.02}]),
                              ["obstacle 'part'", "0.02", "0.055", "< the inscribed radius 0.05"]),
    "lifter taller than the drum": (lambda d: d["chamber"].__setitem__("lifters", [{"height": 0.06}]),
                                    ["chamber.lifters", "height 0.06", "< the inscribed radius 0.05"]),
    "lifter taller than the polygon's inscribed radius": (
        lambda d: d["chamber"].update(shape="polygon", sides=6, lifters=[{"height": 0.045}]),
        ["chamber.lifters", "height 0.045", "< the inscribed radius 0.0433"]),
    "unknown material": (_set_species("material", "unobtainium"),
                         ["'unobtainium'", "presets: ceramic_media, glass, plastic_media, rubber_liner, steel"]),
    "unknown preset": (lambda d: d.__setitem__("materials", {"glass": {"preset": "pyrex"}}),
                       ["'pyrex'", "not a preset", "presets: ceramic_media"]),
    "negative duration": (lambda d: d.__setitem__("duration", -1.0), ["duration", "-1.0", "> 0"]),
    "frame_dt above duration": (lambda d: d.__setitem__("frame_dt", 1.0), ["frame_dt", "1.0", "(0, duration = 0.5 s]"]),
    "gravity of one component": (lambda d: d.__setitem__("gravity", [9.81]), ["gravity", "[9.81]", "[x, y]"]),
    "gravity in strings": (lambda d: d.__setitem__("gravity", ["0", "-9.81"]), ["gravity", "'0'", "must be a number"]),
    "ramp time a string": (lambda d: d["motion"]["rotation"].__setitem__("ramp_time", "0.2"),
                           ["ramp_time", "'0.2'", "must be a number in s"]),
    "negative settle time": (lambda d: d.__setitem__("initial", {"settle_time": -0.1}), ["settle_time", "-0.1", ">= 0"]),
    "explicit balls beside a fill": (
        lambda d: d.__setitem__("initial", {"balls": [{"species": "media", "position": [0.0, 0.0]}]}),
        ["initial.balls", "no count or fill"]),
    "ball of an unknown species": (
        lambda d: (_count(0)(d), d.__setitem__("initial", {"balls": [{"species": "parts", "position": [0.0, 0.0]}]})),
        ["species 'parts'", "media"]),
    "open chamber filled at random": (lambda d: d["chamber"].update(shape="open"), ["open chamber", "explicitly"]),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_names_field_value_and_range(case):
    mutate, needles = BAD[case]
    with pytest.raises(SceneError) as info:
        from_base(mutate)
    message = str(info.value)
    for needle in needles:
        assert needle in message, f"{needle!r} missing from: {message}"
    assert "radius: radius" not in message and "species 'media': species" not in message  # said once


TYPOS = {
    # where the typo is: (mutation, the misspelt key, the table path in the message)
    "top level": (lambda d: d.__setitem__("duraton", 1.0), "duraton", "scene"),
    "chamber": (lambda d: d["chamber"].__setitem__("radus", 0.1), "radus", "chamber"),
    "species": (_set_species("materal", "steel"), "materal", "species[0]"),
    "radius table": (_set_species("radius", {"normal": {"mean": 0.003, "sd": 0.0001}}), "sd", "radius.normal"),
    "radius kind": (_set_species("radius", {"gaussian": [0.003, 0.001]}), "gaussian", "radius"),
    "material": (lambda d: d.__setitem__("materials", {"glass": {"preset": "glass", "frction": 0.1}}),
                 "frction", "materials.glass"),
    "rotation": (lambda d: d["motion"].__setitem__("rotation", {"rmp": 30.0}), "rmp", "motion.rotation"),
    "oscillation": (lambda d: d["motion"].__setitem__("oscillation", {"amplitude": 0.1, "frequency": 1.0, "phse": 0.0}),
                    "phse", "motion.oscillation"),
    "vibration": (lambda d: d["motion"].__setitem__("vibration", {"amplitud": [0.0, 0.001], "frequency": 1.0}),
                  "amplitud", "motion.vibration"),
    "lifter": (lambda d: d["chamber"].__setitem__("lifters", [{"heigth": 0.01}]), "heigth", "chamber.lifters"),
    "obstacle": (lambda d: d["chamber"].__setitem__("obstacles", [{"centre": [0, 0], "radius": 0.01}]),
                 "centre", "chamber.obstacles"),
    "wall": (lambda d: d["chamber"].__setitem__("walls", [{"start": [0, 0], "end": [1, 0], "materal": "glass"}]),
             "materal", "chamber.walls"),
    "pair": (lambda d: d.__setitem__("pairs", [{"materials": ["glass", "steel"], "frction": 0.1}]), "frction", "pairs"),
    "initial": (lambda d: d.__setitem__("initial", {"settle": 0.1}), "settle", "initial"),
    "ball": (lambda d: (_count(0)(d), d.__setitem__("initial", {"balls": [{"species": "media", "position": [0, 0],
                                                                           "spn": 1.0}]})), "spn", "initial.balls[0]"),
}


@pytest.mark.parametrize("case", TYPOS)
def test_a_typo_anywhere_is_refused(case):
    mutate, key, where = TYPOS[case]
    with pytest.raises(SceneError) as info:
        from_base(mutate)
    message = str(info.value)
    assert f"unknown key(s) {key}" in message or f"{key!r}" in message, message
    assert where in message and "allowed" in message, message


def test_malformed_toml_file_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "broken"\n[chamber\nshape = "circle"\n')
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert "broken.toml" in message and "not valid TOML" in message and "line 2" in message


def test_errors_in_a_file_name_the_file(tmp_path):
    path = tmp_path / "typo.toml"
    d = copy.deepcopy(BASE)
    d["chamber"]["radus"] = 0.1
    import tomli_w

    path.write_text(tomli_w.dumps(d))
    with pytest.raises(SceneError, match=r"typo\.toml: chamber: unknown key\(s\) radus"):
        load_scene(path)


def test_unknown_scene_name_lists_the_bundled_ones(tmp_path):
    with pytest.raises(SceneError) as info:
        load_scene("no_such_scene")
    assert "no_such_scene" in str(info.value) and "rolling" in str(info.value)
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "missing.toml")


def test_a_count_the_placement_lattice_cannot_hold_is_refused_by_validation():
    # 30 balls of 3 mm in a 20 mm drum pass the bed-area check (84 % of the area, below MAX_FILL)
    # but the placement lattice, kept off the wall, has fewer free sites: validation counts them
    # (issue 17: the limit validation applies is the one placement can meet)
    with pytest.raises(SceneError) as info:
        Scene(name="tight", chamber=Chamber(radius=0.02),
              species=(Species("m", RadiusDistribution.fixed(0.003), "steel", count=30),))
    message = str(info.value)
    assert "cannot fit" in message and "30 balls" in message and "radius up to 0.003 m" in message
    assert "only" in message and "lower count or fill" in message


# ---------------------------------------------------------------------------------------------
# Motion


def test_rotation_constructors_give_the_right_omega():
    assert Rotation.from_rpm(60.0).omega == pytest.approx(2 * math.pi, rel=1e-15)
    r = Rotation.from_froude(0.3, radius=0.2, g=9.0)
    assert r.omega ** 2 * 0.2 / 9.0 == pytest.approx(0.3, rel=1e-14)  # Fr = omega^2 R / g
    critical = math.sqrt(STANDARD_GRAVITY / 0.2)  # centrifuging: omega^2 R = g
    assert Rotation.from_critical_fraction(0.75, radius=0.2).omega == pytest.approx(0.75 * critical, rel=1e-14)
    assert Rotation.from_critical_fraction(1.0, radius=0.2).omega == pytest.approx(
        Rotation.from_froude(1.0, radius=0.2).omega, rel=1e-14)
    assert Rotation.from_rpm(30.0, ramp_time=0.5).ramp_time == 0.5


@pytest.mark.parametrize("rotation", [Rotation(3.0, ramp_time=0.4), Rotation(-2.0), Rotation(0.0, ramp_time=0.1)])
def test_rotation_angle_is_the_integral_of_its_angular_velocity(rotation):
    t = np.linspace(-0.2, 1.0, 120_001)
    w = rotation.angular_velocity(t)
    # omega(t) is piecewise linear, with a step (no ramp) or kinks at 0 and ramp_time: the trapezoid
    # rule on this grid (dt = 1e-5 s) is exact but in the cells holding them, < |omega| dt each
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    assert np.allclose(rotation.angle(t) - rotation.angle(t[0]), integral, atol=3e-5 * max(1.0, abs(rotation.omega)))
    assert rotation.angle(1.0) == pytest.approx(rotation.omega * (1.0 - 0.5 * rotation.ramp_time), rel=1e-14)
    assert rotation.angular_velocity(-0.1) == 0.0 and rotation.angle(-0.1) == 0.0  # at rest before t = 0


def _central_difference(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_oscillation_and_vibration_velocities_are_derivatives_of_their_pose():
    t = np.linspace(-0.3, 2.0, 401)
    osc = Oscillation(amplitude=0.4, frequency=3.0, phase=0.7)
    vib = Vibration(amplitude=(0.002, -0.001), frequency=25.0, phase=1.1)
    # central differences, h = 1e-6 s: truncation h^2 A w^3 / 6 and rounding eps A / h are both
    # below 1e-6 of the peak speed for these amplitudes and frequencies
    assert np.allclose(_central_difference(osc.angle, t), osc.angular_velocity(t), rtol=0, atol=1e-6 * 0.4 * 6 * math.pi)
    assert np.allclose(_central_difference(vib.offset, t), vib.velocity(t), rtol=0, atol=1e-6 * vib.peak_speed)
    motion = Motion(rotation=Rotation(2.0, ramp_time=0.5), oscillations=(osc, Oscillation(0.1, 1.0)),
                    vibrations=(vib, Vibration((0.0, 0.003), 5.0)))
    smooth = t[(np.abs(t) > 1e-3) & (np.abs(t - 0.5) > 1e-3)]  # away from the ramp's kinks
    assert np.allclose(_central_difference(motion.angle, smooth), motion.angular_velocity(smooth), rtol=0, atol=1e-5)
    assert np.allclose(_central_difference(motion.offset, smooth), motion.velocity(smooth), rtol=0,
                       atol=1e-6 * motion.peak_translation_speed())
    assert np.all(np.abs(motion.angular_velocity(t)) <= motion.peak_angular_speed() + 1e-12)
    assert np.all(np.linalg.norm(motion.velocity(t), axis=1) <= motion.peak_translation_speed() + 1e-12)
    assert np.all(np.linalg.norm(motion.offset(t), axis=1) <= motion.peak_translation() + 1e-15)


def test_motion_array_and_scalar_times_agree():
    motion = Motion(rotation=Rotation(1.0, ramp_time=0.3), oscillations=(Oscillation(0.2, 2.0, 0.5),),
                    vibrations=(Vibration((0.001, 0.002), 10.0, 0.2),))
    t = np.array([-0.1, 0.0, 0.1, 0.3, 0.77, 2.0])
    angle, omega, offset, velocity = (motion.angle(t), motion.angular_velocity(t), motion.offset(t), motion.velocity(t))
    assert angle.shape == omega.shape == (6,) and offset.shape == velocity.shape == (6, 2)
    for k, tk in enumerate(t):
        assert np.shape(motion.angle(float(tk))) == () and np.shape(motion.offset(float(tk))) == (2,)
        assert motion.angle(float(tk)) == angle[k] and motion.angular_velocity(float(tk)) == omega[k]
        assert np.array_equal(motion.offset(float(tk)), offset[k])
        assert np.array_equal(motion.velocity(float(tk)), velocity[k])
    rest = Motion()
    assert rest.is_static and rest.angle(1.0) == 0.0 and np.array_equal(rest.offset(t), np.zeros((6, 2)))


# ---------------------------------------------------------------------------------------------
# Materials


def test_effective_modulus_is_the_sum_rule_of_the_erratum():
    steel, rubber = PRESETS["steel"], PRESETS["rubber_liner"]
    pair = pair_properties(steel, rubber)
    sum_rule = 1.0 / ((1 - 0.29 ** 2) / 210e9 + (1 - 0.45 ** 2) / 10e6)  # PAPER.md, eq. (12), erratum
    assert pair.effective_modulus == pytest.approx(sum_rule, rel=1e-14)
    assert pair_properties(rubber, steel).effective_modulus == pytest.approx(sum_rule, rel=1e-14)
    # equal materials: E* = E / (2 (1 - nu^2)), the textbook value for two identical spheres
    assert pair_properties(steel, steel).effective_modulus == pytest.approx(210e9 / (2 * (1 - 0.29 ** 2)), rel=1e-14)
    # in the sum the soft liner dominates (steel's compliance is 5e-5 of rubber's); the seed's
    # misprinted product would give 1 / (4.4e-12 * 8.0e-8) = 2.9e18, not ~1.25e7
    assert pair.effective_modulus == pytest.approx(10e6 / (1 - 0.45 ** 2), rel=1e-3)


def test_pair_override_applies_to_either_order():
    scene = from_base(lambda d: d.update(
        pairs=[{"materials": ["glass", "steel"], "friction": 0.7},
               {"materials": ["glass", "glass"], "restitution": 0.5}]))
    for a, b in (("steel", "glass"), ("glass", "steel")):
        p = scene.pair(a, b)
        assert p.friction == 0.7
        assert p.restitution == pytest.approx(0.5 * (PRESETS["glass"].restitution + PRESETS["steel"].restitution))
    assert scene.pair("glass", "glass").restitution == 0.5
    assert scene.pair("glass", "glass").friction == PRESETS["glass"].friction
    assert scene.pair("steel", "steel") == pair_properties(PRESETS["steel"], PRESETS["steel"])  # untouched


def test_pair_without_override_uses_the_mean_rule():
    a, b = PRESETS["glass"], PRESETS["ceramic_media"]
    p = pair_properties(a, b)
    assert p.restitution == pytest.approx((a.restitution + b.restitution) / 2)
    assert p.friction == pytest.approx((a.friction + b.friction) / 2)
    assert p.rolling_friction == pytest.approx((a.rolling_friction + b.rolling_friction) / 2)


def test_presets_are_valid_and_cite_a_source():
    assert set(PRESETS) >= {"steel", "glass", "ceramic_media", "plastic_media", "rubber_liner"}
    for name, m in PRESETS.items():
        assert m.name == name
        assert len(m.source) > 20, name
        assert 0 <= m.poisson_ratio < 0.5 and 0 < m.restitution <= 1 and m.friction >= 0
        assert m.shear_modulus == pytest.approx(m.youngs_modulus / (2 * (1 + m.poisson_ratio)))


def test_material_preset_with_overrides_in_a_file():
    scene = from_base(lambda d: d.__setitem__("materials", {"glass": {"preset": "glass", "friction": 0.3}}))
    glass = scene.material("glass")
    assert glass.friction == 0.3 and glass.youngs_modulus == PRESETS["glass"].youngs_modulus
    assert scene.material("steel") == PRESETS["steel"]  # used by the chamber, filled in from the presets


# ---------------------------------------------------------------------------------------------
# Placement


PLACED = [name for name in bundled_scenes() if not load_scene(name).initial.balls]


def rotated_start() -> Scene:
    """Lifters, an obstacle and two species in a chamber that is not at angle 0 at t = 0
    (an oscillation's phase) and is displaced (a vibration's phase)."""
    return Scene(
        name="rotated", chamber=Chamber(radius=0.06, material="steel",
                                        lifters=(Lifter(height=0.01, count=5, width=0.004),),
                                        obstacles=(Obstacle((0.02, 0.0), 0.008),)),
        species=(Species("small", RadiusDistribution.uniform(0.0025, 0.0035), "glass", fill=0.25),
                 Species("big", RadiusDistribution.fixed(0.006), "steel", count=6)),
        motion=Motion(oscillations=(Oscillation(0.8, 1.0, phase=1.2),),
                      vibrations=(Vibration((0.003, 0.004), 10.0, phase=0.9),)))


def _check_placement(scene: Scene, seed: int) -> None:
    balls = initial_balls(scene, seed)
    r, x = balls.radii, balls.positions
    assert x.shape == (scene.n_balls, 2) and r.shape == (scene.n_balls,)
    gap = np.linalg.norm(x[:, None] - x[None, :], axis=2) - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > 0.0, "balls overlap"
    geom = scene_geometry(scene)
    body = to_body_frame(x, float(scene.motion.angle(0.0)), scene.motion.offset(0.0))
    assert geom.inside(body).all(), "a ball's centre is outside the chamber"
    clearance = np.array([geom.clearance(px, py) for px, py in body])  # to wall, lifters, obstacles
    assert np.all(clearance > r), f"a ball overlaps a surface by {np.max(r - clearance):.3g} m"
    assert np.array_equal(balls.velocities, np.zeros_like(x)) and np.array_equal(balls.spins, np.zeros(len(r)))


@pytest.mark.parametrize("name", PLACED)
def test_placement_of_bundled_scenes_is_clear_of_everything(name):
    _check_placement(load_scene(name), seed=0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_placement_in_a_turned_and_shifted_chamber_is_clear_of_everything(seed):
    _check_placement(rotated_start(), seed)


def test_placement_jitter_never_pushes_a_ball_into_the_wall():
    # In a 27.5 mm drum one lattice site is only 1.0502 r from the wall (sites need 1.05 r), and
    # 49 balls of 3 mm take it; a jitter of 0.05 r per axis (0.07 r along a diagonal) put a ball
    # 0.0015 r into the wall for seeds 5 and 48. The jitter's length must stay below 0.05 r.
    scene = Scene(name="edge", chamber=Chamber(radius=0.0275),
                  species=(Species("m", RadiusDistribution.fixed(0.003), "steel", count=49),))
    for seed in range(60):
        _check_placement(scene, seed)


def test_placement_is_reproducible_by_seed():
    scene = rotated_start()
    a, b, c = initial_balls(scene, 7), initial_balls(scene, 7), initial_balls(scene, 8)
    for name in ("radii", "species", "positions", "masses"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.allclose(a.positions, c.positions)
    assert not np.array_equal(a.radii, c.radii)  # uniform radii are drawn from the seed too


def _free_area(chamber: Chamber) -> float:
    if chamber.shape == "circle":
        area = math.pi * chamber.radius ** 2
    else:  # n isosceles triangles of apex angle 2 pi / n and legs R
        area = chamber.sides * 0.5 * chamber.radius ** 2 * math.sin(2 * math.pi / chamber.sides)
    return area - sum(math.pi * o.radius ** 2 for o in chamber.obstacles)


def _parts_area(scene) -> float:
    """The bundled parts' area: rectangles with corners rounded to rho, w h - (4 - pi) rho^2."""
    return sum(p.size[0] * p.size[1] - (4 - math.pi) * p.edge_radius ** 2 for p in scene.parts)


def _mean_square(r: RadiusDistribution) -> float:
    if r.kind == "uniform":  # (1 / (b - a)) integral of r^2 from a to b
        return (r.high ** 3 - r.low ** 3) / (3 * (r.high - r.low))
    return r.mean ** 2 + r.std ** 2  # fixed: std 0; normal: Var + mean^2 (truncation at 3 std ignored)


@pytest.mark.parametrize("name", PLACED + ["rotated"])
def test_counts_from_fill_follow_the_documented_formula(name):
    # Species.fill = J: the bed (solid at random close packing 0.82) covers J of the free area,
    # so J A 0.82 = N pi E[r^2], N rounded to the nearest whole ball
    scene = rotated_start() if name == "rotated" else load_scene(name)
    counts = scene.ball_counts()
    for species, n in zip(scene.species, counts):
        if species.fill is None:
            assert n == species.count
            continue
        exact = species.fill * (_free_area(scene.chamber) - _parts_area(scene)) * RANDOM_CLOSE_PACKING_2D / (math.pi * _mean_square(species.radius))
        assert abs(n - exact) <= 0.5 and n >= 1
    assert len(initial_balls(scene).radii) == sum(counts) == scene.n_balls


def test_masses_and_inertias_are_those_of_spheres():
    scene = rotated_start()
    balls = initial_balls(scene, 3)
    density = np.array([scene.material(scene.species[k].material).density for k in balls.species])
    assert np.allclose(balls.masses, 4.0 / 3.0 * np.pi * balls.radii ** 3 * density, rtol=1e-14)
    assert np.allclose(balls.inertias, 0.4 * balls.masses * balls.radii ** 2, rtol=1e-14)
    for k, s in enumerate(scene.species):
        mine = balls.radii[balls.species == k]
        assert len(mine) == scene.ball_counts()[k]
        assert np.all((mine >= s.radius.minimum) & (mine <= s.radius.maximum))
        assert np.all(balls.material[balls.species == k] == [m.name for m in scene.materials].index(s.material))


def test_explicit_balls_start_as_given():
    scene = explicit_balls()
    balls = initial_balls(scene, seed=5)
    assert np.array_equal(balls.positions, [[0.0, 0.1], [0.05, 0.1]])
    assert np.array_equal(balls.velocities, [[1.0, -2.0], [0.0, 0.0]])
    assert np.array_equal(balls.spins, [3.0, 0.0])
    assert np.array_equal(balls.radii, [0.01, 0.004])  # None = the species' radius
    assert scene.initial.settle_duration == 0.0 and load_scene("rolling").initial.settle_duration == 0.5


@pytest.mark.parametrize("position, match", [
    ((0.0, -0.0995), "overlaps a surface"),   # 3 mm ball 0.5 mm from the drum wall
    ((0.0, -0.2), "outside the chamber"),
])
def test_explicit_ball_inside_a_surface_or_outside_is_refused(position, match):
    import dataclasses

    import drumsim
    from drumsim.initial import initial_balls

    base = drumsim.load_scene("rolling")
    chamber = dataclasses.replace(base.chamber, lifters=())
    species = (drumsim.Species("media", drumsim.RadiusDistribution.fixed(0.003), "plastic_media", count=0),)
    scene = dataclasses.replace(base, chamber=chamber, species=species,
                                initial=drumsim.InitialState(balls=(drumsim.Ball("media", position),)))
    with pytest.raises(drumsim.SceneError, match=match):
        initial_balls(scene)


def test_explicit_balls_overlapping_each_other_are_refused():
    import dataclasses

    import drumsim
    from drumsim.initial import initial_balls

    base = drumsim.load_scene("impact_pair")
    balls = (drumsim.Ball("glass", (-0.009, 0.0)), drumsim.Ball("glass", (0.009, 0.0)))
    with pytest.raises(drumsim.SceneError, match=r"initial.balls\[0\] and \[1\] overlap by 0.002 m"):
        initial_balls(dataclasses.replace(base, initial=drumsim.InitialState(balls=balls)))
