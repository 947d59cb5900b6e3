"""Compiled force terms of the effects beyond contact: drag, electrostatic, magnetic.

Both backends call these: the Hertz kernel between its body forces and its contacts, the pymunk
adapter before each pymunk step (its forces set on the bodies). The laws are the plain functions
of :mod:`drumsim.effects` (drag, electrostatic, magnetic), compiled once in
:mod:`drumsim.backends.compiled`; this module only loops over balls and pairs.

Each term adds its forces [N] and torques [N m] to ``b.acc`` and ``b.alpha`` of a
:class:`~drumsim.backends.hertz_kernels.Balls` (the Hertz kernel sums forces there before it
divides by the masses), evaluated with the velocities ``v`` (N, 2) and spins ``w`` (N,) given,
the chamber at ``pose`` (:class:`~drumsim.backends.hertz_kernels.Pose`), and adds its power times
``dt`` to its tuple's ``work`` (1,) [J]: the cumulative work of the effect on the balls, which
closes the energy books (``Frame.effect_work``). Every per-ball loop writes only its own ball
(a pair force is computed from both ends, which costs twice the pair evaluations of a half list
but leaves no scatter), so that ``range`` can become ``prange``.

Per-ball data of the effects, carried with the balls (a renumbering of the balls must permute
them with ``Balls``): ``Electric.q`` (N,) charges [C], ``Magnetic.chi`` (N,) susceptibilities.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .compiled import (added_mass, body_from_lab, condenser_transfer, coulomb_force, dipole_force, displaced_mass,
                       drag_force, effective_radius, fluid_force_power, fluid_motion, gap_potential, gradient_force,
                       hertz_max_overlap, hertz_stiffness, jit, lab_from_body, line_charge_field, line_magnet_field,
                       moment_coefficient, rotational_drag_torque, saturation_charge, strip_field, surface_contact)

#: the fluid: density rho [kg/m^3], viscosity mu [Pa s], drag ``law`` (code of
#: drumsim.effects.drag.DRAG_LAWS), ``moving`` (turns with the chamber), ``rotational`` (drag on
#: spin), ``added`` (added mass: the balls' m is then the inertial m + m_a), gravity (gx, gy) [m/s^2]
#: as the step applies it, ``work`` (1,) [J]
Drag = namedtuple("Drag", "rho mu law moving rotational added gx gy work")
#: charges ``q`` (N,) [C], Coulomb constant ``k`` [N m^2/C^2], uniform field (ex, ey) [V/m] (lab),
#: ``cutoff`` [m] (<= 0: every pair), charged surfaces ``charged`` (S,) ids with densities
#: ``sigma`` (S,) [C/m^2] and the geometry ``seg``, ``conc``, ``conv`` (body frame, as in
#: compiled.py); contact charging ``charging`` (bool), ``phi`` (M,) contact potentials [V],
#: ``estar`` (M, M) [Pa], ``surf_mat``, ``gap`` [m], ``eff``, ``e_b`` [V/m], ``eps_r``; ``work`` (1,) [J]
Electric = namedtuple("Electric", "q k ex ey cutoff charged sigma seg conc conv charging phi estar surf_mat gap eff "
                                  "e_b eps_r work")
#: susceptibilities ``chi`` (N,), the field in its frame: ``b0`` (2,) [T], ``g0`` (2, 2) [T/m],
#: ``magnets`` (K, 4) x, y [m], m_x, m_y [A m]; ``in_chamber`` (the frame turns with the chamber),
#: ``omega`` [rad/s], ``phase`` [rad]; ``dipoles`` (bool), ``cutoff`` [m]; scratch ``mom`` (N, 2)
#: [A m^2]; ``work`` (1,) [J]
Magnetic = namedtuple("Magnetic", "chi b0 g0 magnets in_chamber omega phase dipoles cutoff mom work")


# --- drag ----------------------------------------------------------------------------------------


@jit
def drag_forces(b, v, w, pose, drag, dt):
    """Drag, buoyancy and the fluid's pressure gradient (+ the added mass's weight correction),
    rotational drag: :mod:`drumsim.effects.drag`."""
    x, r, acc, alpha = b.x, b.r, b.acc, b.alpha
    rho, mu, law, moving, added = drag.rho, drag.mu, drag.law, drag.moving, drag.added
    gx, gy = drag.gx, drag.gy
    spin_f = pose.om if moving else 0.0
    p = 0.0
    for i in range(x.shape[0]):
        m_fluid = displaced_mass(r[i], rho)
        if added:
            m_fluid += added_mass(r[i], rho)
        ux, uy, dux, duy = fluid_motion(x[i, 0], x[i, 1], moving, pose.ox, pose.oy, pose.vx, pose.vy, pose.om,
                                        pose.al, pose.ax, pose.ay)
        fx, fy = drag_force(ux - v[i, 0], uy - v[i, 1], r[i], rho, mu, law)
        fx += m_fluid * (dux - gx)
        fy += m_fluid * (duy - gy)
        acc[i, 0] += fx
        acc[i, 1] += fy
        p += fx * v[i, 0] + fy * v[i, 1]
        if drag.rotational:
            t = rotational_drag_torque(w[i] - spin_f, r[i], rho, mu)
            alpha[i] += t
            p += t * w[i]
    drag.work[0] += p * dt


# --- cell lists for the pair forces with a cut-off -----------------------------------------------


@jit
def cell_list(x, cutoff):
    """Balls binned in square cells of side >= ``cutoff`` / 2 [m] over their bounding box
    (counting sort): every pair closer than ``cutoff`` is found in the cells within ``reach`` of
    each other (5 x 5 cells, 6.25 cutoff^2 to search where cells of the cut-off's side need 9).
    Returns (order, starts, x0, y0, side, ncx, ncy, reach): ``order`` (N,) ball indices cell by
    cell, ``starts`` (ncx ncy + 1,) each cell's first row, the box's corner [m], the side [m], the
    cell counts along x and y, and the reach in cells. The side grows if the box would need more
    than 4 N + 64 cells (balls far apart)."""
    cell = 0.5 * cutoff
    n = x.shape[0]
    x0, y0, x1, y1 = (np.inf, np.inf, -np.inf, -np.inf) if n else (0.0, 0.0, 0.0, 0.0)
    for i in range(n):
        x0, y0 = min(x0, x[i, 0]), min(y0, x[i, 1])
        x1, y1 = max(x1, x[i, 0]), max(y1, x[i, 1])
    side = cell
    limit = 4 * n + 64
    while (int((x1 - x0) / side) + 1) * (int((y1 - y0) / side) + 1) > limit:
        side *= 2.0
    ncx, ncy = int((x1 - x0) / side) + 1, int((y1 - y0) / side) + 1
    starts = np.zeros(ncx * ncy + 1, np.int64)
    order = np.empty(n, np.int64)
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = min(int((x[i, 1] - y0) / side), ncy - 1) * ncx + min(int((x[i, 0] - x0) / side), ncx - 1)
        starts[key[i] + 1] += 1
    for c in range(ncx * ncy):
        starts[c + 1] += starts[c]
    fill = starts[:-1].copy()
    for i in range(n):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    return order, starts, x0, y0, side, ncx, ncy, int(math.ceil(cutoff / side))


@jit
def cell_pair_sum(i, x, grid, cutoff, coulomb, q, k, mom):
    """The pair force [N] on ball i of the balls closer than ``cutoff`` [m], found in the cell list
    ``grid`` (:func:`cell_list`): Coulomb's, of the charges ``q`` (N,) [C] with the constant ``k``,
    with ``coulomb``; else the induced dipoles', of the moments ``mom`` (N, 2) [A m^2]."""
    order, starts, x0, y0, side, ncx, ncy, reach = grid
    rc2 = cutoff * cutoff
    fx = fy = 0.0
    cx = min(int((x[i, 0] - x0) / side), ncx - 1)
    cy = min(int((x[i, 1] - y0) / side), ncy - 1)
    for gy in range(max(cy - reach, 0), min(cy + reach + 1, ncy)):
        for gx in range(max(cx - reach, 0), min(cx + reach + 1, ncx)):
            c = gy * ncx + gx
            for t in range(starts[c], starts[c + 1]):
                j = order[t]
                dx, dy = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
                if j == i or dx * dx + dy * dy >= rc2:
                    continue
                if coulomb:
                    ax, ay = coulomb_force(dx, dy, q[i], q[j], k)
                else:
                    ax, ay = dipole_force(dx, dy, mom[i, 0], mom[i, 1], mom[j, 0], mom[j, 1])
                fx += ax
                fy += ay
    return fx, fy


# --- electrostatic -------------------------------------------------------------------------------


@jit
def _surface_field(bx, by, el):
    """Field (body frame) [V/m] of the charged surfaces at the body-frame point (bx, by)."""
    ex = ey = 0.0
    ns, nc = el.seg.shape[0], el.conc.shape[0]
    for q in range(el.charged.shape[0]):
        s = el.charged[q]
        if s < ns:
            fx, fy = strip_field(bx, by, el.seg[s, 0], el.seg[s, 1], el.seg[s, 2], el.seg[s, 3], el.sigma[q], el.k)
        elif s >= ns + nc:
            c = s - ns - nc
            rad = el.conv[c, 2]
            fx, fy = line_charge_field(bx, by, el.conv[c, 0], el.conv[c, 1], 2.0 * math.pi * rad * el.sigma[q], el.k)
        else:  # a round drum wall: no field inside (never listed)
            fx = fy = 0.0
        ex += fx
        ey += fy
    return ex, ey


@jit
def electric_forces(b, v, pose, el, dt):
    """Coulomb forces between the balls (every pair, or those within ``el.cutoff``), the uniform
    field and the charged surfaces: :mod:`drumsim.effects.electrostatic`."""
    x, acc, q, k = b.x, b.acc, el.q, el.k
    n = x.shape[0]
    p = 0.0
    cells = el.cutoff > 0.0
    grid = (cell_list(x, el.cutoff) if cells
            else (np.empty(0, np.int64), np.zeros(1, np.int64), 0.0, 0.0, 1.0, 0, 0, 0))  # exact: no cells
    no_moments = np.empty((0, 2))
    for i in range(n):
        fx = fy = 0.0
        if q[i] != 0.0:
            if cells:
                fx, fy = cell_pair_sum(i, x, grid, el.cutoff, True, q, k, no_moments)
            else:
                for j in range(n):
                    if j != i:
                        ax, ay = coulomb_force(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], q[i], q[j], k)
                        fx += ax
                        fy += ay
            fx += q[i] * el.ex
            fy += q[i] * el.ey
            if el.charged.shape[0]:
                bx, by = body_from_lab(x[i, 0], x[i, 1], pose.c, pose.s, pose.ox, pose.oy)
                ebx, eby = _surface_field(bx, by, el)
                sx, sy = lab_from_body(ebx, eby, pose.c, pose.s)
                fx += q[i] * sx
                fy += q[i] * sy
        acc[i, 0] += fx
        acc[i, 1] += fy
        p += fx * v[i, 0] + fy * v[i, 1]
    el.work[0] += p * dt


