"""Resistance of the medium, the paper's eq. (3): drag, buoyancy, added mass, rotational drag, and
optionally a restitution lubricated by the fluid.

The balls move in a fluid (``Scene.fluid``: air, water, a finishing compound, or a density rho_f
[kg/m^3] and viscosity mu [Pa s]) that is at rest in the lab or turns rigidly with the chamber
(``moves_with = "chamber"``: the steady flow of a fluid filling a turning drum, with the balls'
own stirring left out). u(x) [m/s] is the fluid's velocity at a ball's centre and Du/Dt [m/s^2]
its acceleration there (0 in the lab; for the chamber's rigid motion a_c + alpha x r - omega^2 r,
r = x - centre). Every force below acts on one ball of radius r [m], volume V = 4/3 pi r^3,
velocity v, spin omega_b [rad/s]; w = u - v is the fluid's velocity past the ball.

**Drag** (Clift, Grace & Weber, *Bubbles, Drops and Particles* (1978), ch. 5)::

    F_d = 6 pi mu r f(Re) w,   Re = 2 r rho_f |w| / mu,   f = C_d Re / 24

    law "schiller_naumann" (default)  f = 1 + 0.15 Re^0.687      Re <= 1000
                                      f = 0.44 Re / 24  (Newton) Re >  1000
    law "stokes"                      f = 1                       (creeping flow, Re << 1)
    law "newton"                      f = 0.44 Re / 24            (C_d = 0.44, 1e3 < Re < 2e5)

Schiller & Naumann, Z. Ver. Dtsch. Ing. 77, 318 (1933): within ~5 % of the standard drag curve
up to Re = 1000, where it meets Newton's C_d = 0.44 (to 0.4 %). It tends to Stokes' law as
Re -> 0 (0.15 Re^0.687 is 0.13 % at Re = 1e-3). Written as ``0.5 rho_f C_d pi r^2 |w| w`` in the
Newton regime, so that an inviscid fluid (mu = 0) still has form drag and a vacuum (rho_f = mu = 0)
exerts nothing.

**Buoyancy and the fluid's pressure gradient** (Maxey & Riley, Phys. Fluids 26, 883 (1983))::

    F_p = m_f (Du/Dt - g),   m_f = rho_f V   (the displaced fluid's mass)

-m_f g is Archimedes' buoyancy; m_f Du/Dt is the pressure gradient that accelerates the fluid
around the ball (a fluid turning with the drum pushes denser-than-fluid balls outwards less than
their own inertia does: centrifugal buoyancy).

**Added mass** (optional, ``added_mass = true``): the fluid the ball drags along,
m_a = C_a rho_f V with C_a = 1/2 for a sphere (Lamb, *Hydrodynamics* (1932), sec. 92); its force
-m_a (dv/dt - Du/Dt) is implicit in the acceleration, so a backend integrates with the inertial mass
m + m_a (contacts included: the entrained fluid moves with the ball through an impact, and the
restitution of the Hertz-Tsuji contact depends on its damping coefficient alone, not on the
mass) and adds m_a (Du/Dt - g) here to keep the weight at m g. The force the fluid exerts is then
F_fluid = F_d + F_p + m_a (Du/Dt - dv/dt) (:func:`fluid_force_power`).

**Rotational drag** (optional, ``rotational_drag = true``) on a ball spinning at omega_b relative to
the fluid's rotation Omega_f (0 in the lab, the chamber's omega when the fluid turns with it)::

    T = -(rho_f / 2) r^5 C_R |Omega| Omega,  Omega = omega_b - Omega_f,  Re_R = rho_f (2 r)^2 |Omega| / mu
    C_R = 64 pi / Re_R                                  Re_R <= 32   (T = -8 pi mu r^3 Omega, exact)
    C_R = 12.9 / Re_R^0.5 + 128.4 / Re_R                32 < Re_R    (Dennis, Singh & Ingham,
                                                                      J. Fluid Mech. 101, 257 (1980))

as used for particles in fluids by Sommerfeld (Crowe, Schwarzkopf, Sommerfeld & Tsuji, *Multiphase
Flows with Droplets and Particles*, 2nd ed. (2012), ch. 4); the two branches meet at Re_R = 32
within 0.15 %; above Re_R = 1000 the fit is extrapolated.

**Lubricated restitution** (optional, ``lubrication = true``): a fluid film between two surfaces
takes energy out of an impact, more the slower and the smaller the ball. Joseph, Zenit, Hunt &
Rosenwinkel, J. Fluid Mech. 433, 329 (2001) measured the normal restitution of spheres hitting a
wall in water-glycerol mixtures as a function of the impact Stokes number alone: no rebound below
St ~ 10, the dry value above St ~ 500. drumsim uses the lubrication-theory form that fits it
(Davis, Serayssol & Hinch, J. Fluid Mech. 163, 479 (1986); Barnocky & Davis, Phys. Fluids 31,
1324 (1988); the wet restitution decays linearly in 1/St, Mueller & Huang, arXiv:1601.07032
(2016))::

    e_wet = e_dry (1 - St_c / St),   St = m* v_n / (6 pi mu R*^2),   St_c = 10

(St = rho_p d v / (9 mu) for a sphere on a wall, Joseph et al.'s definition), taken per impact from
its normal closing speed v_n, with e_wet at least :data:`MIN_WET_RESTITUTION`: below St_c the
contact is damped as hard as the explicit step allows and the balls stay together.
"""
from __future__ import annotations

