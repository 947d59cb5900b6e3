"""numba kernels of the Hertz backend: neighbour lists, contact forces, velocity-Verlet steps.

The physics is not written here: the kernels call the numba-compiled copies (in
:mod:`drumsim.backends.compiled`, shared with the pymunk backend) of the plain functions in
:mod:`drumsim.effects` (Hertz, Mindlin, rolling) and :mod:`drumsim.geometry` (distances to flat,
concave and convex surfaces, frame rotation, wall-point velocity, contact lever). This module only
arranges the loops.

State and parameters travel in named tuples of arrays (the on-disk cache keys on their types; each
kernel takes the fields it loops over into locals first, which measured faster than reading them
from the tuple inside the loop), N balls, M materials, P listed pairs, KW wall candidates per ball,
H history values per contact:

* :class:`Balls`: ``x`` (N, 2) [m], ``v`` (N, 2) [m/s], ``th`` (N,) [rad], ``w`` (N,) [rad/s],
  ``acc`` (N, 2) [m/s^2], ``alpha`` (N,) [rad/s^2], ``r`` [m], ``m`` [kg], ``inertia`` [kg m^2],
  ``mat`` (N,) material index;
* :class:`Normal` pair tables (M, M): ``estar`` E* [Pa], ``gamma`` (Tsuji damping, dimensionless);
  :class:`Friction`: ``gstar`` G* [Pa], ``mu``; rolling: ``mur`` (M, M);
* :class:`Pairs`: half neighbour list (Verlet list with a skin), pairs i < j in rows, ``start``
  (N + 1,), ``j`` (P,), per-pair history ``h`` (P, H) and ``on`` (P,) (in contact);
* :class:`Walls`: surfaces ``seg`` (S, 4), ``conc`` (C, 3), ``conv`` (K, 3) [m] (body frame, see
  :mod:`drumsim.backends.compiled`), ``surf_mat``, ``surf_class``; per ball the candidates ``n``
  (N,), ``s`` (N, KW) surface ids, history ``h`` (N KW, H) (row i KW + q), ``on`` (N, KW);
* :class:`Path`: the chamber at each step of a call, (n,) arrays: time ``t`` [s], ``ang`` [rad],
  centre ``offx``, ``offy`` [m], ``om`` [rad/s], centre velocity ``vx``, ``vy`` [m/s], angular
  acceleration ``al`` [rad/s^2], centre acceleration ``ax``, ``ay`` [m/s^2];
* the effects beyond contact (drag, electrostatic, magnetic): the tuples of
  :mod:`drumsim.backends.field_kernels`, whose per-ball arrays (charges ``Electric.q``,
  susceptibilities ``Magnetic.chi``) travel with the balls; :class:`Lubrication` for a contact
  damping that comes from the fluid.

History row of a contact: ``h[0]`` the tangential spring xi [m]; with contact-force recording also
``h[1]`` start time [s], ``h[2]`` peak normal force [N], ``h[3]`` normal impulse [N s],
``h[4]`` tangential impulse [N s] (along t = (-n_y, n_x), n from j into i); with a lubricated
restitution, last, the contact's Tsuji damping gamma, fixed at first touch from its Stokes number.

**Effects are compiled in or out.** Friction, rolling resistance, contact-force recording, the
lubricated restitution, drag, electrostatic and magnetic forces, contact itself (``normal``), and
the timing of the force terms (``clock``) are arguments that are either their data or ``None``; numba compiles one specialisation per
combination and removes every ``if x is not None`` branch of an absent effect before typing it (a
branch that survived would not compile: it reads fields of ``None``), so an effect that is off is
never evaluated nor branched on. Each specialisation is cached on disk (tests/test_hertz_kernels.py
checks that a fresh process compiles none again). New effects (body forces, pair forces) join the
same way: one more argument, data or ``None``, and one call in :func:`compute_forces`.

**What each term costs.** With ``clock`` (an int64 array of :data:`TIMING_SLOTS`), every
:data:`TIMING_STRIDE`-th step reads the process's CPU clock around each force term and the whole
step (~0.2 us a reading, so ~0.03 % of a step at N = 2000 over the stride), for the shares of step
time that ``result.meta['effect_cost']`` reports.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from . import part_kernels as _parts
from .compiled import jit as _jit
from .compiled import jit_inline as _jit_inline
from .compiled import (
    body_from_lab,
    contact_lever,
    cpu_clock_ns,
    damping_coefficient,
    effective_radius,
    hertz_elastic_energy,
    hertz_normal_force,
    hertz_stiffness,
    lab_from_body,
    mindlin_stiffness,
    record_impact,
    rigid_point_velocity,
    rolling_resistance_torque,
    stokes_number,
    lubricated_restitution,
    surface_contact,
    tangential_damping,
    tangential_force,
)
from .field_kernels import added_mass_work, charge_contacts, drag_forces, electric_forces, magnetic_forces

# status codes returned by run_steps
DONE, REBUILD_OVERFLOW, IMPACTS_FULL, WALLS_OVERFLOW, CONTACTS_FULL = 0, 1, 2, 3, 4

Balls = namedtuple("Balls", "x v th w acc alpha r m inertia mat")
Normal = namedtuple("Normal", "estar gamma")
Friction = namedtuple("Friction", "gstar mu")
Pairs = namedtuple("Pairs", "start j h on")
Walls = namedtuple("Walls", "seg conc conv surf_mat surf_class n s h on")
Path = namedtuple("Path", "t ang offx offy om vx vy al ax ay")
#: Verlet-list upkeep: skin [m], cells (bool: sorted bins, else all pairs), reference positions in
#: the lab and body frames (N, 2), body-frame positions now (N, 2), a spare Pairs to build into
Neighbours = namedtuple("Neighbours", "skin cells x_ref xb xb_ref spare")
#: what a step reports: impact rows ``imp`` (I, 7) and their count ``imp_n`` (1,); ``diag`` (3,):
#: [0] work by the chamber [J], [1] angular impulse on the chamber [N m s], [2] largest overlap /
#: radius; ``counters`` (2,): [0] neighbour-list rebuilds, [1] listed pairs
Log = namedtuple("Log", "imp imp_n diag counters")
#: finished contacts (recording on): ``rows`` (C, 8): start [s], end [s], i, j, kind, peak normal
#: force [N], normal impulse [N s], tangential impulse [N s]; ``n`` (1,) rows written
ContactLog = namedtuple("ContactLog", "rows n")
#: per-step scratch: trial positions xt (N, 2), predicted velocities vp (N, 2), spins wp (N,)
Scratch = namedtuple("Scratch", "xt vp wp")
#: the chamber at one instant: cos, sin of its angle, centre [m], angular velocity, centre velocity,
#: angular acceleration, centre acceleration
Pose = namedtuple("Pose", "c s ox oy om vx vy al ax ay")
#: a contact damping from the fluid (drumsim.effects.drag, lubricated restitution): viscosity
#: ``mu`` [Pa s], the dry restitution ``e_dry`` (M, M), the table ``e_table`` (ascending) ->
#: ``gamma_table`` of Tsuji's damping for a restitution, the history column ``col`` that keeps it
Lubrication = namedtuple("Lubrication", "mu e_dry e_table gamma_table col")

HISTORY_RECORDING = 5  # history values per contact with contact-force recording (else 1)

#: the clock's slots: CPU ns of gravity, drag, electrostatic, magnetic, contact (with friction and
#: rolling), whole steps, the number of steps timed, and of all steps
T_GRAVITY, T_DRAG, T_ELECTRIC, T_MAGNETIC, T_CONTACT, T_STEP, T_SAMPLES, T_COUNT = range(8)
TIMING_SLOTS = 8
TIMING_STRIDE = 64  # every 64th step is timed (counted over calls: short calls do not time more)


@_jit
def _due(clock):
    """Whether this step is timed: every TIMING_STRIDE-th step counted in ``clock`` (never without one)."""
    if clock is not None:
        clock[T_COUNT] += 1
        return clock[T_COUNT] % TIMING_STRIDE == 1
    return False


@_jit
def pose_at(path, k):
    return Pose(math.cos(path.ang[k]), math.sin(path.ang[k]), path.offx[k], path.offy[k],
                path.om[k], path.vx[k], path.vy[k], path.al[k], path.ax[k], path.ay[k])


@_jit
def _start(clock, timed):
    """The CPU clock [ns] if this step is timed, else 0."""
    if clock is not None:
        if timed:
            return cpu_clock_ns()
    return 0


@_jit
def _lap(clock, timed, slot, t0):
    """Charge the CPU time since ``t0`` to ``clock[slot]`` (a timed step only); the clock now."""
    if clock is not None:
        if timed:
            now = cpu_clock_ns()
            clock[slot] += now - t0
            return now
    return t0


# --- neighbour lists ---------------------------------------------------------------------------


@_jit
def _cell_keys(x, cell):
    n = x.shape[0]
    xmin, ymin = np.inf, np.inf
    xmax, ymax = -np.inf, -np.inf
    for i in range(n):
        xmin = min(xmin, x[i, 0])
        ymin = min(ymin, x[i, 1])
        xmax = max(xmax, x[i, 0])
        ymax = max(ymax, x[i, 1])
    ncx = int((xmax - xmin) / cell) + 3
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    keys = np.empty(n, np.int64)
    for i in range(n):
        cx[i] = int((x[i, 0] - xmin) / cell) + 1
        cy[i] = int((x[i, 1] - ymin) / cell) + 1
        keys[i] = cy[i] * ncx + cx[i]
    return cx, cy, keys, ncx


@_jit
def build_pairs_cells(x, r, skin, nb_start, nb_j):
    """Half neighbour list from sorted bins (cells of side 2 r_max + skin): O(N log N).

    Fills ``nb_start`` (N + 1,) and ``nb_j``; returns the number of pairs, or -needed if
    ``nb_j`` is too small (nothing else is valid then).
    """
    n = x.shape[0]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, r[i])
    cell = 2.0 * rmax + skin
    cx, cy, keys, ncx = _cell_keys(x, cell)
    order = np.argsort(keys)
    skeys = keys[order]
    cap = nb_j.shape[0]
    count = 0
    for i in range(n):
        nb_start[i] = count
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                key = (cy[i] + dy) * ncx + cx[i] + dx
                lo = np.searchsorted(skeys, key)
                hi = np.searchsorted(skeys, key, side="right")
                for q in range(lo, hi):
                    j = order[q]
                    if j <= i:
                        continue
                    ddx = x[j, 0] - x[i, 0]
                    ddy = x[j, 1] - x[i, 1]
                    cut = r[i] + r[j] + skin
                    if ddx * ddx + ddy * ddy < cut * cut:
                        if count < cap:
                            nb_j[count] = j
                        count += 1
        # keep each row sorted by j so that history can be carried over by a merge
        a, b = nb_start[i], min(count, cap)
        for p in range(a + 1, b):
            v = nb_j[p]
            q = p - 1
            while q >= a and nb_j[q] > v:
                nb_j[q + 1] = nb_j[q]
                q -= 1
            nb_j[q + 1] = v
    nb_start[n] = count
    if count > cap:
        return -count
    return count


@_jit
def build_pairs_brute(x, r, skin, nb_start, nb_j):
    """The same list by testing all N (N - 1) / 2 pairs: the slow, obvious reference."""
    n = x.shape[0]
    cap = nb_j.shape[0]
    count = 0
    for i in range(n):
        nb_start[i] = count
        for j in range(i + 1, n):
            ddx = x[j, 0] - x[i, 0]
            ddy = x[j, 1] - x[i, 1]
            cut = r[i] + r[j] + skin
            if ddx * ddx + ddy * ddy < cut * cut:
                if count < cap:
                    nb_j[count] = j
                count += 1
    nb_start[n] = count
    if count > cap:
        return -count
    return count


@_jit
def carry_history(old, new):
    """Copy each surviving pair's history from the Pairs ``old`` to ``new`` (rows sorted by j)."""
    n = new.start.shape[0] - 1
    for i in range(n):
        p, pe = old.start[i], old.start[i + 1]
        for q in range(new.start[i], new.start[i + 1]):
            j = new.j[q]
            while p < pe and old.j[p] < j:
                p += 1
            found = p < pe and old.j[p] == j
            for c in range(new.h.shape[1]):
                new.h[q, c] = old.h[p, c] if found else 0.0
            new.on[q] = old.on[p] if found else 0