@jit
def charge_contacts(imp, first, last, b, pose, el):
    """Contact charging (condenser model) for the contacts begun in impact rows
    ``imp[first:last]`` (t, i, j, kind, closing speed [m/s], x, y; kind 0 ball-ball, else j is a
    surface id): charge exchanged once per impact, each ball held within its saturation charge."""
    x, r, m, mat, q, k = b.x, b.r, b.m, b.mat, el.q, el.k
    for row in range(first, min(last, imp.shape[0])):
        i, j, kind, speed = int(imp[row, 1]), int(imp[row, 2]), int(imp[row, 3]), imp[row, 4]
        if speed <= 0.0:
            continue
        if kind == 0:
            a, c = mat[i], mat[j]
            rstar = effective_radius(r[i], 1.0 / r[j])
            mstar = m[i] * m[j] / (m[i] + m[j])
            other = gap_potential(q[j], r[j], el.gap, k)
        else:
            a, c = mat[i], el.surf_mat[j]
            bx, by = body_from_lab(x[i, 0], x[i, 1], pose.c, pose.s, pose.ox, pose.oy)
            rstar = effective_radius(r[i], surface_contact(bx, by, j, el.seg, el.conc, el.conv)[3])
            mstar = m[i]
            other = 0.0  # a grounded wall
        delta = hertz_max_overlap(mstar, hertz_stiffness(el.estar[a, c], rstar), speed)
        dq = condenser_transfer(math.pi * rstar * delta, el.gap, el.eps_r, el.eff, el.phi[c] - el.phi[a],
                                gap_potential(q[i], r[i], el.gap, k) - other)
        q[i] = _saturated(q[i] + dq, saturation_charge(r[i], k, el.e_b))
        if kind == 0:
            q[j] = _saturated(q[j] - dq, saturation_charge(r[j], k, el.e_b))


