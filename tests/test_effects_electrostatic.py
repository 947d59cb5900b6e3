"""Charges and electric fields (effect 'electrostatic', drumsim.effects.electrostatic) against
analytic results, on every backend; the cut-off path against the exact one.

The scenes list the effects the bundled charged_media scene lists (contact, friction, rolling,
electrostatic; gravity where wanted), so that they share its compiled kernel.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import drumsim
from drumsim.effects import contact, electrostatic as law
from drumsim.errors import SceneError
from drumsim.fields import Charging, Electrostatics
from drumsim.initial import initial_balls, scene_geometry
from drumsim.scene import Ball, Chamber, FlatWall, InitialState, Obstacle, RadiusDistribution, Scene, Species

CHARGED = ("contact", "friction", "rolling", "electrostatic")
K_VACUUM = law.coulomb_constant(1.0)
CUTOFF = 0.012  # m: two diameters of the charged_media balls


def two_balls(q1: float, q2: float, gap: float, radius: float = 1e-3, duration: float = 0.01) -> Scene:
    d = 2 * radius + gap
    return Scene(name="two_charges", chamber=Chamber(shape="open", material="steel"),
                 species=(Species("ball", RadiusDistribution.fixed(radius), "steel", count=0),),
                 initial=InitialState(balls=(Ball("ball", (-d / 2, 0.0), charge=q1), Ball("ball", (d / 2, 0.0), charge=q2))),
                 effects=CHARGED, electrostatic=Electrostatics(), gravity=(0.0, 0.0), duration=duration,
                 frame_dt=duration / 20)


def test_two_charges_separate_along_the_coulomb_trajectory(backend):
    """Two like charges released at rest: kinetic + k q1 q2 / r stays constant within 0.1 %, and
    their separation follows the analytic t(r) = sqrt(mu r0^3 / (2 K)) [sqrt(u (u - 1)) +
    ln(sqrt(u) + sqrt(u - 1))], u = r / r0, within 0.1 % or one step (pymunk's first-order step
    taken at 1 us, ~1/1000 of the motion's time scale, lags by about half a step)."""
    q, r0 = 1e-8, 5e-3
    scene = two_balls(q, q, r0 - 2e-3)
    res = drumsim.run(scene, backend=backend, progress=False, dt=1e-6 if backend == "pymunk" else None)
    x = res.positions
    sep = np.hypot(*(x[:, 1] - x[:, 0]).T)
    k_qq = K_VACUUM * q * q
    energy = res.kinetic_energy_translational + k_qq / sep
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-3
    assert sep[-1] > 5 * r0  # it went somewhere
    mu = res.masses[0] / 2
    u = sep / r0
    t = math.sqrt(mu * r0 ** 3 / (2 * k_qq)) * (np.sqrt(u * (u - 1)) + np.log(np.sqrt(u) + np.sqrt(u - 1)))
    np.testing.assert_allclose(t[1:], res.times[1:], rtol=1e-3, atol=res.meta["dt"])  # 0.1 %, or one step
    # the effect's work is the Coulomb energy given up (the books close): within 0.1 %
    assert res.effect_work[-1] == pytest.approx(k_qq / r0 - k_qq / sep[-1], rel=1e-3)


def test_a_charge_in_a_uniform_field_falls_along_a_parabola(backend):
    q, e = 1e-9, (2e4, -1e4)
    scene = dataclasses.replace(two_balls(q, 0.0, 0.05), electrostatic=Electrostatics(field=e), duration=0.01)
    res = drumsim.run(scene, backend=backend, progress=False)
    a = q * np.array(e) / res.masses[0]
    t = res.times[:, None]
    # exact for a constant force on both integrators, to round-off (pymunk: to its first-order step, h a t)
    tol = 1e-9 if backend == "hertz" else 2 * res.meta["dt"] / res.times[-1]
    np.testing.assert_allclose(res.positions[:, 0] - res.positions[0, 0], 0.5 * a * t * t, rtol=tol,
                               atol=tol * float(np.max(np.abs(0.5 * a) * t[-1] ** 2)))


def test_like_charges_in_a_drum_spread_out(backend):
    """Eight like-charged balls start in a heap at the bottom of a drum with no gravity; they push
    each other apart and spread round the drum: over the second half of the run their mean
    distance from each other is twice the heap's, and their centre of mass (at the bottom at
    first) is near the drum's centre."""
    chamber = Chamber(radius=0.03, material="steel")
    scene = Scene(name="spread", chamber=chamber,
                  species=(Species("media", RadiusDistribution.fixed(0.003), "plastic_media", count=8),),
                  effects=CHARGED, electrostatic=Electrostatics(charges={"media": 2e-9}), gravity=(0.0, 0.0),
                  initial=InitialState(settle_time=0.0), duration=0.4, frame_dt=0.02)  # placed at the bottom
    res = drumsim.run(scene, backend=backend, progress=False)
    x = res.positions
    spread = np.hypot(x[:, :, None, 0] - x[:, None, :, 0], x[:, :, None, 1] - x[:, None, :, 1]).mean(axis=(1, 2))
    centre = np.hypot(*x.mean(axis=1).T)
    late = slice(res.n_frames // 2, None)
    assert spread[late].mean() > 2.0 * spread[0]
    assert centre[0] > 0.5 * chamber.radius and centre[late].mean() < 0.2 * centre[0]


def test_cutoff_path_against_the_exact_path_within_its_bound():
    """On a bed of 150 balls, a cut-off of two diameters changes the force on every ball by less
    than the bound of drumsim.effects.electrostatic (like charges: the worst case; mixed charges:
    half of it), and the exact path is the plain all-pairs sum (numpy, to 1e-12)."""
    from drumsim.backends import field_kernels as fk
    from drumsim.backends.hertz_kernels import Balls, Pose

    scene = drumsim.load_scene("charged_media")
    balls = initial_balls(scene, seed=1)
    n = balls.n
    geom = scene_geometry(scene)
    pose = Pose(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    x = balls.positions
    d = x[:, None, :] - x[None, :, :]
    r2 = (d ** 2).sum(axis=2)
    np.fill_diagonal(r2, np.inf)
    extent = 2 * scene.chamber.radius
    k = law.coulomb_constant(scene.fluid.relative_permittivity)
    for label, q in (("like", np.full(n, 1e-9)), ("mixed", rng.choice([-1e-9, 1e-9], n))):
        forces = {}
        for cutoff in (0.0, CUTOFF):
            b = Balls(x.copy(), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros((n, 2)), np.zeros(n),
                      balls.radii, balls.masses, balls.inertias, balls.material)
            el = fk.build_terms(scene, balls, (0.0, 0.0), geom)[1]._replace(q=q, cutoff=cutoff)
            fk.electric_forces(b, b.v, pose, el, 0.0)
            forces[cutoff] = b.acc.copy()
        exact = forces[0.0]
        reference = k * q[:, None] * (q[None, :, None] * d / r2[:, :, None] ** 1.5).sum(axis=1)
        np.testing.assert_allclose(exact, reference, rtol=1e-12, atol=1e-12 * np.abs(reference).max())
        miss = np.hypot(*(exact - forces[CUTOFF]).T)
        bound = law.cutoff_error_bound(1e-9, 1e-9, float(balls.radii.min()), extent, CUTOFF, k)
        assert np.all(miss <= bound), label
        assert miss.max() > 0.0  # the cut-off leaves something out
        if label == "mixed":
            assert miss.max() < 0.5 * bound


def test_charged_surfaces_fields():
    """A flat wall's field is the integral of its line charges (to 1e-6), sigma / (2 eps_0) just
    above its middle; a charged obstacle's, lambda / (2 pi eps_0 r) with lambda = 2 pi R sigma;
    and a ball near a charged part is pushed as q E / m from the first step."""
    k, sigma = K_VACUUM, 1e-6
    a, b = np.array([-0.02, 0.0]), np.array([0.03, 0.01])
    s = np.linspace(0.0, 1.0, 200001)[:-1] + 0.5 / 200000
    length = np.hypot(*(b - a))
    for p in ((0.01, 0.02), (-0.03, -0.004), (0.05, 0.0)):
        pts = a + s[:, None] * (b - a)
        dv = np.asarray(p) - pts
        lam = sigma * length / len(s)  # each element a line charge of sigma ds
        e_num = (2 * k * lam * dv / (dv ** 2).sum(axis=1)[:, None]).sum(axis=0)
        np.testing.assert_allclose(law.strip_field(*p, *a, *b, sigma, k), e_num, rtol=1e-6)
    mid = 0.5 * (a + b)
    normal = np.array([-(b - a)[1], (b - a)[0]]) / length
    e = law.strip_field(*(mid + 1e-9 * normal), *a, *b, sigma, k)
    assert np.dot(e, normal) == pytest.approx(sigma / (2 * law.VACUUM_PERMITTIVITY), rel=1e-6)
    radius, r = 0.01, 0.025
    assert law.line_charge_field(r, 0.0, 0.0, 0.0, 2 * math.pi * radius * sigma, k)[0] == pytest.approx(
        radius * sigma / (law.VACUUM_PERMITTIVITY * r))


def test_a_ball_near_a_charged_part_feels_its_field(backend):
    q, sigma, radius, r = 1e-10, 1e-7, 0.01, 0.02
    scene = Scene(name="charged_part", chamber=Chamber(radius=0.05, material="steel",
                                                       obstacles=(Obstacle((0.0, 0.0), radius, name="part"),)),
                  species=(Species("ball", RadiusDistribution.fixed(0.002), "steel", count=0),),
                  initial=InitialState(balls=(Ball("ball", (r, 0.0), charge=q),)), effects=CHARGED,
                  electrostatic=Electrostatics(surface_charges={"part": sigma}), gravity=(0.0, 0.0),
                  duration=1e-4, frame_dt=1e-4)
    res = drumsim.run(scene, backend=backend, progress=False)
    a = q * radius * sigma / (law.VACUUM_PERMITTIVITY * r) / res.masses[0]
    t = res.times[-1]
    assert res.velocities[-1, 0, 0] == pytest.approx(a * t, rel=1e-3)  # the field changes by 1e-4 over the run
    assert abs(res.velocities[-1, 0, 1]) < 1e-9 * a * t


# ---------------------------------------------------------------------------------------------
# Contact charging


def wall_impact(speed: float, charge: float, potentials: dict, efficiency: float = 1.0) -> Scene:
    r = 0.003
    return Scene(name="charging", chamber=Chamber(shape="open", material="steel",
                                                  walls=(FlatWall((-0.01, 0.0), (0.01, 0.0)),)),
                 species=(Species("ball", RadiusDistribution.fixed(r), "plastic_media", count=0),),
                 initial=InitialState(balls=(Ball("ball", (0.0, r), (0.0, -speed), charge=charge),)),
                 effects=CHARGED, gravity=(0.0, 0.0), duration=2e-4, frame_dt=2e-4,
                 electrostatic=Electrostatics(charging=Charging(potentials, efficiency=efficiency)))


def test_contact_charging_by_the_condenser_model(backend):
    """One impact on a grounded wall at 0.3 m/s: dq = eta eps_0 S / z_0 (V_c - k z_0 q / r^2), with S =
    pi R* delta_max the Hertz contact area at that speed, within 1e-6 (the same formulas, fed by the
    backend's own closing speed: the test checks the bookkeeping, which ball, which sign, when)."""
    speed, q0, r = 0.3, 2e-11, 0.003
    pot = {"plastic_media": 4.25, "steel": 4.4}
    scene = wall_impact(speed, q0, pot, efficiency=0.5)
    res = drumsim.run(scene, backend=backend, progress=False,
                      options={"impact_speed": speed} if backend == "hertz" else None)
    q = res.meta["electrostatic"]["final_charges"][0]
    pair = scene.pair("plastic_media", "steel")
    m = res.masses[0]
    delta = contact.hertz_max_overlap(m, contact.hertz_stiffness(pair.effective_modulus, r), speed)
    k = law.coulomb_constant(1.0)
    dq = law.condenser_transfer(math.pi * r * delta, law.CONTACT_GAP, 1.0, 0.5, 4.4 - 4.25,
                                law.gap_potential(q0, r, law.CONTACT_GAP, k))
    assert dq > 0  # plastic (lower work function) charges positive against steel
    assert q == pytest.approx(q0 + dq, rel=1e-6)


def test_charge_is_held_at_saturation(backend):
    """A ball charged to 0.999 of its saturation charge r^2 E_b / k that gains more stops there."""
    r = 0.003
    q_sat = law.saturation_charge(r, law.coulomb_constant(1.0), law.AIR_BREAKDOWN_FIELD)
    scene = wall_impact(0.3, 0.999 * q_sat, {"plastic_media": 0.0, "steel": 1e6})
    res = drumsim.run(scene, backend=backend, progress=False,
                      options={"impact_speed": 0.3} if backend == "hertz" else None)
    assert res.meta["electrostatic"]["final_charges"][0] == q_sat


# ---------------------------------------------------------------------------------------------
# Scene data


def test_electrostatic_data_is_validated_and_round_trips():
    base = drumsim.load_scene("charged_media")
    assert Scene.from_dict(tomllib.loads(base.to_toml())) == base
    with pytest.raises(SceneError, match=r"effects: 'electrostatic' needs an \[electrostatic\] table"):
        dataclasses.replace(base, electrostatic=None)
    with pytest.raises(SceneError, match=r"charges: 'beads' unknown \(the scene's species: media\)"):
        dataclasses.replace(base, electrostatic=Electrostatics(charges={"beads": 1e-9}))
    with pytest.raises(SceneError, match=r"cutoff -0.01 m must be > 0"):
        Electrostatics(cutoff=-0.01)
    with pytest.raises(SceneError, match=r"contact_potential has no value for material\(s\) steel"):
        dataclasses.replace(base, electrostatic=Electrostatics(charging=Charging({"plastic_media": 4.0})))
    with pytest.raises(SceneError, match=r"efficiency 1.5 must be in \(0, 1\]"):
        Charging({"steel": 4.4}, efficiency=1.5)
    round_drum = drumsim.load_scene("rolling")
    with pytest.raises(SceneError, match=r"a circle chamber takes none.*Gauss"):
        dataclasses.replace(round_drum, electrostatic=Electrostatics(surface_charges={"chamber": 1e-6}))
    explicit = two_balls(1e-9, -2e-9, 0.01)
    assert [b.charge for b in Scene.from_dict(tomllib.loads(explicit.to_toml())).initial.balls] == [1e-9, -2e-9]