@_jit
def build_walls(xb, r, skin, walls):
    """Per ball, the surfaces within reach (distance < r + skin, body frame), history carried
    over by surface id. Returns False if a ball has more candidates than ``walls.s`` has columns."""
    n = xb.shape[0]
    kw = walls.s.shape[1]
    seg, conc, conv = walls.seg, walls.conc, walls.conv
    ns = seg.shape[0] + conc.shape[0] + conv.shape[0]
    new_s = np.empty(kw, np.int64)
    nh = walls.h.shape[1]
    new_h = np.empty((kw, nh))
    new_on = np.empty(kw, np.uint8)
    ok = True
    for i in range(n):
        c = 0
        for s in range(ns):
            d, _, _, _ = surface_contact(xb[i, 0], xb[i, 1], s, seg, conc, conv)
            if d < r[i] + skin:
                if c >= kw:
                    ok = False
                    break
                new_s[c] = s
                new_on[c] = 0
                for k in range(nh):
                    new_h[c, k] = 0.0
                for q in range(walls.n[i]):
                    if walls.s[i, q] == s:
                        for k in range(nh):
                            new_h[c, k] = walls.h[i * kw + q, k]
                        new_on[c] = walls.on[i, q]
                c += 1
        for q in range(c):
            walls.s[i, q] = new_s[q]
            for k in range(nh):
                walls.h[i * kw + q, k] = new_h[q, k]
            walls.on[i, q] = new_on[q]
        walls.n[i] = c
    return ok