@jit
def _saturated(q, q_sat):
    return max(-q_sat, min(q_sat, q))


# --- magnetic ------------------------------------------------------------------------------------


@jit
def magnetic_forces(t, b, v, pose, mag, dt):
    """Forces of the external field's gradient on the balls' induced moments (stored in
    ``mag.mom``), and, with ``mag.dipoles``, the induced dipoles' forces on each other within
    ``mag.cutoff``: :mod:`drumsim.effects.magnetic`."""
    x, r, acc, chi, mom = b.x, b.r, b.acc, mag.chi, mag.mom
    n = x.shape[0]
    # the field's frame: the lab's or the chamber's, turned by phase + omega t
    turn = mag.phase + mag.omega * t
    ct, st = math.cos(turn), math.sin(turn)
    if mag.in_chamber:
        cf, sf, ox, oy = pose.c * ct - pose.s * st, pose.s * ct + pose.c * st, pose.ox, pose.oy
    else:
        cf, sf, ox, oy = ct, st, 0.0, 0.0
    b0, g0, magnets = mag.b0, mag.g0, mag.magnets
    p = 0.0
    for i in range(n):
        if chi[i] == 0.0:
            mom[i, 0] = mom[i, 1] = 0.0
            continue
        px, py = body_from_lab(x[i, 0], x[i, 1], cf, sf, ox, oy)
        bx = b0[0] + g0[0, 0] * px + g0[0, 1] * py
        by = b0[1] + g0[1, 0] * px + g0[1, 1] * py
        gxx, gxy, gyy = g0[0, 0], g0[0, 1], g0[1, 1]
        for s in range(magnets.shape[0]):
            mbx, mby, mgxx, mgxy, mgyy = line_magnet_field(px - magnets[s, 0], py - magnets[s, 1],
                                                           magnets[s, 2], magnets[s, 3])
            bx += mbx
            by += mby
            gxx += mgxx
            gxy += mgxy
            gyy += mgyy
        kappa = moment_coefficient(r[i], chi[i])
        fbx, fby = gradient_force(kappa, bx, by, gxx, gxy, gyy)
        fx, fy = lab_from_body(fbx, fby, cf, sf)
        mom[i, 0], mom[i, 1] = lab_from_body(kappa * bx, kappa * by, cf, sf)
        acc[i, 0] += fx
        acc[i, 1] += fy
        p += fx * v[i, 0] + fy * v[i, 1]
    if mag.dipoles:
        grid = cell_list(x, mag.cutoff)
        for i in range(n):
            if chi[i] == 0.0:
                continue
            fx, fy = cell_pair_sum(i, x, grid, mag.cutoff, False, chi, 0.0, mom)
            acc[i, 0] += fx
            acc[i, 1] += fy
            p += fx * v[i, 0] + fy * v[i, 1]
    mag.work[0] += p * dt


