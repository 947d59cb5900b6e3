"""Magnetic forces ("likewise", after the paper's eq. (4)): magnetisable balls in an external field
with a gradient, and the forces between the dipoles the field induces in them.

A ball of radius r [m] and (apparent) susceptibility chi in a field B [T] takes the moment
m = V chi B / mu_0 = kappa B [A m^2], V = 4/3 pi r^3, and feels (Jackson, *Classical
Electrodynamics*, 3rd ed. (1999), sec. 5.7; for a linear induced moment)::

    F = (V chi / mu_0) (B . grad) B = kappa G B,   G_ab = dB_a / dx_b   [T/m]

mu_0 = 1.25663706212e-6 N/A^2 (CODATA 2018). ``chi`` is the ball's apparent susceptibility: a
sphere of a material of susceptibility chi_m is demagnetised by its own field and takes
chi = 3 chi_m / (chi_m + 3) (:func:`sphere_susceptibility`; at most 3, which soft-iron and steel
balls reach; chi ~ chi_m for weak materials). Saturation of the material (mu_0 M ~ 2 T for steel,
M = chi B / mu_0) is not modelled.

**The external field** (``Scene.magnetic``) is the sum, in its own frame, of a uniform field B_0,
a uniform gradient G_0 (B = B_0 + G_0 p: curl- and divergence-free in the plane, so
G_0 = [[a, b], [b, -a]]), and line magnets: bars along the drum's axis, magnetised across it with
moment m_l [A m] per metre of length (a bar of remanence B_r and cross-section A: m_l = B_r A / mu_0),
whose field at p from the bar is (a 2D dipole, Jackson sec. 5.8 in two dimensions)::

    B = (mu_0 / (2 pi)) [2 (m_l . p) p / |p|^4 - m_l / |p|^2]

The field's frame is the lab, or the chamber's body frame (it turns with the chamber: magnets on the
drum), and turns at ``omega`` about that frame's origin on top (a rotating magnet, as in magnetic
finishing).

**Induced dipoles** (``dipoles = true``): each ball's moment, from the external field alone (first
order in chi: the field of a touching neighbour adds up to a quarter of B at chi = 3, which is left
out), acts on every other ball within ``cutoff`` [m] as a point dipole (Jackson eq. 5.56)::

    F_ij = 3 mu_0 / (4 pi r^5) [(m_i . r) m_j + (m_j . r) m_i + (m_i . m_j) r - 5 (m_i . r)(m_j . r) r / r^2]

with r = x_i - x_j: along the field two balls attract (-6 mu_0 m^2 / (4 pi r^4)), side by side
they repel (+3 mu_0 m^2 / (4 pi r^4)). The force falls as r^-4, so a cut-off misses on ball i at most
(:func:`dipole_cutoff_error_bound`, balls no denser than hexagonal packing)::

    3 mu_0 m_max^2 n_max / (2 r_c^2),   n_max = 1 / (2 sqrt(3) r_min^2)

which is 3.6 (d / r_c)^2 of the force of one touching neighbour along the field (d = 2 r): 23 % at
r_c = 4 d, and far less in practice, since the neighbours' forces point many ways.
"""
from __future__ import annotations

import math

VACUUM_PERMEABILITY = 1.25663706212e-6  # N/A^2, CODATA 2018
MAX_SPHERE_SUSCEPTIBILITY = 3.0  # 3 chi_m / (chi_m + 3) -> 3 as chi_m -> inf


def sphere_susceptibility(material_susceptibility: float) -> float:
    """Apparent susceptibility of a sphere of a material of susceptibility chi_m: 3 chi_m / (chi_m + 3)."""
    return 3.0 * material_susceptibility / (material_susceptibility + 3.0)


def moment_coefficient(radius: float, susceptibility: float) -> float:
    """kappa = V chi / mu_0 [A m^2 / T]: the moment a ball of ``radius`` [m] takes per tesla."""
    return 4.0 / 3.0 * math.pi * radius ** 3 * susceptibility / VACUUM_PERMEABILITY


def line_magnet_field(px: float, py: float, mx: float, my: float):
    """Field (B_x, B_y) [T] and gradient (G_xx, G_xy, G_yy) [T/m] at (px, py) [m] of a line magnet
    at the origin with moment (mx, my) [A m] per metre of length (module docstring)."""
    r2 = px * px + py * py
    mp = mx * px + my * py
    c = VACUUM_PERMEABILITY / (2.0 * math.pi)
    inv2 = 1.0 / r2
    inv4 = inv2 * inv2
    bx = c * (2.0 * mp * px * inv4 - mx * inv2)
    by = c * (2.0 * mp * py * inv4 - my * inv2)
    # d_b B_a = c [2 (m_b p_a + (m.p) delta_ab + m_a p_b) / r^4 - 8 (m.p) p_a p_b / r^6]
    inv6 = inv4 * inv2
    gxx = c * (2.0 * (2.0 * mx * px + mp) * inv4 - 8.0 * mp * px * px * inv6)
    gxy = c * (2.0 * (my * px + mx * py) * inv4 - 8.0 * mp * px * py * inv6)
    gyy = c * (2.0 * (2.0 * my * py + mp) * inv4 - 8.0 * mp * py * py * inv6)
    return bx, by, gxx, gxy, gyy


def gradient_force(kappa: float, bx: float, by: float, gxx: float, gxy: float, gyy: float):
    """F = kappa G B [N] (G symmetric: the field is curl-free)."""
    return kappa * (gxx * bx + gxy * by), kappa * (gxy * bx + gyy * by)


def dipole_force(dx: float, dy: float, mix: float, miy: float, mjx: float, mjy: float):
    """Force (F_x, F_y) [N] on the point dipole m_i [A m^2] at x_i from m_j at x_j, (dx, dy) =
    x_i - x_j [m], both moments in the plane (module docstring)."""
    r2 = dx * dx + dy * dy
    mi_r = mix * dx + miy * dy
    mj_r = mjx * dx + mjy * dy
    mm = mix * mjx + miy * mjy
    c = 3.0 * VACUUM_PERMEABILITY / (4.0 * math.pi * r2 * r2 * math.sqrt(r2))
    s = mm - 5.0 * mi_r * mj_r / r2
    return c * (mi_r * mjx + mj_r * mix + s * dx), c * (mi_r * mjy + mj_r * miy + s * dy)


def dipole_energy(dx: float, dy: float, mix: float, miy: float, mjx: float, mjy: float) -> float:
    """U = mu_0 / (4 pi r^3) [m_i . m_j - 3 (m_i . r^)(m_j . r^)] [J] of two fixed dipoles."""
    r2 = dx * dx + dy * dy
    return VACUUM_PERMEABILITY / (4.0 * math.pi * r2 * math.sqrt(r2)) * (
        mix * mjx + miy * mjy - 3.0 * (mix * dx + miy * dy) * (mjx * dx + mjy * dy) / r2)


def dipole_cutoff_error_bound(max_moment: float, min_radius: float, cutoff: float) -> float:
    """Upper bound [N] on the dipole force a cut-off of ``cutoff`` [m] leaves out on a ball, among
    moments of at most ``max_moment`` [A m^2] on balls no smaller than ``min_radius`` [m]."""
    n_max = 1.0 / (2.0 * math.sqrt(3.0) * min_radius * min_radius)
    return 1.5 * VACUUM_PERMEABILITY * max_moment ** 2 * n_max / (cutoff * cutoff)
