"""numba kernel of the pymunk backend for rigid parts: what each pymunk step's arbiters did to them.

pymunk resolves the parts' contacts itself (a free part is a dynamic body with a ``Poly`` of the
inner polygon and ``radius`` = the edge radius, or a ``Circle``; a fixed part a kinematic body moved
with the chamber). :func:`part_arbiters` runs before :func:`drumsim.backends.pymunk_kernels.after_step`
on the same bulk arrays and takes the arbiters that touch a part out of them, so that the balls'
reduction is unchanged:

* ball-part arbiters: the contact seen from the ball's centre through
  :func:`drumsim.geometry.rounded_polygon_distance` in the part's frame (as the Hertz backend does),
  an impact row (class ball-part) and a part row when new, the normal impulse and the sliding work
  J_n |v_t| (v_t the slip speed after the step at the contact point) into the part's cell, the
  rolling torque of the contact (:func:`drumsim.effects.rolling.rolling_resistance_torque`);
* part-part and part-wall arbiters: per contact point (pymunk gives one or two; the impulse is
  shared equally between them), the same for each part involved, the wall's surface id by
  :func:`drumsim.backends.compiled.nearest_surface`;
* the free parts' share of the chamber's work and angular impulse, from their momentum balance
  (:func:`drumsim.backends.pymunk_kernels.momentum_balance`): the free parts are dynamic bodies
  like the balls, and a fixed part is the chamber's.

Bodies: balls 0..N-1, the chamber N, then the free parts, then the fixed ones (``row`` (P,) maps a
part in scene order to its body index). Cells are summed in arbiter order, which pymunk does not fix
(see pymunk_kernels, Order): two runs may differ in the last bits of a cell; rows are sorted.
"""
from __future__ import annotations

import math

import numpy as np

from .compiled import (body_from_lab, contact_lever, effective_radius, jit, lab_from_body, nearest_surface,
                       perimeter_cell, record_impact, rigid_point_velocity, rolling_resistance_torque,
                       rounded_polygon_distance)
from .part_kernels import MEDIA_PART, PART_PART, PART_WALL, _row
from .pymunk_kernels import _body_index, _normal_impulse, _sum_torques, _to_body, momentum_balance


@jit
def _cell(fstart, cell0, ncell, fs0, flen, p, feature, frac):
    return perimeter_cell(fstart[p] + feature, frac, cell0, ncell, fs0, flen)


@jit
def _where_on(state, ox, oa, row, inner, start, rho, p, x, y):
    """(d, nx, ny, curvature, feature, frac) of the lab point (x, y) against part p (body row)."""
    c, s = math.cos(state[row, oa]), math.sin(state[row, oa])
    bx, by = body_from_lab(x, y, c, s, state[row, ox], state[row, ox + 1])
    d, nx, ny, kappa, feat, frac = rounded_polygon_distance(bx, by, inner[start[p]:start[p + 1]], rho[p])
    lx, ly = lab_from_body(nx, ny, c, s)
    return d, lx, ly, kappa, feat, frac


@jit
def _before(state, vel_prev, ox, row, x, y, ch, n_balls):
    """Velocity [m/s] of body ``row``'s material point at (x, y) before the step (vel_prev rows
    vx, vy, w); the chamber (row n_balls) from its velocities during the step ``ch``."""
    if row == n_balls:
        return rigid_point_velocity(x, y, ch[0], ch[1], ch[3], ch[4], ch[5])
    return rigid_point_velocity(x, y, state[row, ox], state[row, ox + 1], vel_prev[row, 0], vel_prev[row, 1],
                                vel_prev[row, 2])


@jit
def _after(state, scols, row, x, y, ch, n_balls):
    """The same after the step."""
    ox, ov, ow = scols
    if row == n_balls:
        return rigid_point_velocity(x, y, ch[0], ch[1], ch[3], ch[4], ch[5])
    return rigid_point_velocity(x, y, state[row, ox], state[row, ox + 1], state[row, ov], state[row, ov + 1],
                                state[row, ow])


