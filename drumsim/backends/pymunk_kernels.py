"""numba kernels of the pymunk backend: what the adapter does with each pymunk step's output.

pymunk hands over, after each step, the bodies' state and its arbiters (one per touching pair of
shapes) as flat arrays (``pymunk.batch``). From them :func:`after_step` gets, without a Python
loop over contacts:

* the chamber's work and angular impulse, from the balls' momentum balance (below), which needs
  the bodies' state only, not every contact's impulse;
* the new contacts (arbiters flagged first-contact), as impact rows like the Hertz backend's;
* with rolling resistance, the next step's torque on each ball, through
  :func:`drumsim.effects.rolling.rolling_resistance_torque` with F_n = normal impulse / dt.

Momentum balance. pymunk's step moves positions with the old velocities, finds contacts there,
then changes velocities by gravity, the applied torques and the contact impulses (its position
correction runs on separate bias velocities and moves no momentum). So over a step of length h,
with x' the positions after the step and c the chamber centre::

    J_chamber = sum_i m_i (v'_i - v_i) - h M g                     (ball-ball impulses cancel)
    L_chamber = sum_i [m_i (x'_i - c) x (v'_i - v_i) + I_i (w'_i - w_i)] - h M (x_com' - c) x g

are the impulse and the angular impulse about c that the chamber gave the balls (contact impulses
and the rolling couples of the walls; ball-ball couples cancel), and the chamber's work is
``v_c . J_chamber + omega_c L_chamber`` for its velocities (v_c, omega_c) during the step: the
sum over every wall contact of J . (wall velocity at the contact point). One term rides along:
pymunk applies a ball-ball impulse at a point on each ball's surface, an overlap apart, so the
friction part of it has a couple (p_a - p_b) x J that the balance cannot tell from the chamber's;
in a settled bed it is ~1e-6 of the chamber's (tests/test_pymunk_backend.py checks both sums).
Free rigid parts are dynamic bodies too: their share of the balance is added by
:func:`drumsim.backends.pymunk_parts.part_arbiters` (the same :func:`momentum_balance` over their
rows); a fixed part is a kinematic body turning with the chamber, its impulses the chamber's
(tests/test_parts.py: in a shaken drum the chamber's work on a free part is its energy gain).

Order. pymunk returns arbiters in the order of a hash set keyed by addresses, which changes from
run to run. Nothing here depends on it: sums run over balls, impact rows are sorted by the caller,
and each ball's rolling torques are summed in fixed point (integers add associatively).
"""
from __future__ import annotations

import math

import numpy as np

from .compiled import (body_from_lab, contact_lever, effective_radius, jit, lab_from_body, nearest_surface,
                       record_impact, rigid_point_velocity, rolling_resistance_torque, surface_contact)

_EMPTY = np.uint64(0)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@jit
def _slot(key, mask):
    """Home slot of a body id (a pointer) in the open-addressing table."""
    return ((key >> np.uint64(4)) * _GOLDEN >> np.uint64(40)) & mask


@jit
def build_table(ids, table):
    """Fill ``table`` (size a power of two above len(ids), 2) with rows (id, index), id 0 = empty,
    so that the body id ``ids[n]`` maps to n. Key and value share a row: one cache line a lookup."""
    mask = np.uint64(table.shape[0] - 1)
    for n in range(ids.shape[0]):
        h = _slot(ids[n], mask)
        while table[h, 0] != _EMPTY:
            h = (h + np.uint64(1)) & mask
        table[h, 0] = ids[n]
        table[h, 1] = n


@jit
def _body_index(table, key):
    """Index of the body with id ``key`` (linear probing)."""
    mask = np.uint64(table.shape[0] - 1)
    h = _slot(key, mask)
    while table[h, 0] != key:
        h = (h + np.uint64(1)) & mask
    return np.int64(table[h, 1])


@jit
def _to_body(x, y, ch):
    """Lab point -> chamber body frame; ch = (cx, cy, angle, vcx, vcy, omega)."""
    return body_from_lab(x, y, math.cos(ch[2]), math.sin(ch[2]), ch[0], ch[1])