@_jit
def body_positions(x, pose, xb):
    """Lab positions x (N, 2) into the chamber's body frame at ``pose``: fills xb (N, 2)."""
    for i in range(x.shape[0]):
        xb[i, 0], xb[i, 1] = body_from_lab(x[i, 0], x[i, 1], pose.c, pose.s, pose.ox, pose.oy)


@_jit
def needs_rebuild(x, x_ref, xb, xb_ref, limit2):
    for i in range(x.shape[0]):
        dx = x[i, 0] - x_ref[i, 0]
        dy = x[i, 1] - x_ref[i, 1]
        if dx * dx + dy * dy > limit2:
            return True
        dx = xb[i, 0] - xb_ref[i, 0]
        dy = xb[i, 1] - xb_ref[i, 1]
        if dx * dx + dy * dy > limit2:
            return True
    return False


@_jit
def rebuild(x, r, nbr, pairs, walls, counters):
    """Neighbour list and wall candidates for the lab positions x (N, 2) and the body-frame
    positions ``nbr.xb``, history carried over. Returns DONE, REBUILD_OVERFLOW (``counters[1]``
    then holds the pairs needed) or WALLS_OVERFLOW; on overflow ``pairs`` is untouched."""
    spare = nbr.spare
    if nbr.cells:
        count = build_pairs_cells(x, r, nbr.skin, spare.start, spare.j)
    else:
        count = build_pairs_brute(x, r, nbr.skin, spare.start, spare.j)
    if count < 0:
        counters[1] = -count
        return REBUILD_OVERFLOW
    carry_history(pairs, spare)
    pairs.start[:] = spare.start
    pairs.j[:count] = spare.j[:count]
    pairs.h[:count, :] = spare.h[:count, :]
    pairs.on[:count] = spare.on[:count]
    if not build_walls(nbr.xb, r, nbr.skin, walls):
        return WALLS_OVERFLOW
    nbr.x_ref[:, :] = x
    nbr.xb_ref[:, :] = nbr.xb
    counters[0] += 1
    counters[1] = count
    return DONE