import math

#: drag laws, by name (the scene's ``[drag] law``) -> code (the compiled kernels take the code)
SCHILLER_NAUMANN, STOKES, NEWTON = 0, 1, 2
DRAG_LAWS = {"schiller_naumann": SCHILLER_NAUMANN, "stokes": STOKES, "newton": NEWTON}

NEWTON_DRAG_COEFFICIENT = 0.44  # C_d of a sphere for 1e3 < Re < 2e5 (Clift, Grace & Weber 1978)
SCHILLER_NAUMANN_LIMIT = 1000.0  # Re above which Schiller-Naumann hands over to Newton
ADDED_MASS_COEFFICIENT = 0.5  # C_a of a sphere (Lamb 1932)
CRITICAL_STOKES = 10.0  # St below which a ball does not rebound (Joseph et al. 2001)
#: the least restitution a lubricated contact is given (an impact below St_c): e = 0.01 needs a
#: Tsuji damping gamma of 10.7, still stable and accurate at the default step (issue 8 tests it)
MIN_WET_RESTITUTION = 0.01


def reynolds_number(speed: float, radius: float, density: float, viscosity: float) -> float:
    """Re = 2 r rho_f |w| / mu of a sphere of ``radius`` [m] at relative ``speed`` [m/s] (inf if mu = 0)."""
    if viscosity <= 0.0:
        return math.inf if speed * density > 0.0 else 0.0
    return 2.0 * radius * density * speed / viscosity


def drag_factor(re: float, law: int) -> float:
    """f = C_d Re / 24, the drag over Stokes' drag 6 pi mu r |w|, for Reynolds number ``re``."""
    if law == STOKES:
        return 1.0
    if law == NEWTON or re > SCHILLER_NAUMANN_LIMIT:
        return NEWTON_DRAG_COEFFICIENT * re / 24.0
    return 1.0 + 0.15 * re ** 0.687


def drag_coefficient(re: float, law: int) -> float:
    """C_d = 24 f(Re) / Re (for tables and tests; the force is computed from f)."""
    return 24.0 * drag_factor(re, law) / re


def drag_force(wx: float, wy: float, radius: float, density: float, viscosity: float, law: int):
    """Drag (F_x, F_y) [N] on a sphere of ``radius`` [m] that the fluid passes at (wx, wy) =
    u - v [m/s] (the force points along w); ``law`` one of :data:`DRAG_LAWS`."""
    speed = math.sqrt(wx * wx + wy * wy)
    if speed == 0.0:
        return 0.0, 0.0
    re = reynolds_number(speed, radius, density, viscosity)
    if law == NEWTON or (law == SCHILLER_NAUMANN and re > SCHILLER_NAUMANN_LIMIT):
        c = 0.5 * density * NEWTON_DRAG_COEFFICIENT * math.pi * radius * radius * speed
    else:
        c = 6.0 * math.pi * viscosity * radius * drag_factor(re, law)
    return c * wx, c * wy


def rotational_drag_torque(omega_rel: float, radius: float, density: float, viscosity: float) -> float:
    """Torque [N m] of the fluid on a sphere of ``radius`` [m] spinning at ``omega_rel`` [rad/s]
    relative to the fluid's own rotation (see the module docstring)."""
    if omega_rel == 0.0:
        return 0.0
    if viscosity <= 0.0:
        return 0.0  # the correlation has no inviscid limit; an ideal fluid exerts no torque on a sphere
    stokes = -8.0 * math.pi * viscosity * radius ** 3 * omega_rel
    re = density * 4.0 * radius * radius * abs(omega_rel) / viscosity
    if re <= 32.0:
        return stokes
    c_r = 12.9 / math.sqrt(re) + 128.4 / re
    return -0.5 * density * radius ** 5 * c_r * abs(omega_rel) * omega_rel


def displaced_mass(radius: float, density: float) -> float:
    """m_f = rho_f 4/3 pi r^3 [kg], the fluid a ball displaces."""
    return density * 4.0 / 3.0 * math.pi * radius ** 3


def added_mass(radius: float, density: float) -> float:
    """m_a = C_a rho_f V [kg] (C_a = 1/2, a sphere)."""
    return ADDED_MASS_COEFFICIENT * displaced_mass(radius, density)