@jit
def _wall_arbiter(ai, af, k, acols, table, chamber_id, state, ox, radii, ch, cos_a, sin_a, seg, bounds, conc, conv):
    """(ball index, surface id, body-frame contact point) of arbiter k between a ball and the
    chamber: the point where the ball's surface meets the normal, and the surface nearest it.
    cos_a, sin_a: of the chamber's angle ch[2] (computed once a step)."""
    ia, ib, _, inl, _ = acols
    toward = 1.0  # the normal runs from A to B: from the ball to the wall if A is the ball
    if ai[k, ia] == chamber_id:
        i, toward = _body_index(table, ai[k, ib]), -1.0
    else:
        i = _body_index(table, ai[k, ia])
    lever = toward * radii[i]
    qx, qy = body_from_lab(state[i, ox] + lever * af[k, inl], state[i, ox + 1] + lever * af[k, inl + 1],
                           cos_a, sin_a, ch[0], ch[1])
    return i, nearest_surface(qx, qy, seg, bounds, conc, conv), qx, qy


@jit
def _normal_impulse(af, k, ij, inl):
    """Normal impulse [N s] of arbiter k, >= 0 when it pushes its bodies apart: -J_A . n(A -> B)."""
    return -(af[k, ij] * af[k, inl] + af[k, ij + 1] * af[k, inl + 1])


@jit
def momentum_balance(state, cols, vel_prev, m, inertia, n, gx, gy, h, ch):
    """(work [J], angular impulse [N m s]) of the chamber on the balls over one step (see the
    module docstring). state (N + 1, *): the bodies after the step, columns cols = (x, v, w);
    vel_prev (N + 1, 3): vx, vy, w before it."""
    ox, ov, ow = cols
    jx = jy = ang = mx = my = mass = 0.0
    for i in range(n):
        dvx = state[i, ov] - vel_prev[i, 0]
        dvy = state[i, ov + 1] - vel_prev[i, 1]
        rx, ry = state[i, ox] - ch[0], state[i, ox + 1] - ch[1]
        jx += m[i] * dvx
        jy += m[i] * dvy
        ang += m[i] * (rx * dvy - ry * dvx) + inertia[i] * (state[i, ow] - vel_prev[i, 2])
        mx += m[i] * rx
        my += m[i] * ry
        mass += m[i]
    jx -= h * mass * gx
    jy -= h * mass * gy
    ang -= h * (mx * gy - my * gx)
    return ch[3] * jx + ch[4] * jy + ch[5] * ang, ang


