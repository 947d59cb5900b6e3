"""Electrostatic forces, the paper's eq. (4): P_e,ij = F3(distance, epsilon of the medium, q_i, q_j),
and, beyond the paper, charging by contact.

Balls carry charges q [C] (``Scene.electrostatic``: per species, or per ball in
``[[initial.balls]]``), uniformly on their surfaces, so that outside a ball they act as a point
charge at its centre. In a fluid of relative permittivity eps_r (``Scene.fluid``; a vacuum, eps_r =
1, if the scene has none)::

    F_ij = k q_i q_j (x_i - x_j) / |x_i - x_j|^3,   k = 1 / (4 pi eps_0 eps_r)     (Coulomb)
    U_ij = k q_i q_j / |x_i - x_j|

eps_0 = 8.8541878128e-12 F/m (CODATA 2018). The balls of the slice interact as the spheres they
are; charges in other slices along a long drum's axis are not part of the model (a slice holds one
layer of balls).

**Two paths.** ``cutoff`` absent: every pair, the exact sum (O(N^2) a step; the reference).
``cutoff = r_c`` [m]: only pairs closer than r_c, found from a cell list rebuilt every step (O(N)).
What the cut-off leaves out is the force of every charge beyond r_c; for balls no closer than
touching (at most n_max = 1 / (2 sqrt(3) r_min^2) centres per m^2, hexagonal packing of disks) in a
chamber whose largest distance is L, on ball i::

    |F_i(exact) - F_i(cutoff)| <= 2 pi k |q_i| q_max n_max ln(L / r_c)        (:func:`cutoff_error_bound`)

reached only when every far charge pulls the same way: a bed of like charges (whose far field does
not cancel; the cut-off then misses a share that shrinks only as ln(L / r_c)); in a mixed bed the
far charges mostly cancel. A truncated force also jumps at r_c, so a pair crossing it changes the
energy by k q_i q_j / r_c. Use the cut-off for large beds of mixed or small charges, the exact path
for net-charged beds and for energy studies.

**External field and charged surfaces.** A uniform field E_0 [V/m] (lab frame) adds q E_0. A flat
wall (a strip seen edge-on, infinitely long along the drum's axis) with surface charge sigma
[C/m^2] from A to B, at a point p at distance v from its line and u along it (u from A, length
L, t = (B - A)/L, n = t turned +90 deg)::

    E = 2 k sigma [ 1/2 ln(r_A^2 / r_B^2) t + theta n ],  theta = atan2(v L, u^2 - u L + v^2)

theta the angle the strip subtends at p (+-pi on the strip: the plane's sigma / (2 eps)). A round
obstacle of radius R with sigma is a line charge lambda = 2 pi R sigma: E = 2 k lambda (p - c) /
|p - c|^2 outside it. A uniformly charged round drum wall has no field inside (Gauss's law), so a
circular chamber's wall takes no charge here.

**Contact charging** (optional, ``[electrostatic.charging]``): the condenser model (Matsusaka,
Ghadiri & Masuda, J. Phys. D 33, 2311 (2000); review: Matsusaka, Maruyama, Matsuyama & Ghadiri,
Chem. Eng. Sci. 65, 5781 (2010), sec. 3). Two surfaces in contact form a condenser of capacitance
C = eps_0 eps_r S / z_0 over their contact area S and gap z_0 (~0.4 nm); charge flows until the
contact potential difference is balanced by the field the charges already there put across the gap::

    dq_i = eta C (V_c - V_e),  V_c = phi_j - phi_i,  V_e = U_i - U_j,  U_i = k z_0 q_i / r_i^2

per impact: phi [V] each material's contact potential (work function / e: the material of higher
phi charges negatively), U_i = sigma_i z_0 / (eps_0 eps_r) the potential across the gap of ball i's
surface charge sigma_i = q_i / (4 pi r_i^2) (a grounded wall: U = 0, its charge leaks to ground),
eta <= 1 the charging efficiency, and S = pi R* delta_max the Hertz contact area at the impact's
largest overlap (:func:`drumsim.effects.contact.hertz_max_overlap` at its closing speed). Against
the wall a ball would charge up to q = V_c r^2 / (k z_0); long before that (for V_c above ~1 mV in
air) its surface field reaches the breakdown field E_b (3e6 V/m in air), and the charge beyond
q_sat = r^2 E_b / k is lost to the gas: each ball's charge is held within +-q_sat.
"""
from __future__ import annotations

import math

VACUUM_PERMITTIVITY = 8.8541878128e-12  # F/m, CODATA 2018
AIR_BREAKDOWN_FIELD = 3.0e6  # V/m, dry air at 1 atm over gaps of ~1 cm (Paschen; Meek & Craggs 1978)
CONTACT_GAP = 4.0e-10  # m, the condenser model's gap z_0 (Matsusaka et al. 2010)


def coulomb_constant(relative_permittivity: float) -> float:
    """k = 1 / (4 pi eps_0 eps_r) [N m^2 / C^2]."""
    return 1.0 / (4.0 * math.pi * VACUUM_PERMITTIVITY * relative_permittivity)