def fluid_motion(px: float, py: float, moving: bool, ox: float, oy: float, vx: float, vy: float, om: float,
                 al: float, ax: float, ay: float):
    """Velocity (u_x, u_y) [m/s] and acceleration (Du/Dt) [m/s^2] of the fluid at the lab point
    (px, py): 0 in a fluid at rest; with ``moving``, the rigid motion of a chamber whose centre
    (ox, oy) moves at (vx, vy) with acceleration (ax, ay) and which turns at om [rad/s] with angular
    acceleration al [rad/s^2]: u = v_c + om x r, Du/Dt = a_c + al x r - om^2 r, r = p - centre."""
    if not moving:
        return 0.0, 0.0, 0.0, 0.0
    rx, ry = px - ox, py - oy
    return (vx - om * ry, vy + om * rx,
            ax - al * ry - om * om * rx, ay + al * rx - om * om * ry)


def fluid_force_power(fx: float, fy: float, m_a: float, gx: float, gy: float, accx: float, accy: float,
                      vx: float, vy: float) -> float:
    """Power [W] of the fluid's force on a ball moving at (vx, vy) [m/s]: the drag, pressure and
    added-mass terms (fx, fy) a backend applies with the inertial mass m + m_a, corrected by
    m_a (g - dv/dt) to the force the fluid really exerts (module docstring), dv/dt = (accx, accy)."""
    return (fx + m_a * (gx - accx)) * vx + (fy + m_a * (gy - accy)) * vy


def stokes_number(m_star: float, speed: float, r_star: float, viscosity: float) -> float:
    """Impact Stokes number St = m* v / (6 pi mu R*^2) (inf in an inviscid fluid)."""
    if viscosity <= 0.0:
        return math.inf
    return m_star * speed / (6.0 * math.pi * viscosity * r_star * r_star)


def lubricated_restitution(e_dry: float, stokes: float) -> float:
    """e_wet = e_dry (1 - St_c / St), at least :data:`MIN_WET_RESTITUTION` (module docstring)."""
    if stokes <= CRITICAL_STOKES:
        return MIN_WET_RESTITUTION
    e = e_dry * (1.0 - CRITICAL_STOKES / stokes)
    return e if e > MIN_WET_RESTITUTION else MIN_WET_RESTITUTION


def relaxation_time(mass: float, radius: float, density: float, viscosity: float, speed: float, law: int) -> float:
    """The time [s] in which drag changes a ball's velocity: (m + m_a) / (d|F_d| / d|w|) at the
    relative ``speed`` [m/s] and at rest, whichever is shorter (inf in a vacuum). An explicit step
    must stay well below it."""
    inertial = mass + added_mass(radius, density)
    rate = 0.0
    for s in (0.0, speed):
        re = reynolds_number(s, radius, density, viscosity)
        if law == NEWTON or (law == SCHILLER_NAUMANN and re > SCHILLER_NAUMANN_LIMIT):
            k = density * NEWTON_DRAG_COEFFICIENT * math.pi * radius * radius * s  # d/ds of 0.5 rho C_d A s^2
        elif law == STOKES or re == 0.0:
            k = 6.0 * math.pi * viscosity * radius
        else:
            k = 6.0 * math.pi * viscosity * radius * (1.0 + 1.687 * 0.15 * re ** 0.687)
        rate = max(rate, k)
    return inertial / rate if rate > 0.0 else math.inf


def terminal_velocity(radius: float, ball_density: float, density: float, viscosity: float, g: float,
                      law: int) -> float:
    """Settling speed [m/s] of a sphere in a fluid at rest, where its buoyant weight
    (rho_p - rho_f) V g balances the drag of ``law``: the analytic reference of the tests (Stokes:
    2 (rho_p - rho_f) g r^2 / (9 mu); otherwise the root, by bisection to 1e-12 relative)."""
    weight = (ball_density - density) * 4.0 / 3.0 * math.pi * radius ** 3 * abs(g)
    if weight == 0.0:
        return 0.0
    if law == STOKES:
        return weight / (6.0 * math.pi * viscosity * radius)
    lo, hi = 0.0, 1.0
    while drag_force(hi, 0.0, radius, density, viscosity, law)[0] < abs(weight):
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if drag_force(mid, 0.0, radius, density, viscosity, law)[0] < abs(weight):
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return math.copysign(0.5 * (lo + hi), weight)


def chamber_acceleration(motion, t):
    """The chamber's angular acceleration [rad/s^2] and its centre's acceleration (x, y) [m/s^2] at
    times t (n,) [s]: central differences (step 1e-6 s, error ~1e-12 relative for the smooth
    motions of :mod:`drumsim.motion`) of its analytic velocities, for a fluid turning with it."""
    import numpy as np

    t = np.asarray(t, float)
    h = 1e-6
    al = (np.asarray(motion.angular_velocity(t + h), float) - np.asarray(motion.angular_velocity(t - h), float)) / (2 * h)
    acc = (np.atleast_2d(motion.velocity(t + h)) - np.atleast_2d(motion.velocity(t - h))) / (2 * h)
    return al + 0.0 * t, acc[:, 0].copy(), acc[:, 1].copy()