@jit
def part_arbiters(ai, af, acols, pcols, table, chamber_id, state, scols, oa, vel_prev, n_balls, m, inertia, radii,
                  mat, ch, h, t, rolling, mu_r, inner, start, rho, row, free, pmass, pinertia, pmat, fstart, cell0,
                  ncell, fs0, flen, seg, bounds, conc, conv, gx, gy, n_free, imp, imp_n, plog, torque):
    """Reduce the part arbiters of one pymunk step of length h [s] ending at t [s] (module
    docstring). acols as in pymunk_kernels.after_step, with the impulse; pcols = (contact count,
    point A 1, point B 1, point A 2, point B 2) columns. state / scols: the bodies after the step
    (oa its angle column); vel_prev (B, 3) before it, part rows updated here. Part arrays (P,) in
    scene order; ``row`` their body indices, the free ones n_balls + 1 .. n_balls + n_free. Rows and
    cells go to ``plog`` (a part_kernels.Log). Adds to ``torque`` the rolling torques of ball-part
    contacts. Returns (keep (M,) bool: the arbiters
    that touch no part, the free parts' share of the chamber's (work [J], angular impulse [N m s]))."""
    ia, ib, ifirst, inl, ij = acols
    icount, pa1, pb1, pa2, pb2 = pcols
    ox, ov, ow = scols
    cells, sid0 = plog.cells, plog.sid0
    n_arb = ai.shape[0]
    keep = np.ones(n_arb, np.bool_)
    contrib = np.empty(2 * n_arb if rolling else 0)
    owner = np.empty(2 * n_arb if rolling else 0, np.int64)
    n_c = 0
    n_p = row.shape[0]
    part_of = np.full(state.shape[0], -1, np.int64)
    for p in range(n_p):
        part_of[row[p]] = p
    for k in range(n_arb):
        a = _body_index(table, ai[k, ia])
        b = _body_index(table, ai[k, ib])
        pa, pb = part_of[a], part_of[b]
        if pa < 0 and pb < 0:
            continue
        keep[k] = False
        first = ai[k, ifirst] != 0
        jn = _normal_impulse(af, k, ij, inl)
        if jn < 0.0:
            jn = 0.0
        nx, ny = af[k, inl], af[k, inl + 1]  # from A to B
        if a < n_balls or b < n_balls:  # ball-part
            i, p = (a, pb) if a < n_balls else (b, pa)
            prow = row[p]
            d, mx, my, kappa, feat, frac = _where_on(state, ox, oa, prow, inner, start, rho, p, state[i, ox],
                                                     state[i, ox + 1])
            tx, ty = -my, mx  # (mx, my) from the part into the ball
            li = contact_lever(radii[i], radii[i] - d)
            px, py = state[i, ox] - li * mx, state[i, ox + 1] - li * my
            cell, s = _cell(fstart, cell0, ncell, fs0, flen, p, feat, frac)
            if first:
                wvx, wvy = _before(state, vel_prev, ox, prow, px, py, ch, n_balls)
                ux = vel_prev[i, 0] - li * vel_prev[i, 2] * tx - wvx
                uy = vel_prev[i, 1] - li * vel_prev[i, 2] * ty - wvy
                closing = max(0.0, -(ux * mx + uy * my))
                mstar = m[i] * pmass[p] / (m[i] + pmass[p]) if free[p] else m[i]
                record_impact(imp, imp_n, t, i, sid0 + p, 2, closing, px, py)
                _row(plog, t, p, i, MEDIA_PART, cell, s, closing, abs(ux * tx + uy * ty), mstar, px, py)
            wvx, wvy = _after(state, scols, prow, px, py, ch, n_balls)
            slip = abs((state[i, ov] - li * state[i, ow] * tx - wvx) * tx
                       + (state[i, ov + 1] - li * state[i, ow] * ty - wvy) * ty)
            cells[MEDIA_PART, cell, 0] += jn
            cells[MEDIA_PART, cell, 1] += jn * slip
            if rolling and jn > 0.0:
                mu = mu_r[mat[i], pmat[p]]
                if mu > 0.0:
                    ieff = inertia[i] * pinertia[p] / (inertia[i] + pinertia[p]) if free[p] else inertia[i]
                    mr = rolling_resistance_torque(mu, effective_radius(radii[i], kappa), jn / h,
                                                   state[i, ow] - state[prow, ow], ieff, h)
                    contrib[n_c], owner[n_c] = mr, i
                    n_c += 1
                    if free[p]:
                        contrib[n_c], owner[n_c] = -mr, prow
                        n_c += 1
            continue
        # part-part or part-wall: each contact point
        count = int(ai[k, icount])
        kind = PART_PART if (pa >= 0 and pb >= 0) else PART_WALL
        for q in range(count):
            ca, cb = (pa1, pb1) if q == 0 else (pa2, pb2)
            cx, cy = 0.5 * (af[k, ca] + af[k, cb]), 0.5 * (af[k, ca + 1] + af[k, cb + 1])
            share = jn / count
            va = _before(state, vel_prev, ox, a, cx, cy, ch, n_balls)
            vb = _before(state, vel_prev, ox, b, cx, cy, ch, n_balls)
            closing = max(0.0, (va[0] - vb[0]) * nx + (va[1] - vb[1]) * ny)
            ua = _after(state, scols, a, cx, cy, ch, n_balls)
            ub = _after(state, scols, b, cx, cy, ch, n_balls)
            slip = abs(-(ua[0] - ub[0]) * ny + (ua[1] - ub[1]) * nx)
            slip0 = abs(-(va[0] - vb[0]) * ny + (va[1] - vb[1]) * nx)
            if kind == PART_PART:
                ma = pmass[pa] if free[pa] else 0.0
                mb = pmass[pb] if free[pb] else 0.0
                mstar = ma * mb / (ma + mb) if (ma > 0.0 and mb > 0.0) else max(ma, mb)
            else:
                mstar = pmass[pa] if pa >= 0 else pmass[pb]
            for side in range(2):
                p = pa if side == 0 else pb
                if p < 0:
                    continue
                other = pb if side == 0 else pa
                if other < 0:
                    qx, qy = _to_body(cx, cy, ch)
                    other = nearest_surface(qx, qy, seg, bounds, conc, conv)
                _, _, _, _, feat, frac = _where_on(state, ox, oa, row[p], inner, start, rho, p, cx, cy)
                cell, s = _cell(fstart, cell0, ncell, fs0, flen, p, feat, frac)
                cells[kind, cell, 0] += share
                cells[kind, cell, 1] += share * slip
                if first and q == 0:
                    _row(plog, t, p, other, kind, cell, s, closing, slip0, mstar, cx, cy)
    lo, hi = n_balls + 1, n_balls + 1 + n_free
    work, ang = momentum_balance(state[lo:hi], scols, vel_prev[lo:hi], _in_body_order(pmass, free, row, lo, n_free),
                                 _in_body_order(pinertia, free, row, lo, n_free), n_free, gx, gy, h, ch)
    if rolling and n_c:
        extra = np.zeros(torque.shape[0])
        _sum_torques(contrib[:n_c], owner[:n_c], extra)
        for i in range(torque.shape[0]):
            torque[i] += extra[i]
    for p in range(n_p):
        r = row[p]
        vel_prev[r, 0] = state[r, ov]
        vel_prev[r, 1] = state[r, ov + 1]
        vel_prev[r, 2] = state[r, ow]
    return keep, work, -ang


@jit
def _in_body_order(values, free, row, lo, n_free):
    """(n_free,) the free parts' ``values`` (P,) in body order (rows lo .. lo + n_free - 1)."""
    out = np.zeros(n_free)
    for p in range(row.shape[0]):
        if free[p]:
            out[row[p] - lo] = values[p]
    return out