# --- the terms' data, from a scene -----------------------------------------------------------------


def build_terms(scene, balls, gravity, geometry):
    """(drag, elec, magn): the data of the scene's drag, electrostatic and magnetic terms, each None
    when the scene does not list the effect. ``balls``: the InitialBalls; ``gravity`` (2,) [m/s^2]
    as the step applies it; ``geometry``: the scene's ChamberGeometry."""
    from .. import fields
    from ..effects.drag import DRAG_LAWS
    from ..geometry import lifter_segments

    effects = set(scene.effects)
    n = balls.n
    gx, gy = float(gravity[0]), float(gravity[1])
    drag = elec = magn = None
    if "drag" in effects:
        f, d = scene.fluid, scene.drag
        drag = Drag(float(f.density), float(f.viscosity), DRAG_LAWS[d.law], f.moves_with == "chamber", d.rotational,
                    d.added_mass, gx, gy, np.zeros(1))
    if "electrostatic" in effects:
        es = scene.electrostatic
        ch = scene.chamber
        # surface ids of each group, in ChamberGeometry's order: polygon sides, lifters, walls,
        # the round wall, obstacles
        sides = ch.sides if ch.shape == "polygon" else 0
        lifters = len(lifter_segments(ch))
        walls = len(ch.walls)
        first_obstacle = len(geometry.segments) + len(geometry.concave)
        groups = {"chamber": range(sides), "lifters": range(sides, sides + lifters),
                  "walls": range(sides + lifters, sides + lifters + walls)}
        groups.update({o.name: [first_obstacle + k] for k, o in enumerate(ch.obstacles)})
        ids, sigma = [], []
        for name, value in es.surface_charges:
            if value != 0.0:
                ids += list(groups[name])
                sigma += [value] * len(groups[name])
        mats = scene.materials
        nm = len(mats)
        ch_ = es.charging
        phi = np.zeros(nm)
        if ch_ is not None:
            pot = dict(ch_.contact_potential)
            phi = np.array([pot.get(m.name, 0.0) for m in mats])
        estar = np.array([[scene.pair(a.name, b.name).effective_modulus for b in mats] for a in mats]).reshape(nm, nm)
        eps_r = scene.fluid.relative_permittivity if scene.fluid is not None else 1.0
        elec = Electric(fields.ball_charges(scene, balls.species).astype(float), fields.coulomb_constant(scene),
                        float(es.field[0]), float(es.field[1]), float(es.cutoff or 0.0),
                        np.array(ids, np.int64), np.array(sigma, float),
                        np.ascontiguousarray(geometry.segments, float).reshape(-1, 4),
                        np.ascontiguousarray(geometry.concave, float).reshape(-1, 3),
                        np.ascontiguousarray(geometry.convex, float).reshape(-1, 3),
                        ch_ is not None, phi, estar, geometry.material.astype(np.int64),
                        float(ch_.gap) if ch_ else 1.0, float(ch_.efficiency) if ch_ else 0.0,
                        float(ch_.saturation_field) if ch_ else 1.0, float(eps_r), np.zeros(1))
    if "magnetic" in effects:
        mg = scene.magnetic
        magnets = np.array([[*m.position, *m.moment] for m in mg.magnets], float).reshape(-1, 4)
        magn = Magnetic(fields.ball_susceptibilities(scene, balls.species).astype(float), np.array(mg.field, float),
                        np.array(mg.gradient, float), magnets, mg.frame == "chamber", float(mg.omega),
                        float(mg.phase), bool(mg.dipoles), float(fields.dipole_cutoff(scene)), np.zeros((n, 2)),
                        np.zeros(1))
    return drag, elec, magn