# --- forces --------------------------------------------------------------------------------------


@_jit_inline
def contact_force(h, q, delta, vn, vt, rstar, mstar, a, b, normal, fric, dt, first, lub):
    """Normal and tangential force [N] of one contact between materials a and b, its history row
    ``h[q]`` updated: the one place where the effect functions are put together, for ball-ball and
    ball-wall contacts alike. ``fric`` None: frictionless; ``lub`` None: the pair's own damping
    (both compiled out). With ``lub`` the damping is the contact's own, set at its ``first`` step
    from the restitution its Stokes number gives (:func:`wet_gamma`)."""
    n0 = hertz_stiffness(normal.estar[a, b], rstar)
    gamma = normal.gamma[a, b]
    if lub is not None:
        if first:
            h[q, lub.col] = wet_gamma(lub, a, b, mstar, rstar, -vn)
        gamma = h[q, lub.col]
    fn = hertz_normal_force(delta, vn, n0, damping_coefficient(gamma, mstar, n0))
    ft = 0.0
    if fric is not None:
        kt = mindlin_stiffness(fric.gstar[a, b], rstar, delta)
        ft, h[q, 0] = tangential_force(h[q, 0] + vt * dt, vt, kt, tangential_damping(gamma, mstar, kt),
                                       fric.mu[a, b], fn)
    return fn, ft