@jit
def after_step(ai, af, acols, table, chamber_id, state, scols, vel_prev,
               m, inertia, radii, mat, gx, gy, ch, seg, bounds, conc, conv, surf_mat, surf_class, mu_r,
               rolling, h, t, torque, imp, imp_n, scratch):
    """Reduce one pymunk step of length h [s] ending at time t [s].

    ai (M, *) uint64 / af (M, *) float64: the arbiter records, columns acols = (body A id, body B
    id, first-contact flag, normal A -> B, total impulse on A); the impulse is read only with
    ``rolling``. state / scols / vel_prev: as in :func:`momentum_balance`
    (vel_prev is then overwritten with the new velocities). ch = (cx, cy, angle, vcx, vcy, omega):
    the chamber's pose after the step and its velocities during it. Writes new contacts as rows
    (t, i, j, kind, closing speed [m/s], x, y) into ``imp`` from ``imp_n[0]`` on (room for M rows),
    and, with ``rolling``, the next step's torques [N m] into ``torque`` (N + 1,). ``scratch``: the
    work arrays of :func:`new_scratch`, reused from step to step (room for M arbiters). Returns the
    chamber's (work [J], angular impulse on it [N m s]).
    """
    contrib, owner, new_rows, total, flagged = scratch
    n = radii.shape[0]
    ia, ib, ifirst, inl, ij = acols
    ox, ov, ow = scols
    work, ang = momentum_balance(state, scols, vel_prev, m, inertia, n, gx, gy, h, ch)
    n_arb = ai.shape[0]
    cos_a, sin_a = math.cos(ch[2]), math.sin(ch[2])
    # new wall contacts (rows k, i, s of new_rows), held back until every arbiter is seen: a ball
    # crossing the joint of two segments of a polygonised circle touches a new segment of the
    # surface it already touches, which is no impact (the Hertz backend sees one surface there)
    n_new = 0
    n_c = 0
    big = 0.0  # the largest |torque term|, for the fixed-point sum
    for k in range(n_arb):
        first = ai[k, ifirst] != 0
        if not (first or rolling):
            continue
        ida, idb = ai[k, ia], ai[k, ib]
        if ida != chamber_id and idb != chamber_id:  # ball-ball
            a = _body_index(table, ida)
            b = _body_index(table, idb)
            i, j = min(a, b), max(a, b)
            if first:
                dx, dy = state[j, ox] - state[i, ox], state[j, ox + 1] - state[i, ox + 1]
                d = math.sqrt(dx * dx + dy * dy)
                nx, ny = dx / d, dy / d  # i -> j
                li = contact_lever(radii[i], radii[i] + radii[j] - d)
                closing = (vel_prev[i, 0] - vel_prev[j, 0]) * nx + (vel_prev[i, 1] - vel_prev[j, 1]) * ny
                record_impact(imp, imp_n, t, i, j, 0, max(0.0, closing), state[i, ox] + li * nx, state[i, ox + 1] + li * ny)
            if rolling:
                mu = mu_r[mat[i], mat[j]]
                jn = _normal_impulse(af, k, ij, inl)
                if mu > 0.0 and jn > 0.0:
                    i_eff = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
                    mr = rolling_resistance_torque(mu, effective_radius(radii[i], 1.0 / radii[j]), jn / h,
                                                   state[i, ow] - state[j, ow], i_eff, h)
                    contrib[n_c], owner[n_c] = mr, i
                    contrib[n_c + 1], owner[n_c + 1] = -mr, j
                    n_c += 2
                    big = max(big, abs(mr))
            continue
        i, sid, qx, qy = _wall_arbiter(ai, af, k, acols, table, chamber_id, state, ox, radii, ch, cos_a, sin_a,
                                       seg, bounds, conc, conv)
        if first:
            new_rows[n_new, 0], new_rows[n_new, 1], new_rows[n_new, 2] = k, i, sid
            n_new += 1
        if rolling:
            mu = mu_r[mat[i], surf_mat[sid]]
            jn = _normal_impulse(af, k, ij, inl)
            if mu > 0.0 and jn > 0.0:
                kappa = surface_contact(qx, qy, sid, seg, conc, conv)[3]
                mr = rolling_resistance_torque(mu, effective_radius(radii[i], kappa), jn / h, state[i, ow] - ch[5],
                                               inertia[i], h)
                contrib[n_c], owner[n_c] = mr, i
                n_c += 1
                big = max(big, abs(mr))
    if n_new:
        _record_wall_contacts(ai, af, acols, table, chamber_id, state, scols, vel_prev, radii,
                              ch, cos_a, sin_a, seg, bounds, conc, conv, surf_class, t, new_rows[:n_new], flagged,
                              imp, imp_n)
    if rolling:
        _sum_torques_into(contrib[:n_c], owner[:n_c], big, total, torque)
    for i in range(n + 1):
        vel_prev[i, 0] = state[i, ov]
        vel_prev[i, 1] = state[i, ov + 1]
        vel_prev[i, 2] = state[i, ow]
    return work, -ang


def new_scratch(n_arbiters, n_bodies, n_balls):
    """Work arrays of :func:`after_step` with room for ``n_arbiters`` arbiters: rolling torque
    terms and their balls (2 M,), new wall contacts (M, 3) int64, fixed-point torque sums
    (``n_bodies``,) int64 and a flag per ball (``n_balls``,) that is all False between steps."""
    return (np.zeros(2 * n_arbiters), np.zeros(2 * n_arbiters, np.int64), np.zeros((n_arbiters, 3), np.int64),
            np.zeros(n_bodies, np.int64), np.zeros(n_balls, np.bool_))