def added_masses(scene, radii):
    """(N,) added masses m_a [kg] of balls of ``radii`` (N,) [m]: 0 unless the scene's drag has them."""
    if "drag" not in scene.effects or not scene.drag.added_mass:
        return np.zeros(len(radii))
    return np.array([added_mass(float(r), scene.fluid.density) for r in radii])


def terms_meta(scene, balls, drag, elec, magn) -> dict:
    """What a run's meta says of its drag, electrostatic and magnetic terms: the model, the path,
    the cut-offs' stated error bounds, the charges at the end."""
    from ..effects.electrostatic import cutoff_error_bound
    from ..effects.magnetic import dipole_cutoff_error_bound

    out: dict = {}
    if drag is not None:
        d = scene.drag
        out["drag"] = {"fluid": scene.fluid.name, "moves_with": scene.fluid.moves_with, "law": d.law,
                       "added_mass": d.added_mass, "rotational": d.rotational, "lubrication": d.lubrication}
    if elec is not None:
        q = elec.q
        r_min = float(balls.radii.min()) if balls.n else 0.0
        extent = 2.0 * scene.chamber.radius if scene.chamber.shape != "open" else (
            float(np.ptp(balls.positions, axis=0).max()) + 2.0 * float(balls.radii.max()) if balls.n else 0.0)
        qmax = float(np.abs(q).max()) if len(q) else 0.0
        info = {"path": f"cut-off {elec.cutoff:g} m, cell list" if elec.cutoff > 0 else "exact, every pair",
                "coulomb_constant": elec.k,
                "charge": {"net": float(q.sum()), "mean_abs": float(np.abs(q).mean()) if len(q) else 0.0,
                           "max_abs": qmax}}
        if elec.cutoff > 0 and len(q):
            # the bound of drumsim.effects.electrostatic at the charges now (the largest over balls)
            info["cutoff_error_bound"] = cutoff_error_bound(qmax, qmax, r_min, extent, elec.cutoff, elec.k)
        if elec.charging:
            info["final_charges"] = q.tolist()
        out["electrostatic"] = info
    if magn is not None:
        info = {"frame": scene.magnetic.frame, "omega": magn.omega, "dipoles": magn.dipoles}
        if magn.dipoles and balls.n:
            b2 = float((magn.mom ** 2).sum(axis=1).max()) if len(magn.mom) else 0.0
            info["dipole_cutoff"] = magn.cutoff
            info["dipole_cutoff_error_bound"] = dipole_cutoff_error_bound(math.sqrt(b2), float(balls.radii.min()),
                                                                          magn.cutoff)
        out["magnetic"] = info
    return out


@jit
def step_work(force, torque, v0, v1, w1, m_a, gx, gy, h):
    """Work [J] over one step of length h [s] of forces (N, 2) [N] and torques (N,) [N m] held
    through it, on balls whose velocities and spins go from v0 (N, 3: vx, vy, w) to v1 (N, 2), w1
    (N,): with the step's mean velocities (the kinetic energy the forces gave), and the added
    mass's share m_a (g - dv/dt) . v (:func:`fluid_force_power`)."""
    p = 0.0
    for i in range(force.shape[0]):
        vx, vy = 0.5 * (v0[i, 0] + v1[i, 0]), 0.5 * (v0[i, 1] + v1[i, 1])
        p += fluid_force_power(force[i, 0], force[i, 1], m_a[i], gx, gy, (v1[i, 0] - v0[i, 0]) / h,
                               (v1[i, 1] - v0[i, 1]) / h, vx, vy)
        p += torque[i] * 0.5 * (v0[i, 2] + w1[i])
    return p * h
