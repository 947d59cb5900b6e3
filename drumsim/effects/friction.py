"""Tangential contact: a Mindlin spring with a Coulomb limit, with contact history.

Mindlin & Deresiewicz (1953) no-slip stiffness, as in LIGGGHTS / LAMMPS ``pair granular``
(``tangential mindlin``), Tsuji damping with the normal force's gamma::

    k_t = 8 G* sqrt(R* delta),   1/G* = (2 - nu_1)/G_1 + (2 - nu_2)/G_2
    c_t = gamma sqrt(2/3) sqrt(m* k_t)

written, as the normal force is, as a contact's constants times powers of its overlap:
k_t = K_t delta^(1/2), K_t = 8 G* sqrt(R*), and c_t = C_t delta^(1/4), C_t = gamma sqrt(2/3)
sqrt(m* K_t) (the same values to round-off), so that a listed pair keeps K_t and C_t and a step
reuses the normal force's roots of delta: three square roots a contact instead of five.

In the plane the tangent is one direction, t = (-n_y, n_x), so the history ``xi`` [m] of a contact
is one number: the elastic tangential displacement, started at 0 when the contact forms and
advanced by v_t dt each step.

**Which Coulomb limit.** The variant of LIGGGHTS-PUBLIC's ``tangential history`` model
(``tangential_model_history.h``), as recommended by Thornton, Cummins & Cleary, Powder Technol. 233,
30 (2013), who show that a tangential dashpot acting during gross sliding makes an oblique impact's
friction impulse depend on the damping::

    sticking  (k_t |xi| <= mu F_n):  F_t = -k_t xi - c_t v_t, clipped to |F_t| <= mu F_n
    sliding   (k_t |xi| >  mu F_n):  xi := sign(xi) mu F_n / k_t,  F_t = -k_t xi   (no dashpot)

The limit is tested on the *spring* alone, and on sliding the spring is set to hold exactly the
Coulomb force, so that sticking resumes from a spring that carries what the contact carried. The
one change from LIGGGHTS: a sticking spring's dashpot may not push the total past mu F_n (at first
touch of a strongly damped contact it would, several times over); it is clipped, and then the force
is mu F_n against v_t, which is Coulomb friction too. So |F_t| <= mu F_n always, and during gross
sliding F_t = mu F_n against the slip at every step, for any restitution.

LAMMPS ``pair granular`` and Luding (2008) instead cap spring + dashpot together and reset
xi = -(F_t + c_t v_t)/k_t: with a dashpot larger than mu F_n (any e below ~0.8 at first touch) that
loads the spring *against* the slip, and the friction force then points along the slip for part of
the contact (measured: friction impulse 0.82 mu J_n for aluminium at e = 0.5; issue 8).

**Energy.** The energy stored in the spring is (1/2) k_t xi^2 = F_s^2 / (2 k_t), F_s = -k_t xi the
elastic force actually applied: the spring never holds more than the force it applies, so its
energy is at most (mu F_n)^2 / (2 k_t), and what sliding and the dashpot take is dissipated.
(Mindlin's k_t grows with delta at fixed xi, so a sticking spring's energy changes by
(1/2) xi^2 dk_t without work; in gross sliding that term is a few per cent of the sliding loss.)
"""
from __future__ import annotations

import math


def effective_shear_modulus(g1: float, nu1: float, g2: float, nu2: float) -> float:
    """G* [Pa] of Mindlin's tangential stiffness; a rigid side (G = inf) adds no compliance."""
    compliance = (2.0 - nu1) / g1 + (2.0 - nu2) / g2
    return 1.0 / compliance if compliance > 0.0 else math.inf


def mindlin_coefficient(g_star: float, r_star: float) -> float:
    """K_t = 8 G* sqrt(R*) [N/m^1.5], the constant of :func:`mindlin_stiffness`."""
    return 8.0 * g_star * math.sqrt(r_star)


def mindlin_stiffness(coefficient: float, sqrt_delta: float) -> float:
    """k_t = K_t sqrt(delta) [N/m] = 8 G* sqrt(R* delta), K_t from :func:`mindlin_coefficient`,
    ``sqrt_delta`` = sqrt(delta) [m^0.5] (which the contact's normal force has too)."""
    return coefficient * sqrt_delta


def tangential_force(xi: float, v_t: float, k_t: float, c_t: float, mu: float, f_n: float):
    """Mindlin-Coulomb tangential force [N] and updated history [m] (see the module docstring).

    ``xi`` is the history after this step's increment (xi_old + v_t dt), ``v_t`` the tangential
    relative velocity [m/s], ``c_t`` the damping coefficient [kg/s], ``f_n`` >= 0 the normal force.
    Returns (F_t, xi): F_t along the tangent t, acting on the particle.
    """
    limit = mu * f_n
    spring = -k_t * xi
    if abs(spring) > limit:  # gross sliding: the spring holds the Coulomb force, no dashpot
        f = limit if spring > 0.0 else -limit
        return f, -f / k_t
    # a sticking spring whose dashpot would pass the limit is clipped to it (min/max, not branches:
    # which side of the limit the dashpot lands on changes from step to step)
    return min(max(spring - c_t * v_t, -limit), limit), xi


def tangential_damping_coefficient(gamma: float, m_star: float, coefficient: float) -> float:
    """C_t = gamma sqrt(2/3) sqrt(m* K_t) [kg s^-1 m^-0.25], the constant of :func:`tangential_damping`
    (K_t from :func:`mindlin_coefficient`)."""
    return gamma * math.sqrt(2.0 / 3.0) * math.sqrt(m_star * coefficient)


def tangential_damping(coefficient: float, quarter_delta: float) -> float:
    """c_t = C_t delta^(1/4) [kg/s] = gamma sqrt(2/3) sqrt(m* k_t): LIGGGHTS' 2 sqrt(5/6) beta
    sqrt(S_t m*) in our gamma; C_t from :func:`tangential_damping_coefficient`, ``quarter_delta``
    = delta^(1/4) [m^0.25]."""
    return coefficient * quarter_delta
