"""Contact physics at every restitution (issue 8): Coulomb friction in gross sliding, sticking impacts,
the energy books, rigid surfaces, recorded contact forces, and the run plan.

References: a sphere sliding throughout an impact receives the tangential impulse mu J_n (Coulomb),
which is the case whenever the contact-point slip exceeds (7/2) mu (1 + e) v_n (sphere on a wall;
the same for two equal spheres, whose reduced mass and inertia scale alike), Maw, Barber &
Fawcett, Wear 38, 101 (1976); Johnson, Contact Mechanics (1985), section 11.1 (elastic impact).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import drumsim
from drumsim.effects.contact import (effective_modulus, hertz_contact_time, hertz_max_overlap,
                                     hertz_stiffness)
from drumsim.errors import SceneError

R = 0.01  # m, ball radius
ALU = dict(density=2700.0, youngs_modulus=70e9, poisson_ratio=0.33)  # aluminium, the case
MU = 0.2
GROSS_ANGLES = (60.0, 70.0, 80.0)  # deg from the normal: tan > (7/2) mu (1 + e) = 1.4 at e = 1
RESTITUTIONS = (0.1, 0.3, 0.5, 0.8, 1.0)


def _scene(materials, balls, chamber=None, effects=("contact", "friction")):
    base = drumsim.load_scene("wall_impact")
    sp = dataclasses.replace(base.species[0], material=materials[0].name, radius=drumsim.RadiusDistribution.fixed(R))
    chamber = chamber or dataclasses.replace(base.chamber, material=materials[-1].name)
    return dataclasses.replace(base, materials=tuple(materials), species=(sp,), chamber=chamber,
                               initial=dataclasses.replace(base.initial, balls=tuple(balls)), effects=effects)


def _alu(e, mu=MU, name="glass_elastic", **changes):
    return drumsim.Material(name, restitution=e, friction=mu, **{**ALU, **changes})


def _wall_run(e, v, spin=0.0, mu=MU, dt_fraction=0.02, gap=2e-4, after=2.5e-4):
    """A ball at velocity v (x towards the flat wall at x = 0, y along it), every step a frame,
    for ``after`` [s] past first touch."""
    scene = _scene([_alu(e, mu)], [drumsim.Ball("glass", position=(-R - gap, 0.0), velocity=tuple(v), spin=spin)])
    duration = gap / v[0] + after
    sim_dt = drumsim.plan(scene, duration=duration, options={"dt_fraction": dt_fraction}, calibrate=False).dt
    return drumsim.run(scene, duration=duration, frame_dt=sim_dt, options={"dt_fraction": dt_fraction},
                       progress=False)


def _pair_run(e, u, mu=MU, dt_fraction=0.02, gap=2e-4):
    """Two equal balls closing at relative velocity u (unit, x along the line of centres at first
    touch), every step a frame."""
    half = (0.5 * u[0], 0.5 * u[1])
    d = (R + 0.5 * gap * u[0], 0.5 * gap * u[1])  # backed off along u: they touch along x after gap / |u|
    balls = [drumsim.Ball("glass", position=(-d[0], -d[1]), velocity=half),
             drumsim.Ball("glass", position=d, velocity=(-half[0], -half[1]))]
    scene = _scene([_alu(e, mu)], balls, chamber=drumsim.Chamber(shape="open", material="glass_elastic"))
    duration = gap + 2.5e-4
    sim_dt = drumsim.plan(scene, duration=duration, options={"dt_fraction": dt_fraction}, calibrate=False).dt
    return drumsim.run(scene, duration=duration, frame_dt=sim_dt, options={"dt_fraction": dt_fraction},
                       progress=False)


def _impulses_on_ball0(r, normal_of):
    """Normal and tangential impulse [N s] on ball 0 and the tangential contact-point slip [m/s] in
    each frame interval: the momentum change of every step projected on that step's contact frame
    (normal_of(frame) -> unit normal into ball 0), so that a turning normal is followed."""
    m = r.masses[0]
    dv = np.diff(r.velocities[:, 0, :], axis=0)
    n = np.array([normal_of(k) for k in range(r.n_frames)])
    n_mid = 0.5 * (n[1:] + n[:-1])
    n_mid /= np.linalg.norm(n_mid, axis=1)[:, None]
    t_mid = np.stack([-n_mid[:, 1], n_mid[:, 0]], axis=1)
    jn = m * np.einsum("fk,fk->f", dv, n_mid)
    jt = m * np.einsum("fk,fk->f", dv, t_mid)
    return jn, jt, n_mid, t_mid


@pytest.mark.parametrize("dt_fraction", [0.02, 0.002])
@pytest.mark.parametrize("e", RESTITUTIONS)
def test_gross_sliding_on_a_wall_gives_the_coulomb_impulse(e, dt_fraction):
    """Friction impulse = mu x normal impulse, within 0.5 % (the issue's tolerance), at the default
    step and at a 10x smaller one; and the friction force never points along the slip."""
    for angle in GROSS_ANGLES:
        th = math.radians(angle)
        v = (math.cos(th), math.sin(th))  # 1 m/s
        r = _wall_run(e, v, dt_fraction=dt_fraction, gap=2e-5)
        jn, jt, _, _ = _impulses_on_ball0(r, lambda k: np.array([-1.0, 0.0]))  # wall normal into the ball
        assert abs(jt.sum()) / (MU * jn.sum()) == pytest.approx(1.0, abs=0.005), f"{angle} deg"
        # slip of the contact point (at +R x from the centre) along y: v_y + omega R; it keeps its
        # sign throughout (gross sliding), and the force on the ball along y must oppose it
        slip = 0.5 * (r.velocities[1:, 0, 1] + r.velocities[:-1, 0, 1]) + R * 0.5 * (r.spins[1:, 0] + r.spins[:-1, 0])
        assert np.all(slip > 0), f"{angle} deg: the contact stopped slipping; not a gross-sliding case"
        fy = np.diff(r.velocities[:, 0, 1])
        assert np.all(fy <= 0.0), f"{angle} deg: friction along the slip"


@pytest.mark.parametrize("dt_fraction", [0.02, 0.002])
@pytest.mark.parametrize("e", RESTITUTIONS)
def test_gross_sliding_between_two_balls_gives_the_coulomb_impulse(e, dt_fraction):
    for angle in GROSS_ANGLES:
        th = math.radians(angle)
        u = (math.cos(th), math.sin(th))
        r = _pair_run(e, u, dt_fraction=dt_fraction, gap=2e-5)

        def normal(k):  # from ball 1 into ball 0
            d = r.positions[k, 0] - r.positions[k, 1]
            return d / np.linalg.norm(d)

        jn, jt, n_mid, t_mid = _impulses_on_ball0(r, normal)
        inside = np.abs(jn) > 0
        assert abs(jt.sum()) / (MU * jn.sum()) == pytest.approx(1.0, abs=0.005), f"{angle} deg"
        # contact-point velocity of 0 relative to 1, along t: (v0 - v1).t - (l0 w0 + l1 w1), l ~ R
        v = 0.5 * (r.velocities[1:] + r.velocities[:-1])
        w = 0.5 * (r.spins[1:] + r.spins[:-1])
        slip = np.einsum("fk,fk->f", v[:, 0] - v[:, 1], t_mid) - R * (w[:, 0] + w[:, 1])
        assert np.all(slip[inside] * np.sign(slip[inside][0]) > 0), f"{angle} deg: not gross sliding"
        assert np.all(jt[inside] * slip[inside] <= 0.0), f"{angle} deg: friction along the slip"


# Sticking (small-angle) impacts of the aluminium ball on the wall, mu = 0.3, 1 m/s: rebound spin
# [rad/s] and tangential restitution of the contact point, measured on the code before issue 8's
# fix (commit 808f008, the same scenes). In these the contact never slides (the spring stays within
# the Coulomb limit but for the first and last step), so the fix must leave them as they were.
STICKING = {  # (e, angle deg): (spin, tangential restitution)
    (0.5, 3.0): (-3.621205, -0.031209), (0.5, 6.0): (-7.265370, -0.026802), (0.5, 10.0): (-12.115348, -0.023114),
    (0.9, 3.0): (-1.565661, -0.581100), (0.9, 6.0): (-3.217373, -0.568994), (0.9, 10.0): (-5.492940, -0.557054),
}


@pytest.mark.parametrize("case", sorted(STICKING))
def test_sticking_impacts_are_unchanged(case):
    e, angle = case
    th = math.radians(angle)
    v = (math.cos(th), math.sin(th))
    scene = _scene([_alu(e, 0.3)], [drumsim.Ball("glass", position=(-R - 2e-4, 0.0), velocity=v)])
    duration = 2e-4 / v[0] + 2e-4
    r = drumsim.run(scene, duration=duration, frame_dt=duration, progress=False)
    spin = r.spins[-1, 0]
    beta = -(r.velocities[-1, 0, 1] + spin * R) / v[1]
    ref_spin, ref_beta = STICKING[case]
    # 1 %: the bound for "unchanged"
    assert spin == pytest.approx(ref_spin, rel=0.01)
    assert beta == pytest.approx(ref_beta, rel=0.01)


@pytest.mark.parametrize("e", [0.01, 0.1, 0.3, 0.5, 0.8, 1.0])
@pytest.mark.parametrize("kind", ["oblique", "spinning"])
def test_energy_books_close_in_sliding_contacts(e, kind):
    """The dissipated energy (work - change of kinetic + elastic energy, the wall at rest) never
    decreases, and after the impact it is the kinetic energy that Coulomb sliding and the
    restitution take (computed from the impulses: J_t = mu J_n, J_n from the measured rebound), so
    the books close with nothing stored or created by the tangential spring."""
    if kind == "oblique":
        v, spin = (math.cos(math.radians(70.0)), math.sin(math.radians(70.0))), 0.0
    else:  # a spinning ball landing square: the contact point slips at R w = 2 m/s
        v, spin = (1.0, 0.0), -200.0
    r = _wall_run(e, v, spin=spin, after=3e-3)  # at e = 0.01 the ball creeps out of its overlap
    ke = r.kinetic_energy_translational + r.kinetic_energy_rotational
    d = r.dissipated_energy
    # 1e-5 KE0: a frictionless elastic impact at this step shows one-step drops of its residual
    # energy (the integrator's own error) up to 9e-5 KE0; the books of sliding must add nothing
    # like the old law's drops (-0.02 to -82 KE0 per step, comparisons/sliding_impacts.py)
    assert np.all(np.diff(d) >= -1e-5 * ke[0])
    m, inertia = r.masses[0], r.inertias[0]
    vn0, vn1 = v[0], r.velocities[-1, 0, 0]
    jn = m * (vn0 - vn1)
    slip0 = v[1] + R * spin
    jt = -math.copysign(MU * jn, slip0)  # on the ball, along y
    vt1 = v[1] + jt / m
    w1 = spin + R * jt / inertia  # torque of F_y at +R x: R F_y about z
    ke1 = 0.5 * m * (vn1 ** 2 + vt1 ** 2) + 0.5 * inertia * w1 ** 2
    assert r.elastic_energy[-1] == 0.0
    # 1e-3: the rebound is read from the run; only the Coulomb impulse and the books are tested
    assert d[-1] == pytest.approx(ke[0] - ke1, rel=1e-3)
    assert r.spins[-1, 0] == pytest.approx(w1, rel=1e-3)


def test_rigid_wall_matches_hertz_with_the_ball_alone():
    """A glass ball at 10 m/s on a rigid flat: E* = E / (1 - nu^2) of the ball (Johnson 11.1)."""
    glass = drumsim.Material("glass", density=2800.0, youngs_modulus=48e9, poisson_ratio=0.2,
                             restitution=1.0, friction=0.0)
    wall = drumsim.Material("rigid_wall", density=7800.0, youngs_modulus="rigid", poisson_ratio=0.3,
                            restitution=1.0, friction=0.0)
    ball = drumsim.Ball("glass", position=(-R - 5e-4, 0.0), velocity=(10.0, 0.0))
    scene = _scene([glass, wall], [ball], effects=("contact",))
    m = 4 / 3 * math.pi * R ** 3 * 2800.0
    e_star = 48e9 / (1 - 0.2 ** 2)
    assert effective_modulus(48e9, 0.2, math.inf, 0.3) == pytest.approx(e_star, rel=1e-12)
    t_c = hertz_contact_time(m, R, e_star, 10.0)
    dt = t_c / 400  # resolved: the physics, not the step, is tested
    r = drumsim.run(scene, dt=dt, duration=1.5e-4, frame_dt=dt, progress=False,
                    options={"record_contact_forces": True})
    overlap = R + r.positions[:, 0, 0]
    n0 = hertz_stiffness(e_star, R)
    delta_ref = hertz_max_overlap(m, n0, 10.0)
    c = r.contact_forces
    assert len(c) == 1
    # 1 %: the tolerance; the step error at 400 steps per contact is ~1e-5, the duration's
    # resolution one step (0.25 %)
    assert overlap.max() == pytest.approx(delta_ref, rel=0.01)
    assert c.duration[0] == pytest.approx(t_c, rel=0.01)
    assert c.peak_normal_force[0] == pytest.approx(n0 * delta_ref ** 1.5, rel=0.01)
    # and the automatic step is bounded by that same contact time (at the scene's impact speed)
    limits = drumsim.backends.hertz.time_step_limits(scene, drumsim.initial_balls(scene))
    assert limits["contact_time"] == pytest.approx(hertz_contact_time(m, R, e_star, limits["impact_speed"]), rel=1e-12)


def test_rigid_materials_are_read_and_saved_as_written(tmp_path):
    scene = drumsim.load_scene("wall_impact")
    for value in ("rigid", math.inf):
        wall = drumsim.Material("plate", density=7800.0, youngs_modulus=value, poisson_ratio=0.3,
                                restitution=0.9, friction=0.2)
        s = dataclasses.replace(scene, materials=(wall, _alu(1.0, 0.0)),
                                chamber=dataclasses.replace(scene.chamber, material="plate"))
        path = tmp_path / "rigid.toml"
        s.to_toml(path)
        again = drumsim.load_scene(path)
        assert again.material("plate").youngs_modulus == value
        assert again.material("plate").is_rigid
        assert again.pair("plate", "glass_elastic").effective_modulus == pytest.approx(70e9 / (1 - 0.33 ** 2))
    text = path.read_text()
    assert "inf" in text
    with pytest.raises(SceneError, match=r"youngs_modulus 'soft' must be a number > 0 Pa, or 'rigid'"):
        drumsim.Material("x", density=1.0, youngs_modulus="soft", poisson_ratio=0.3, restitution=0.5, friction=0.1)
    with pytest.raises(SceneError, match=r"youngs_modulus nan"):
        drumsim.Material("x", density=1.0, youngs_modulus=math.nan, poisson_ratio=0.3, restitution=0.5, friction=0.1)
    with pytest.raises(SceneError, match=r"density inf kg/m\^3 must be finite|density inf must be finite"):
        drumsim.Material("x", density=math.inf, youngs_modulus="rigid", poisson_ratio=0.3, restitution=0.5,
                         friction=0.1)


def test_rigid_balls_are_refused_by_hertz():
    scene = _scene([_alu(0.5, youngs_modulus="rigid")], [drumsim.Ball("glass", position=(-0.02, 0.0))])
    with pytest.raises(SceneError, match="species 'glass': material 'glass_elastic' is rigid"):
        drumsim.run(scene, progress=False)


def test_recorded_contact_forces_match_hertz_and_round_trip(tmp_path):
    """An elastic glass ball at 10 m/s on a glass flat: peak force and contact time of Hertz (Johnson
    11.1), normal impulse 2 m v (elastic rebound); off by default."""
    scene = drumsim.load_scene("wall_impact")
    m = 4 / 3 * math.pi * R ** 3 * 2800.0
    e_star = effective_modulus(48e9, 0.2, 48e9, 0.2)
    t_c = hertz_contact_time(m, R, e_star, 10.0)
    dt = t_c / 400
    r = drumsim.run(scene, dt=dt, duration=1.5e-4, frame_dt=1e-5, progress=False,
                    options={"record_contact_forces": True})
    c = r.contact_forces
    n0 = hertz_stiffness(e_star, R)
    assert len(c) == 1 and c.kind[0] == 1 and c.i[0] == 0
    # 1 %: the tolerance (duration resolved to one step, 0.25 %)
    assert c.peak_normal_force[0] == pytest.approx(n0 * hertz_max_overlap(m, n0, 10.0) ** 1.5, rel=0.01)
    assert c.duration[0] == pytest.approx(t_c, rel=0.01)
    assert c.normal_impulse[0] == pytest.approx(2 * m * 10.0, rel=1e-3)  # the run's own rebound is within 1e-3
    assert c.tangential_impulse[0] == 0.0
    assert c.start[0] == pytest.approx(r.impacts.time[0])
    r.save(tmp_path / "c.npz")
    again = drumsim.load_result(tmp_path / "c.npz")
    np.testing.assert_array_equal(again.contact_forces.peak_normal_force, c.peak_normal_force)
    assert drumsim.run(scene, duration=1.5e-4, progress=False).contact_forces is None


def test_step_times_do_not_depend_on_how_steps_are_split():
    """t = t0 + k dt from a global step count: chunking and buffer growth change nothing."""
    scene = drumsim.load_scene("hexagonal_barrel")
    scene = dataclasses.replace(scene, initial=drumsim.InitialState(settle_time=0.005))
    runs = [drumsim.run(scene, duration=0.01, frame_dt=0.0025, progress=False, options={"chunk": c})
            for c in (2000, 7)]
    for name in ("times", "positions", "velocities", "spins", "chamber_work"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    np.testing.assert_array_equal(runs[0].impacts.time, runs[1].impacts.time)


def test_plan_agrees_with_the_run():
    scene = dataclasses.replace(drumsim.load_scene("hexagonal_barrel"), initial=drumsim.InitialState(settle_time=0.004))
    for backend in ("hertz", "pymunk"):
        p = drumsim.plan(scene, backend=backend, duration=0.01, frame_dt=0.002, seed=3)
        r = drumsim.run(scene, backend=backend, duration=0.01, frame_dt=0.002, seed=3, progress=False)
        assert (p.dt, p.steps, p.frames, p.balls) == (r.meta["dt"], r.meta["steps"], r.n_frames, r.n_balls)
        assert p.dt == min(p.bounds.values())
        assert p.wall_time > 0 and p.calibration["steps"] > 0
        assert p.result_bytes >= r.positions.nbytes + r.velocities.nbytes
    p = drumsim.plan(scene, dt=1e-7, duration=0.01, frame_dt=0.002, calibrate=False)
    assert p.dt == 1e-7 and p.limited_by == "requested" and math.isnan(p.wall_time)
    assert "time step dt" in str(p)


@pytest.mark.slow
def test_plan_wall_time_is_within_a_factor_two_on_the_rolling_drum():
    """The estimate, against the measured wall time of the bundled default scene (about a minute)."""
    p = drumsim.plan("rolling")
    r = drumsim.run("rolling", progress=False)
    assert p.steps == r.meta["steps"]
    assert 0.5 < p.wall_time / r.meta["wall_time"] < 2.0


def test_a_long_run_says_so_before_it_starts(monkeypatch):
    import importlib

    plan_module = importlib.import_module("drumsim.plan")
    monkeypatch.setattr(plan_module, "LONG_RUN", 1e-9)  # every run is "long": the warning must come
    scene = drumsim.load_scene("wall_impact")
    with pytest.warns(UserWarning, match=r"this run will take about .* \(an estimate from a short calibration"):
        drumsim.run(scene, duration=2e-5, frame_dt=2e-5, progress=False)
    monkeypatch.setattr(plan_module, "LONG_RUN", 180.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a short run is not calibrated and does not warn
        drumsim.run(scene, duration=2e-5, frame_dt=2e-5, progress=False)


def test_the_mindlin_laws_constants_give_the_papers_formulas():
    """k_t = K_t sqrt(delta) and c_t = C_t delta^(1/4) (the per-pair constants the kernels keep)
    against k_t = 8 G* sqrt(R* delta), c_t = gamma sqrt(2/3) sqrt(m* k_t) written out, over six
    decades of overlap: equal to round-off (a few ulp of the two square roots moved)."""
    from drumsim.effects.friction import (mindlin_coefficient, mindlin_stiffness, tangential_damping,
                                          tangential_damping_coefficient)

    g_star, r_star, m_star, gamma = 3.1e9, 2.5e-3, 4.2e-4, 0.37
    kt0 = mindlin_coefficient(g_star, r_star)
    ct0 = tangential_damping_coefficient(gamma, m_star, kt0)
    for delta in np.geomspace(1e-10, 1e-4, 25):
        kt = 8.0 * g_star * math.sqrt(r_star * delta)
        assert mindlin_stiffness(kt0, math.sqrt(delta)) == pytest.approx(kt, rel=1e-14)
        assert tangential_damping(ct0, math.sqrt(math.sqrt(delta))) == pytest.approx(
            gamma * math.sqrt(2.0 / 3.0) * math.sqrt(m_star * kt), rel=1e-14)