def coulomb_force(dx: float, dy: float, qi: float, qj: float, k: float):
    """Force (F_x, F_y) [N] on charge q_i [C] at x_i from q_j at x_j, (dx, dy) = x_i - x_j [m]."""
    r2 = dx * dx + dy * dy
    c = k * qi * qj / (r2 * math.sqrt(r2))
    return c * dx, c * dy


def coulomb_energy(distance: float, qi: float, qj: float, k: float) -> float:
    """U = k q_i q_j / r [J]."""
    return k * qi * qj / distance


def strip_field(px: float, py: float, ax: float, ay: float, bx: float, by: float, sigma: float, k: float):
    """Field (E_x, E_y) [V/m] at (px, py) of the flat wall from A to B with surface charge
    ``sigma`` [C/m^2] (module docstring)."""
    ex, ey = bx - ax, by - ay
    length = math.sqrt(ex * ex + ey * ey)
    tx, ty = ex / length, ey / length
    rx, ry = px - ax, py - ay
    u = rx * tx + ry * ty
    v = -rx * ty + ry * tx
    ra2 = u * u + v * v
    rb2 = (u - length) ** 2 + v * v
    et = k * sigma * math.log(ra2 / rb2)
    en = 2.0 * k * sigma * math.atan2(v * length, u * u - u * length + v * v)
    return et * tx - en * ty, et * ty + en * tx


def line_charge_field(px: float, py: float, cx: float, cy: float, lam: float, k: float):
    """Field (E_x, E_y) [V/m] at (px, py) of a line charge ``lam`` [C/m] through (cx, cy)
    (a charged round obstacle, outside it)."""
    dx, dy = px - cx, py - cy
    c = 2.0 * k * lam / (dx * dx + dy * dy)
    return c * dx, c * dy


def saturation_charge(radius: float, k: float, breakdown_field: float) -> float:
    """q_sat = r^2 E_b / k [C]: the charge at which a ball's surface field reaches E_b [V/m]."""
    return radius * radius * breakdown_field / k


def gap_potential(charge: float, radius: float, gap: float, k: float) -> float:
    """U = k z_0 q / r^2 [V]: the potential across the contact gap z_0 [m] of a ball's own surface
    charge (sigma z_0 / eps, sigma = q / (4 pi r^2))."""
    return k * gap * charge / (radius * radius)


def condenser_transfer(area: float, gap: float, relative_permittivity: float, efficiency: float,
                       contact_potential: float, gap_potential_difference: float) -> float:
    """Charge dq_i [C] ball i gains in one contact: eta eps_0 eps_r S / z_0 (V_c - V_e) (module
    docstring), ``area`` S [m^2], ``gap`` z_0 [m], V_c and V_e = U_i - U_j [V]."""
    return (efficiency * VACUUM_PERMITTIVITY * relative_permittivity * area / gap
            * (contact_potential - gap_potential_difference))


def cutoff_error_bound(charge: float, max_charge: float, min_radius: float, extent: float, cutoff: float,
                       k: float) -> float:
    """Upper bound [N] on the force the cut-off path leaves out on a ball of ``charge`` [C] among
    balls of at most ``max_charge`` [C] and no smaller than ``min_radius`` [m], in a chamber whose
    largest distance is ``extent`` [m] (module docstring); 0 if the cut-off reaches across it."""
    if cutoff >= extent:
        return 0.0
    n_max = 1.0 / (2.0 * math.sqrt(3.0) * min_radius * min_radius)
    return 2.0 * math.pi * k * abs(charge) * max_charge * n_max * math.log(extent / cutoff)


def expected_speed(positions, radii, masses, charges, k: float, field, reach: float) -> float:
    """A speed [m/s] electrostatic forces can give a ball, for choosing time steps: from the
    energy of its pairs at the start, k |q_i q_j| / d_ij summed over j, plus the largest pair
    energy at touching (an attraction can close the gap), plus |q_i E_0| across ``reach`` [m];
    the largest over balls, sqrt(2 U / m). positions (N, 2) [m], radii, masses, charges (N,)."""
    import numpy as np

    q = np.abs(np.asarray(charges, float))
    if len(q) == 0 or not (q.max() > 0.0):
        return 0.0
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    u = q * math.hypot(*field) * reach
    for a in range(0, len(q), 512):  # rows in blocks: N x N at once would not fit for large beds
        b = min(a + 512, len(q))
        d = np.hypot(x[a:b, None, 0] - x[None, :, 0], x[a:b, None, 1] - x[None, :, 1])
        touch = r[a:b, None] + r[None, :]
        own = np.arange(a, b)
        d[own - a, own] = np.inf
        touch[own - a, own] = np.inf
        pair = k * q[a:b, None] * q[None, :]
        u[a:b] += (pair / np.maximum(d, touch)).sum(axis=1) + (pair / touch).max(axis=1)
    return float(np.sqrt(2.0 * u / np.asarray(masses, float)).max())