@_jit
def wet_gamma(lub, a, b, mstar, rstar, speed):
    """Tsuji damping for the lubricated restitution of an impact at closing ``speed`` [m/s]
    (drumsim.effects.drag.lubricated_restitution), from the e -> gamma table."""
    e = lubricated_restitution(lub.e_dry[a, b], stokes_number(mstar, max(speed, 0.0), rstar, lub.mu))
    return np.interp(e, lub.e_table, lub.gamma_table)


@_jit
def contact_energy(delta, xi, rstar, a, b, normal, fric):
    """Energy [J] stored in one contact's Hertz spring and (with friction) its Mindlin spring."""
    e = hertz_elastic_energy(delta, hertz_stiffness(normal.estar[a, b], rstar))
    if fric is not None:
        e += 0.5 * mindlin_stiffness(fric.gstar[a, b], rstar, delta) * xi * xi
    return e


@_jit_inline
def _record_step(h, q, t, first, fn, ft, dt):
    """Contact-force recording into history row q: a contact's start, peak normal force and
    impulses (F(t) dt is what the two half kicks around t give the balls)."""
    if first:
        h[q, 1], h[q, 2], h[q, 3], h[q, 4] = t, 0.0, 0.0, 0.0
    h[q, 2] = max(h[q, 2], fn)
    h[q, 3] += fn * dt
    h[q, 4] += ft * dt


@_jit
def _record_end(rec, h, q, t, i, j, kind):
    k = rec.n[0]
    if k < rec.rows.shape[0]:
        rows = rec.rows
        rows[k, 0], rows[k, 1], rows[k, 2], rows[k, 3], rows[k, 4] = h[q, 1], t, i, j, kind
        rows[k, 5], rows[k, 6], rows[k, 7] = h[q, 2], h[q, 3], h[q, 4]
    rec.n[0] = k + 1


@_jit
def body_forces(b, gx, gy):
    """Start the step's sums: acc := m g [N] (gravity; 0 without it), alpha := 0."""
    acc, alpha, m = b.acc, b.alpha, b.m
    for i in range(m.shape[0]):
        acc[i, 0] = m[i] * gx
        acc[i, 1] = m[i] * gy
        alpha[i] = 0.0