@jit
def _record_wall_contacts(ai, af, acols, table, chamber_id, state, scols, vel_prev, radii,
                          ch, cos_a, sin_a, seg, bounds, conc, conv, surf_class, t, new_rows, flagged, imp, imp_n):
    """Impact rows for the new ball-wall arbiters (rows k, ball i, surface s of ``new_rows``),
    except where ball i already touches surface s through another arbiter, or twice anew.
    ``flagged`` (N,) bool: all False on entry and on return; the third column of new_rows is
    set to -1 where a row is dropped."""
    ia, ib, ifirst, _, _ = acols
    ox = scols[0]
    n_new = new_rows.shape[0]
    for q in range(n_new):
        flagged[new_rows[q, 1]] = True
    for q in range(n_new):
        for p in range(q):
            if new_rows[p, 1] == new_rows[q, 1] and new_rows[p, 2] == new_rows[q, 2]:
                new_rows[q, 0] = -1
    for k in range(ai.shape[0]):
        ida, idb = ai[k, ia], ai[k, ib]
        if ai[k, ifirst] != 0 or (ida != chamber_id and idb != chamber_id):
            continue
        i = _body_index(table, idb if ida == chamber_id else ida)
        if not flagged[i]:
            continue
        sid = _wall_arbiter(ai, af, k, acols, table, chamber_id, state, ox, radii, ch, cos_a, sin_a,
                            seg, bounds, conc, conv)[1]
        for q in range(n_new):
            if new_rows[q, 1] == i and new_rows[q, 2] == sid:
                new_rows[q, 0] = -1
    for q in range(n_new):
        flagged[new_rows[q, 1]] = False
        if new_rows[q, 0] < 0:
            continue
        i, sid = new_rows[q, 1], new_rows[q, 2]
        x, y = state[i, ox], state[i, ox + 1]
        bx, by = body_from_lab(x, y, cos_a, sin_a, ch[0], ch[1])
        dist, nbx, nby, _ = surface_contact(bx, by, sid, seg, conc, conv)
        nx, ny = lab_from_body(nbx, nby, cos_a, sin_a)  # from the wall into the ball, lab frame
        li = contact_lever(radii[i], radii[i] - dist)
        px, py = x - li * nx, y - li * ny
        wvx, wvy = rigid_point_velocity(px, py, ch[0], ch[1], ch[3], ch[4], ch[5])  # wall velocity at p
        closing = -((vel_prev[i, 0] - wvx) * nx + (vel_prev[i, 1] - wvy) * ny)
        record_impact(imp, imp_n, t, i, sid, surf_class[sid], max(0.0, closing), px, py)


@jit
def _sum_torques(contrib, owner, torque):
    """torque[i] = the sum of contrib over owner == i, independent of the order of the terms
    (:func:`_sum_torques_into`)."""
    big = 0.0
    for c in range(contrib.shape[0]):
        big = max(big, abs(contrib[c]))
    _sum_torques_into(contrib, owner, big, np.zeros(torque.shape[0], np.int64), torque)


@jit
def _sum_torques_into(contrib, owner, big, total, torque):
    """torque[i] = the sum of contrib over owner == i, independent of the order of the terms:
    in whole quanta of 2^-52 of the largest term ``big`` = max |contrib| (truncated), so that
    2^10 terms cannot overflow. ``total``: int64 work array of torque's length."""
    torque[:] = 0.0
    if big == 0.0:
        return
    exponent = math.frexp(big)[1]
    to_quanta, quantum = math.ldexp(1.0, 52 - exponent), math.ldexp(1.0, exponent - 52)  # exact
    total[:] = 0
    for c in range(contrib.shape[0]):
        total[owner[c]] += np.int64(contrib[c] * to_quanta)
    for i in range(torque.shape[0]):
        torque[i] = total[i] * quantum
