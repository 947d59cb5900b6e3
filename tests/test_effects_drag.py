"""The fluid (effect 'drag', drumsim.effects.drag) against analytic results, on every backend.

The single-ball scenes list the effects the bundled wet barrel lists (gravity, contact, friction,
rolling, drag, with a lubricated restitution), so that they share its compiled kernel: a lone ball
in an open chamber touches nothing, and what is tested is the fluid alone.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import drumsim
from drumsim.effects import drag as law
from drumsim.errors import SceneError
from drumsim.fields import FLUIDS, Drag, Fluid
from drumsim.materials import Material
from drumsim.scene import Ball, Chamber, FlatWall, InitialState, RadiusDistribution, Scene, Species

G = 9.80665
WET = ("gravity", "contact", "friction", "rolling", "drag")
GLYCEROL = Fluid("glycerol", density=1260.0, viscosity=1.41, relative_permittivity=42.5,
                 source="glycerol at 20 C: CRC Handbook")


def lone_ball(fluid: Fluid, radius: float, material: str | Material = "steel", duration: float = 0.05,
              velocity=(0.0, 0.0), spin: float = 0.0, drag: Drag = Drag(lubrication=True), gravity=(0.0, -G),
              frame_dt: float | None = None) -> Scene:
    mats = (material,) if isinstance(material, Material) else ()
    name = material.name if isinstance(material, Material) else material
    return Scene(name="lone_ball", chamber=Chamber(shape="open", material=name), materials=mats,
                 species=(Species("ball", RadiusDistribution.fixed(radius), name, count=0),),
                 initial=InitialState(balls=(Ball("ball", (0.0, 0.0), velocity, spin),)), effects=WET,
                 fluid=fluid, drag=drag, gravity=gravity, duration=duration,
                 frame_dt=frame_dt or duration / 10)


def run(scene: Scene, backend: str, **kw):
    if backend == "hertz":  # nothing to touch: the step may be the stable limit's
        kw.setdefault("options", {"dt_fraction": 0.2, "rayleigh_fraction": 0.5})
    return drumsim.run(scene, backend=backend, progress=False, **kw)


# ---------------------------------------------------------------------------------------------
# Settling


def test_terminal_speed_in_the_stokes_regime(backend):
    """A glass bead of 0.5 mm in glycerol (Re = 4e-4) settles at Stokes' 2 (rho_p - rho_f) g r^2 / (9 mu),
    within 1 % (the issue's tolerance; Schiller-Naumann's correction at this Re is 0.07 %): with
    the default law and with 'stokes'."""
    r = 5e-4
    for drag_law in ("schiller_naumann", "stokes"):
        scene = lone_ball(GLYCEROL, r, "glass", duration=2e-3, drag=Drag(law=drag_law, lubrication=True))
        res = run(scene, backend)
        stokes = 2.0 * (2500.0 - GLYCEROL.density) * G * r * r / (9.0 * GLYCEROL.viscosity)
        v = -res.velocities[-1, 0, 1]
        re = law.reynolds_number(v, r, GLYCEROL.density, GLYCEROL.viscosity)
        assert re < 1e-3
        # after 20 relaxation times (tau = 9.8e-5 s) the ball is at its terminal speed to e^-20
        assert v == pytest.approx(stokes, rel=0.01), drag_law
        if drag_law == "stokes":  # the law itself: exact up to the integrator's round-off
            assert v == pytest.approx(stokes, rel=1e-6)
        assert abs(res.velocities[-1, 0, 0]) < 1e-12


def test_terminal_speed_at_re_100_schiller_naumann(backend):
    """A steel ball of 2 mm in a water-glycerol mixture settles at Re = 101, at the speed where
    Schiller-Naumann's drag balances its buoyant weight (0.373 m/s), within 1 % (after 10
    relaxation times); that law's C_d(100) = 1.09 is the standard drag curve's (Clift, Grace & Weber
    1978, table 5.2: 1.09), to 1 %."""
    mixture, r = Fluid("water-glycerol", density=1150.0, viscosity=8.5e-3, source="test data"), 1e-3
    scene = lone_ball(mixture, r, duration=0.3, frame_dt=0.03)
    res = run(scene, backend)
    v_t = law.terminal_velocity(r, 7800.0, mixture.density, mixture.viscosity, G, law.SCHILLER_NAUMANN)
    v = -res.velocities[-1, 0, 1]
    assert law.reynolds_number(v, r, mixture.density, mixture.viscosity) == pytest.approx(100.9, abs=0.5)
    assert v == pytest.approx(v_t, rel=0.01)
    assert law.drag_coefficient(100.0, law.SCHILLER_NAUMANN) == pytest.approx(1.09, rel=0.01)


def test_buoyancy_balances_gravity_at_equal_densities(backend):
    """A ball as dense as the water it is in does not move; one half as dense rises."""
    water = FLUIDS["water"]
    for density, sign in ((water.density, 0.0), (0.5 * water.density, 1.0)):
        neutral = Material("floater", density=density, youngs_modulus=3e9, poisson_ratio=0.35, restitution=0.5,
                           friction=0.3)
        res = run(lone_ball(water, 0.003, neutral, duration=0.05), backend)
        vy = res.velocities[:, 0, 1]
        if sign == 0.0:
            assert np.all(np.abs(res.velocities) < 1e-12) and np.all(np.abs(res.positions) < 1e-12)
        else:
            assert np.all(vy[1:] > 0.0)


def test_added_mass_slows_the_approach_to_the_same_terminal_speed(backend):
    """Stokes drag with added mass: v(t) = v_t (1 - exp(-t / tau)), tau = (m + rho_f V / 2) / (6 pi mu r),
    v_t unchanged; at t = tau the ball has (1 - 1/e) of v_t, within 1 % (pymunk's first-order step
    is taken at tau / 200: its error there is ~ dt / (2 tau))."""
    r = 1e-3
    m = 4.0 / 3.0 * math.pi * r ** 3 * 2500.0
    for added in (False, True):
        m_in = m + (law.added_mass(r, GLYCEROL.density) if added else 0.0)
        tau = m_in / (6.0 * math.pi * GLYCEROL.viscosity * r)
        scene = lone_ball(GLYCEROL, r, "glass", duration=tau, frame_dt=tau,
                          drag=Drag(law="stokes", added_mass=added, lubrication=True))
        res = run(scene, backend, dt=tau / 200 if backend == "pymunk" else None)
        v_t = 2.0 * (2500.0 - GLYCEROL.density) * G * r * r / (9.0 * GLYCEROL.viscosity)
        t = res.times[-1]
        assert -res.velocities[-1, 0, 1] == pytest.approx(v_t * (1.0 - math.exp(-t / tau)), rel=0.01), added


def test_rotational_drag_stops_a_spin_as_stokes_says(backend):
    """A ball spinning in glycerol (Re_R = 0.3): omega(t) = omega_0 exp(-t / tau_r),
    tau_r = I / (8 pi mu r^3), within 1 % at t = tau_r."""
    r, w0 = 2e-3, 30.0
    m = 4.0 / 3.0 * math.pi * r ** 3 * 7800.0
    tau = 0.4 * m * r * r / (8.0 * math.pi * GLYCEROL.viscosity * r ** 3)
    assert GLYCEROL.density * 4 * r * r * w0 / GLYCEROL.viscosity < 32.0  # the Stokes branch
    scene = lone_ball(GLYCEROL, r, duration=tau, frame_dt=tau, spin=w0, gravity=(0.0, 0.0),
                      drag=Drag(rotational=True, lubrication=True))
    res = run(scene, backend, dt=tau / 200 if backend == "pymunk" else None)
    assert res.spins[-1, 0] == pytest.approx(w0 * math.exp(-res.times[-1] / tau), rel=0.01)


def test_a_neutral_ball_turns_with_a_fluid_that_turns_with_the_drum(backend):
    """In a fluid turning rigidly with the drum (no gravity), a ball as dense as the fluid comes to
    the fluid's velocity omega x r and stays on its circle: the fluid's pressure gradient is the
    centripetal force it needs. Velocity within 1 % of omega r, radius within 0.1 %."""
    neutral = Material("neutral", density=GLYCEROL.density, youngs_modulus=3e9, poisson_ratio=0.35, restitution=0.5,
                       friction=0.3)
    omega, r0 = 2.0, 0.05
    scene = Scene(name="turning_fluid", chamber=Chamber(radius=0.1, material="neutral"), materials=(neutral,),
                  species=(Species("ball", RadiusDistribution.fixed(0.005), "neutral", count=0),),
                  initial=InitialState(balls=(Ball("ball", (r0, 0.0)),)), effects=WET,
                  fluid=dataclasses.replace(GLYCEROL, moves_with="chamber"), drag=Drag(lubrication=True),
                  gravity=(0.0, 0.0), motion=drumsim.Motion(rotation=drumsim.Rotation(omega)), duration=0.1,
                  frame_dt=0.01)
    res = run(scene, backend)  # tau = 3.9 ms: 25 relaxation times
    x, v = res.positions[-1, 0], res.velocities[-1, 0]
    assert np.hypot(*x) == pytest.approx(r0, rel=1e-3)
    np.testing.assert_allclose(v, omega * np.array([-x[1], x[0]]), atol=0.01 * omega * r0)


# ---------------------------------------------------------------------------------------------
# Lubricated restitution


@pytest.mark.parametrize("speed", [5.0, 0.5, 0.05])
def test_lubricated_restitution_of_a_wall_impact(backend, speed):
    """A steel ball of 2 mm hitting a wall at ``speed`` in a viscous fluid (mu = 0.05 Pa s) rebounds
    with e_dry (1 - 10 / St), St = m v / (6 pi mu r^2) (Joseph et al. 2001), or not at all below
    St = 10: within 1 % of e_dry (the fluid's drag over the contact, ~1e-4 of the speed, aside)."""
    r, mu = 2e-3, 0.05
    oil = Fluid("oil", density=0.0, viscosity=mu)  # no buoyancy or pressure: the impact alone
    steel = drumsim.PRESETS["steel"]
    scene = Scene(name="wet_impact", chamber=Chamber(shape="open", material="steel",
                                                     walls=(FlatWall((-0.01, 0.0), (0.01, 0.0)),)),
                  species=(Species("ball", RadiusDistribution.fixed(r), "steel", count=0),),
                  initial=InitialState(balls=(Ball("ball", (0.0, r), (0.0, -speed)),)), effects=WET, fluid=oil,
                  drag=Drag(lubrication=True), gravity=(0.0, 0.0), duration=2e-4, frame_dt=2e-4)
    res = drumsim.run(scene, backend=backend, progress=False, options={"impact_speed": speed} if backend == "hertz"
                      else None)
    m = 4.0 / 3.0 * math.pi * r ** 3 * steel.density
    st = law.stokes_number(m, speed, r, mu)
    expected = law.lubricated_restitution(steel.restitution, st)
    rebound = res.velocities[-1, 0, 1] / speed
    if st <= law.CRITICAL_STOKES:
        assert rebound < 0.02  # held: e = 0.01
    else:
        assert rebound == pytest.approx(expected, abs=0.01 * steel.restitution)


def test_wet_restitution_law():
    """e_wet / e_dry = 1 - St_c / St above St_c = 10, and the least wet restitution below it."""
    assert law.lubricated_restitution(0.9, 100.0) == pytest.approx(0.81)
    assert law.lubricated_restitution(0.9, 10.0) == law.MIN_WET_RESTITUTION
    assert law.lubricated_restitution(0.9, math.inf) == 0.9
    assert law.stokes_number(1e-3, 0.1, 1e-3, 1e-3) == pytest.approx(1e-4 / (6 * math.pi * 1e-9))


# ---------------------------------------------------------------------------------------------
# The laws themselves


def test_drag_laws_meet_their_limits():
    """Schiller-Naumann tends to Stokes as Re -> 0 and meets Newton at Re = 1000; the drag is along
    the fluid's velocity past the ball; an inviscid fluid has form drag; a vacuum none."""
    r, rho, mu = 1e-3, 1000.0, 1e-3
    assert law.drag_factor(1e-6, law.SCHILLER_NAUMANN) == pytest.approx(1.0, abs=1e-4)
    assert law.drag_coefficient(1000.0, law.SCHILLER_NAUMANN) == pytest.approx(0.44, rel=0.005)
    fx, fy = law.drag_force(0.3, -0.4, r, rho, mu, law.SCHILLER_NAUMANN)
    assert fx / fy == pytest.approx(-0.75) and fx > 0
    assert law.drag_force(1.0, 0.0, r, rho, 0.0, law.SCHILLER_NAUMANN)[0] == pytest.approx(
        0.5 * rho * 0.44 * math.pi * r * r)
    assert law.drag_force(1.0, 0.0, r, 0.0, 0.0, law.SCHILLER_NAUMANN) == (0.0, 0.0)
    stokes = law.drag_force(1e-3, 0.0, r, rho, mu, law.STOKES)[0]
    assert stokes == pytest.approx(6 * math.pi * mu * r * 1e-3)
    # rotational drag: Stokes' 8 pi mu r^3 Omega below Re_R = 32, continuous at 32 within 0.15 %
    w32 = 32.0 * mu / (rho * 4 * r * r)
    low = law.rotational_drag_torque(w32 * (1 - 1e-9), r, rho, mu)
    high = law.rotational_drag_torque(w32 * (1 + 1e-9), r, rho, mu)
    assert low == pytest.approx(-8 * math.pi * mu * r ** 3 * w32, rel=1e-6)
    assert high == pytest.approx(low, rel=0.0016)


# ---------------------------------------------------------------------------------------------
# Scene data


def test_fluid_data_is_validated_and_saved_as_written():
    base = drumsim.load_scene("wet_barrel")
    assert base.fluid.name == "compound" and base.fluid.moves_with == "chamber"
    text = base.to_toml()
    assert 'preset = "compound"' in text and "density" not in text.split("[fluid]")[1].split("[")[0]
    assert Scene.from_dict(tomllib.loads(text)) == base
    with pytest.raises(SceneError, match=r"effects: 'drag' needs a fluid"):
        dataclasses.replace(base, fluid=None)
    with pytest.raises(SceneError, match=r"fluid 'x': viscosity -1.0 Pa s must be >= 0"):
        Fluid("x", density=1.0, viscosity=-1.0)
    with pytest.raises(SceneError, match=r"moves_with 'drum' is unknown \(allowed: lab, chamber\)"):
        Fluid("x", density=1.0, viscosity=1.0, moves_with="drum")
    with pytest.raises(SceneError, match=r"drag: law 'ergun' is unknown \(allowed: schiller_naumann, stokes, newton\)"):
        Drag(law="ergun")
    with pytest.raises(SceneError, match=r"drag: added_mass 1 must be true or false"):
        Drag(added_mass=1)
    d = base.to_dict()
    d["fluid"] = {"preset": "water", "viscosity": 2e-3}  # a preset changed is the user's own fluid
    changed = Scene.from_dict(d)
    assert changed.fluid.viscosity == 2e-3 and changed.fluid.density == FLUIDS["water"].density
    assert Scene.from_dict(tomllib.loads(changed.to_toml())) == changed
    d["fluid"] = {"preset": "mercury"}
    with pytest.raises(SceneError, match=r"preset 'mercury' is unknown \(presets: air, water, compound\)"):
        Scene.from_dict(d)