@_jit
def ball_contacts(t, dt, b, v, w, normal, fric, mur, pairs, log, rec, lub):
    """Add the ball-ball contact forces [N] and torques [N m] at time t to b.acc and b.alpha,
    with the velocities v (N, 2) and spins w (N,) given (the step's prediction); update the
    pairs' history, record new contacts in ``log`` and, with ``rec``, finished ones."""
    x, r, m, mat, inertia, acc, alpha = b.x, b.r, b.m, b.mat, b.inertia, b.acc, b.alpha
    start, nbj, hist, on = pairs.start, pairs.j, pairs.h, pairs.on
    diag, imp, imp_n = log.diag, log.imp, log.imp_n
    for i in range(x.shape[0]):
        for q in range(start[i], start[i + 1]):
            j = nbj[q]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            rs = r[i] + r[j]
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                if rec is not None:
                    if on[q] != 0:
                        _record_end(rec, hist, q, t, i, j, 0)
                on[q] = 0
                hist[q, 0] = 0.0
                continue
            d = math.sqrt(d2)
            delta = rs - d
            nx, ny = dx / d, dy / d  # from j into i
            tx, ty = -ny, nx
            li, lj = contact_lever(r[i], delta), contact_lever(r[j], delta)
            # contact-point velocity of i relative to j; w x (-l n) = -l w t, w x (l n) = l w t
            ux = v[i, 0] - v[j, 0] - (li * w[i] + lj * w[j]) * tx
            uy = v[i, 1] - v[j, 1] - (li * w[i] + lj * w[j]) * ty
            vn = ux * nx + uy * ny
            vt = ux * tx + uy * ty
            first = on[q] == 0
            if first:
                on[q] = 1
                # a contact can begin with the step's velocities already parting (a strong field force
                # turned them within the step): it began at zero closing speed, as pymunk's rows say
                record_impact(imp, imp_n, t, i, j, 0, max(0.0, -vn), x[i, 0] - li * nx, x[i, 1] - li * ny)
            a, c = mat[i], mat[j]
            rstar = effective_radius(r[i], 1.0 / r[j])
            fn, ft = contact_force(hist, q, delta, vn, vt, rstar, m[i] * m[j] / (m[i] + m[j]), a, c, normal, fric, dt,
                                   first, lub)
            if rec is not None:
                _record_step(hist, q, t, first, fn, ft, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            acc[j, 0] -= fx
            acc[j, 1] -= fy
            alpha[i] -= li * ft
            alpha[j] -= lj * ft
            if mur is not None:
                ieff = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
                mr = rolling_resistance_torque(mur[a, c], rstar, fn, w[i] - w[j], ieff, dt)
                alpha[i] += mr
                alpha[j] -= mr
            if delta > diag[2] * min(r[i], r[j]):
                diag[2] = delta / min(r[i], r[j])


@_jit
def wall_contacts(t, dt, b, v, w, pose, normal, fric, mur, walls, log, rec, lub):
    """Add the ball-wall contact forces and torques at time t (as :func:`ball_contacts`), in the
    chamber's body frame at ``pose``; the chamber's work and angular impulse go to ``log.diag``."""
    x, r, m, mat, inertia, acc, alpha = b.x, b.r, b.m, b.mat, b.inertia, b.acc, b.alpha
    diag, imp, imp_n = log.diag, log.imp, log.imp_n
    seg, conc, conv = walls.seg, walls.conc, walls.conv
    wn, ws, hist, on, surf_mat, surf_class = walls.n, walls.s, walls.h, walls.on, walls.surf_mat, walls.surf_class
    c_, s_, ox, oy, om, vcx, vcy = pose.c, pose.s, pose.ox, pose.oy, pose.om, pose.vx, pose.vy
    kw = ws.shape[1]
    for i in range(x.shape[0]):
        if wn[i] == 0:
            continue
        bx, by = body_from_lab(x[i, 0], x[i, 1], c_, s_, ox, oy)
        for q in range(wn[i]):
            sid = ws[i, q]
            row = i * kw + q
            dist, nbx, nby, curv = surface_contact(bx, by, sid, seg, conc, conv)
            delta = r[i] - dist
            if delta <= 0.0:
                if rec is not None:
                    if on[i, q] != 0:
                        _record_end(rec, hist, row, t, i, sid, surf_class[sid])
                on[i, q] = 0
                hist[row, 0] = 0.0
                continue
            nx, ny = lab_from_body(nbx, nby, c_, s_)  # from the wall into the ball
            tx, ty = -ny, nx
            li = contact_lever(r[i], delta)
            px, py = x[i, 0] - li * nx, x[i, 1] - li * ny
            wvx, wvy = rigid_point_velocity(px, py, ox, oy, vcx, vcy, om)
            ux = v[i, 0] - li * w[i] * tx - wvx
            uy = v[i, 1] - li * w[i] * ty - wvy
            vn = ux * nx + uy * ny
            vt = ux * tx + uy * ty
            first = on[i, q] == 0
            if first:
                on[i, q] = 1
                record_impact(imp, imp_n, t, i, sid, surf_class[sid], max(0.0, -vn), px, py)  # as above
            a, c = mat[i], surf_mat[sid]
            rstar = effective_radius(r[i], curv)
            fn, ft = contact_force(hist, row, delta, vn, vt, rstar, m[i], a, c, normal, fric, dt, first, lub)
            if rec is not None:
                _record_step(hist, row, t, first, fn, ft, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            alpha[i] -= li * ft
            diag[0] += (fx * wvx + fy * wvy) * dt
            diag[1] -= ((px - ox) * fy - (py - oy) * fx) * dt
            if mur is not None:
                mr = rolling_resistance_torque(mur[a, c], rstar, fn, w[i] - om, inertia[i], dt)
                alpha[i] += mr
                # the wall's couple on the ball: its reaction turns the chamber back, and the
                # drive does work mr om on it
                diag[0] += mr * om * dt
                diag[1] -= mr * dt
            if delta > diag[2] * r[i]:
                diag[2] = delta / r[i]


@_jit
def to_accelerations(b):
    """Forces and torques summed in acc, alpha -> accelerations [m/s^2], [rad/s^2]."""
    acc, alpha, m, inertia = b.acc, b.alpha, b.m, b.inertia
    for i in range(m.shape[0]):
        acc[i, 0] /= m[i]
        acc[i, 1] /= m[i]
        alpha[i] /= inertia[i]


@_jit
def compute_forces(t, dt, b, v, w, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, parts, lub, drag, elec,
                   magn, clock, timed):
    """Accelerations at time t into b.acc (N, 2) and b.alpha (N,): the force terms in turn, each
    compiled out when its argument is None (``normal`` None: no contacts); rigid parts' (``parts``
    None: none) into theirs (:mod:`.part_kernels`). With ``clock`` and ``timed``, each term's CPU
    time is added to its slot."""
    t0 = _start(clock, timed)
    body_forces(b, gx, gy)
    t0 = _lap(clock, timed, T_GRAVITY, t0)
    if drag is not None:
        drag_forces(b, v, w, pose, drag, dt)
        t0 = _lap(clock, timed, T_DRAG, t0)
    if elec is not None:
        electric_forces(b, v, pose, elec, dt)
        t0 = _lap(clock, timed, T_ELECTRIC, t0)
    if magn is not None:
        magnetic_forces(t, b, v, pose, magn, dt)
        t0 = _lap(clock, timed, T_MAGNETIC, t0)
    if normal is not None:
        ball_contacts(t, dt, b, v, w, normal, fric, mur, pairs, log, rec, lub)
        wall_contacts(t, dt, b, v, w, pose, normal, fric, mur, walls, log, rec, lub)
        if parts is not None:
            _parts.forces(t, dt, b, v, w, pose, gx, gy, normal, fric, mur, walls, parts, log)
        t0 = _lap(clock, timed, T_CONTACT, t0)
    to_accelerations(b)
    if drag is not None:
        if drag.added:
            added_mass_work(b, v, drag, dt)
            _lap(clock, timed, T_DRAG, t0)


@_jit
def elastic_energy(b, pose, normal, fric, pairs, walls):
    """Energy [J] stored in the normal (Hertz) and tangential (Mindlin) springs of all contacts."""
    x, r, mat = b.x, b.r, b.mat
    e = 0.0
    n = x.shape[0]
    for i in range(n):
        for q in range(pairs.start[i], pairs.start[i + 1]):
            j = pairs.j[q]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            delta = r[i] + r[j] - math.sqrt(dx * dx + dy * dy)
            if delta > 0.0:
                e += contact_energy(delta, pairs.h[q, 0], effective_radius(r[i], 1.0 / r[j]),
                                    mat[i], mat[j], normal, fric)
    kw = walls.s.shape[1]
    for i in range(n):
        bx, by = body_from_lab(x[i, 0], x[i, 1], pose.c, pose.s, pose.ox, pose.oy)
        for q in range(walls.n[i]):
            sid = walls.s[i, q]
            dist, _, _, curv = surface_contact(bx, by, sid, walls.seg, walls.conc, walls.conv)
            delta = r[i] - dist
            if delta > 0.0:
                e += contact_energy(delta, walls.h[i * kw + q, 0], effective_radius(r[i], curv),
                                    mat[i], walls.surf_mat[sid], normal, fric)
    return e


# --- time stepping -------------------------------------------------------------------------------


@_jit
def drift_trial(b, dt, xt):
    """Positions after a step, x + dt v + dt^2/2 a, into xt (N, 2): decided on before moving."""
    x, v, acc = b.x, b.v, b.acc
    for i in range(x.shape[0]):
        xt[i, 0] = x[i, 0] + dt * (v[i, 0] + 0.5 * dt * acc[i, 0])
        xt[i, 1] = x[i, 1] + dt * (v[i, 1] + 0.5 * dt * acc[i, 1])


@_jit
def kick_drift(b, dt, scratch):
    """Half kick, move to the trial positions; predict the velocities at the new time (second
    order) for the velocity-dependent forces: v(t) ~ v(t - dt/2) + dt/2 a(t - dt)."""
    xt, vp, wp = scratch.xt, scratch.vp, scratch.wp
    x, v, th, w, acc, alpha = b.x, b.v, b.th, b.w, b.acc, b.alpha
    for i in range(x.shape[0]):
        v[i, 0] += 0.5 * dt * acc[i, 0]
        v[i, 1] += 0.5 * dt * acc[i, 1]
        w[i] += 0.5 * dt * alpha[i]
        vp[i, 0] = v[i, 0] + 0.5 * dt * acc[i, 0]
        vp[i, 1] = v[i, 1] + 0.5 * dt * acc[i, 1]
        wp[i] = w[i] + 0.5 * dt * alpha[i]
        x[i, 0] = xt[i, 0]
        x[i, 1] = xt[i, 1]
        th[i] += dt * w[i]


@_jit
def kick(b, dt):
    """The second half kick, with the new accelerations."""
    v, w, acc, alpha = b.v, b.w, b.acc, b.alpha
    for i in range(v.shape[0]):
        v[i, 0] += 0.5 * dt * acc[i, 0]
        v[i, 1] += 0.5 * dt * acc[i, 1]
        w[i] += 0.5 * dt * alpha[i]


@_jit
def run_steps(n_steps, dt, path, b, gx, gy, normal, fric, mur, pairs, walls, nbr, log, rec, scratch, parts, lub, drag,
              elec, magn, clock):
    """Up to ``n_steps`` velocity-Verlet steps; step k ends at time ``path.t[k]`` with the
    chamber at that row of ``path`` (the caller computes the times from a global step count, so
    that how steps are split into calls never changes them).

    Each step: (1) neighbour upkeep: a trial drift, and a rebuild of the Verlet list and wall
    candidates if a ball has moved half the skin; (2) half kick and drift; (3) the force terms at
    the new time (and, with contact charging, the charge the new contacts exchange); (4) half kick.
    Returns (steps done, status). A step is never left half done: on
    REBUILD_OVERFLOW (the pair list needs more room), WALLS_OVERFLOW (a ball has more wall
    candidates than ``walls.s`` has columns), IMPACTS_FULL or CONTACTS_FULL the state is that
    after the last completed step.
    """
    limit2 = (0.5 * nbr.skin) ** 2
    n = b.x.shape[0]
    room = n * walls.s.shape[1]
    for k in range(n_steps):
        timed = _due(clock)
        t_step = _start(clock, timed)
        pose = pose_at(path, k)
        drift_trial(b, dt, scratch.xt)
        if normal is not None:
            # 1. neighbour upkeep
            body_positions(scratch.xt, pose, nbr.xb)
            rebuilt = needs_rebuild(scratch.xt, nbr.x_ref, nbr.xb, nbr.xb_ref, limit2)
            if rebuilt:
                status = rebuild(scratch.xt, b.r, nbr, pairs, walls, log.counters)
                if status != DONE:
                    return k, status
            if parts is not None:
                status = _parts.upkeep(scratch.xt, b.r, nbr.skin, pose, dt, parts, rebuilt, log.imp_n,
                                       log.imp.shape[0], pairs.start[n] + room)
                if status != DONE:
                    return k, status
            if log.imp_n[0] + pairs.start[n] + room > log.imp.shape[0]:
                return k, IMPACTS_FULL
            if rec is not None:
                if rec.n[0] + pairs.start[n] + room > rec.rows.shape[0]:
                    return k, CONTACTS_FULL
        # 2. half kick, drift
        kick_drift(b, dt, scratch)
        if parts is not None:
            _parts.kick_drift(parts.body, dt, pose)
        # 3. forces at the new time
        first_row = log.imp_n[0]
        compute_forces(path.t[k], dt, b, scratch.vp, scratch.wp, pose, gx, gy, normal, fric, mur,
                       pairs, walls, log, rec, parts, lub, drag, elec, magn, clock, timed)
        if elec is not None:
            if elec.charging:
                t0 = _start(clock, timed)
                charge_contacts(log.imp, first_row, log.imp_n[0], b, pose, elec)
                _lap(clock, timed, T_ELECTRIC, t0)
        # 4. half kick
        kick(b, dt)
        if parts is not None:
            _parts.kick(parts.body, dt)
        _lap(clock, timed, T_STEP, t_step)
        if clock is not None:
            if timed:
                clock[T_SAMPLES] += 1
    return n_steps, DONE
