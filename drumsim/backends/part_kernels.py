"""numba kernels of the Hertz backend for rigid parts: ball-part, part-wall and part-part contacts and
the parts' velocity-Verlet steps, called from :func:`drumsim.backends.hertz_kernels.run_steps` as
one argument ``parts`` that is their data or ``None`` (compiled out: a scene without parts pays
nothing).

Geometry is :func:`drumsim.geometry.rounded_polygon_distance` (compiled), in each part's own frame
(the paper's Table 1 surfaces: flat sides, convex rounded corners, sharp corners as vertices), with
the part's velocity and spin in the relative velocity; forces are the one contact law
:func:`drumsim.backends.hertz_kernels.contact_force`. Contacts found:

* ball-part: per part, the balls within its bounding circle + the skin (a candidate list rebuilt
  with the balls' Verlet list, or when a part has moved half the skin);
* part-wall (free parts): each corner of a part (a disc of the edge radius about an inner vertex)
  against every surface of the chamber (flat sides inside their ends, the drum, round obstacles),
  and each end of a chamber segment against the part's outline; a segment is two-sided (a lifter
  plate) and a corner is pushed back to the side it was on when it came within the segment's ends
  (a side decided by the part's centroid instead threw a plate's corner, met on a lifter bar's top
  while its centroid was beside the bar, through the "far" side at 400 m/s);
* part-part: each corner of one part against the other's outline (corner against corner once).

Their stiffness: a ball's R* as at walls (face: r; rounded corner 1/(1/r + 1/rho); sharp corner r);
a part's corner takes its edge radius, a sharp one :data:`drumsim.parts.SHARP_CORNER_STIFFNESS`
of the part's equal-area radius. Effective mass: translational, m_1 m_2 / (m_1 + m_2), a fixed part
infinite (as the impact energy 1/2 m* v_n^2 is defined everywhere in drumsim). Rolling resistance
acts on ball-part contacts only (it is a model of a rolling ball). A fixed part turns with the
chamber: its contact forces are the chamber's, counted in the chamber's work and angular impulse.

What the contacts do to each part is binned along its perimeter (:class:`drumsim.parts.PartCells`):
``log.cells[class, cell]`` accumulates the normal impulse sum F_n dt [N s] and the sliding work sum
F_n |v_t| dt [J] (v_t the slip speed at the contact), class 0 media-part, 1 part-part, 2 part-wall;
every contact that begins is a row of ``log.rows`` (:data:`ROW_COLUMNS`).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from . import hertz_kernels as _hk
from .compiled import jit as _jit
from .compiled import (body_from_lab, contact_lever, effective_radius, lab_from_body, perimeter_cell, record_impact,
                       rigid_point_velocity, rolling_resistance_torque, rounded_polygon_distance)

PART_CANDIDATES_FULL, PART_ROWS_FULL = 5, 6  # run_steps status codes, beyond hertz_kernels' own
MEDIA_PART, PART_PART, PART_WALL = 0, 1, 2  # part contact classes
ROW_COLUMNS = ("time", "part", "other", "kind", "cell", "s", "normal_speed", "tangential_speed", "effective_mass",
               "x", "y")

#: P parts, V inner vertices in all: state (x (P, 2) [m], v [m/s], th [rad], w [rad/s], f (P, 2)
#: [N then m/s^2], t [N m then rad/s^2], m [kg], inertia [kg m^2], free (uint8), mat), placement of
#: fixed parts ``place`` (P, 3) (body-frame x, y [m], angle [rad]), outline (``inner`` (V, 2),
#: ``start`` (P + 1,), ``rho``, ``krad`` stiffness radius of a corner, ``bound`` bounding radius
#: [m]), per step ``xt`` trial positions, ``vp``/``wp`` predicted velocities, ``x_ref`` positions
#: at the last candidate build
Body = namedtuple("Body", "x v th w f t m inertia free mat place inner start rho krad bound xt vp wp x_ref")
#: feature tables of all parts (drumsim.parts.SceneParts): fstart (P + 1,), cell0, ncell, fs0, flen
Tables = namedtuple("Tables", "fstart cell0 ncell fs0 flen")
#: contact lists and histories: ball candidates bn (P,), bi (P, K), bh (P K, H), bon (P, K);
#: corner-surface wh (P maxv S, H), won, wside (the side of a segment the corner is on: +-1, 0 unknown);
#: segment ends ``ends`` (E, 3): x, y [m, body frame] and the
#: id of a segment ending there (its material), eh (P E, H),
#: eon; corner-part ph (P P maxv, H), pon; ``maxv`` the most corners of a part
Contacts = namedtuple("Contacts", "bn bi bh bon wh won wside ends eh eon ph pon maxv")
#: cells (3, C, 2): per class and cell, normal impulse [N s] and sliding work [J]; rows (R, 11)
#: (ROW_COLUMNS), n (1,) rows written; sid0: the surface id of part 0 in impact rows; energy (1,)
#: [J] stored in part contacts at the last force evaluation
Log = namedtuple("Log", "cells rows n sid0 energy")
Parts = namedtuple("Parts", "body tables contacts log")


@_jit
def _row(log, t, p, other, kind, cell, s, vn, vt, mstar, x, y):
    k = log.n[0]
    if k < log.rows.shape[0]:
        rw = log.rows
        rw[k, 0], rw[k, 1], rw[k, 2], rw[k, 3], rw[k, 4], rw[k, 5] = t, p, other, kind, cell, s
        rw[k, 6], rw[k, 7], rw[k, 8], rw[k, 9], rw[k, 10] = vn, vt, mstar, x, y
    log.n[0] = k + 1


@_jit
def _cell_of(tables, p, feature, frac):
    f = tables.fstart[p] + feature
    return perimeter_cell(f, frac, tables.cell0, tables.ncell, tables.fs0, tables.flen)


@_jit
def _outline(body, p):
    return body.inner[body.start[p]:body.start[p + 1]], body.rho[p]


# --- poses and steps ---------------------------------------------------------------------------


@_jit
def fixed_poses(body, pose, x):
    """Fixed parts at the chamber ``pose``: positions into x (P, 2), angles, velocities (also the
    predicted ones) in ``body``."""
    ang = math.atan2(pose.s, pose.c)
    for p in range(body.m.shape[0]):
        if body.free[p]:
            continue
        lx, ly = lab_from_body(body.place[p, 0], body.place[p, 1], pose.c, pose.s)
        x[p, 0], x[p, 1] = pose.ox + lx, pose.oy + ly
        body.th[p] = ang + body.place[p, 2]
        vx, vy = rigid_point_velocity(x[p, 0], x[p, 1], pose.ox, pose.oy, pose.vx, pose.vy, pose.om)
        body.v[p, 0], body.v[p, 1], body.w[p] = vx, vy, pose.om
        body.vp[p, 0], body.vp[p, 1], body.wp[p] = vx, vy, pose.om


@_jit
def drift_trial(body, dt, pose):
    """Positions after the step into body.xt: free parts x + dt v + dt^2/2 a, fixed ones at ``pose``."""
    for p in range(body.m.shape[0]):
        if body.free[p]:
            body.xt[p, 0] = body.x[p, 0] + dt * (body.v[p, 0] + 0.5 * dt * body.f[p, 0])
            body.xt[p, 1] = body.x[p, 1] + dt * (body.v[p, 1] + 0.5 * dt * body.f[p, 1])
    fixed_poses(body, pose, body.xt)


@_jit
def kick_drift(body, dt, pose):
    """As hertz_kernels.kick_drift for the free parts; fixed parts go to ``pose``."""
    for p in range(body.m.shape[0]):
        if not body.free[p]:
            continue
        body.v[p, 0] += 0.5 * dt * body.f[p, 0]
        body.v[p, 1] += 0.5 * dt * body.f[p, 1]
        body.w[p] += 0.5 * dt * body.t[p]
        body.vp[p, 0] = body.v[p, 0] + 0.5 * dt * body.f[p, 0]
        body.vp[p, 1] = body.v[p, 1] + 0.5 * dt * body.f[p, 1]
        body.wp[p] = body.w[p] + 0.5 * dt * body.t[p]
        body.x[p, 0] = body.xt[p, 0]
        body.x[p, 1] = body.xt[p, 1]
        body.th[p] += dt * body.w[p]
    fixed_poses(body, pose, body.x)


@_jit
def kick(body, dt):
    for p in range(body.m.shape[0]):
        if body.free[p]:
            body.v[p, 0] += 0.5 * dt * body.f[p, 0]
            body.v[p, 1] += 0.5 * dt * body.f[p, 1]
            body.w[p] += 0.5 * dt * body.t[p]


# --- candidate lists -------------------------------------------------------------------------------


@_jit
def build_candidates(x, r, skin, body, con):
    """Per part the balls within its bounding circle + r + skin of its trial position (body.xt),
    history carried over by ball index. False if a part has more than ``con.bi`` has columns."""
    kc = con.bi.shape[1]
    nh = con.bh.shape[1]
    new_i = np.empty(kc, np.int64)
    new_h = np.empty((kc, nh))
    new_on = np.empty(kc, np.uint8)
    for p in range(body.m.shape[0]):
        c = 0
        q = 0
        old_n = con.bn[p]
        for i in range(x.shape[0]):
            dx, dy = x[i, 0] - body.xt[p, 0], x[i, 1] - body.xt[p, 1]
            cut = r[i] + body.bound[p] + skin
            if dx * dx + dy * dy >= cut * cut:
                continue
            if c >= kc:
                body.x_ref[p, 0] = 1e30  # rebuild again once there is room
                return False
            while q < old_n and con.bi[p, q] < i:
                q += 1
            found = q < old_n and con.bi[p, q] == i
            new_i[c] = i
            for k in range(nh):
                new_h[c, k] = con.bh[p * kc + q, k] if found else 0.0
            new_on[c] = con.bon[p, q] if found else 0
            c += 1
        for q in range(c):
            con.bi[p, q] = new_i[q]
            for k in range(nh):
                con.bh[p * kc + q, k] = new_h[q, k]
            con.bon[p, q] = new_on[q]
        con.bn[p] = c
        body.x_ref[p, 0], body.x_ref[p, 1] = body.xt[p, 0], body.xt[p, 1]
    return True


@_jit
def upkeep(x, r, skin, pose, dt, parts, rebuilt, imp_n, imp_cap, imp_room):
    """Step part (1) for parts: trial positions; the ball candidates rebuilt when the balls' list was
    (``rebuilt``) or a part has moved half the skin since; room for the step's rows. Returns a
    run_steps status code (hertz_kernels.DONE, IMPACTS_FULL, PART_CANDIDATES_FULL, PART_ROWS_FULL)."""
    body, con, log = parts.body, parts.contacts, parts.log
    drift_trial(body, dt, pose)
    limit2 = (0.5 * skin) ** 2
    need = rebuilt
    for p in range(body.m.shape[0]):
        dx, dy = body.xt[p, 0] - body.x_ref[p, 0], body.xt[p, 1] - body.x_ref[p, 1]
        if dx * dx + dy * dy > limit2:
            need = True
    if need and not build_candidates(x, r, skin, body, con):
        return PART_CANDIDATES_FULL
    listed = 0
    for p in range(body.m.shape[0]):
        listed += con.bn[p]
    if imp_n[0] + imp_room + listed > imp_cap:
        return _hk.IMPACTS_FULL
    if log.n[0] + listed + con.won.shape[0] + con.eon.shape[0] + 2 * con.pon.shape[0] > log.rows.shape[0]:
        return PART_ROWS_FULL
    return _hk.DONE


# --- forces ----------------------------------------------------------------------------------------


@_jit
def _push(body, p, fx, fy, px, py, couple):
    """Force (fx, fy) [N] on free part p at the lab point (px, py), plus a couple [N m]."""
    body.f[p, 0] += fx
    body.f[p, 1] += fy
    body.t[p] += (px - body.x[p, 0]) * fy - (py - body.x[p, 1]) * fx + couple


@_jit
def _chamber(diag, pose, fx, fy, px, py, vx, vy, couple, dt):
    """The chamber (or a part fixed to it) pushes with (fx, fy) [N] at (px, py) moving at (vx, vy),
    and a couple [N m]: its work and the angular impulse on it (as hertz_kernels.wall_contacts)."""
    diag[0] += (fx * vx + fy * vy + couple * pose.om) * dt
    diag[1] -= ((px - pose.ox) * fy - (py - pose.oy) * fx + couple) * dt


@_jit
def ball_part_contacts(t, dt, b, v, w, pose, normal, fric, mur, parts, log):
    """Ball-part forces at time t on the balls (b.acc, b.alpha) and the free parts (body.f, body.t),
    with the balls' velocities v, w and the parts' predicted ones; new contacts are impact rows (class
    ball-part, j = sid0 + part) and part rows; the cells get F_n dt and F_n |v_t| dt."""
    body, tables, con, plog = parts.body, parts.tables, parts.contacts, parts.log
    x, r, m, mat, inertia, acc, alpha = b.x, b.r, b.m, b.mat, b.inertia, b.acc, b.alpha
    diag, imp, imp_n = log.diag, log.imp, log.imp_n
    kc = con.bi.shape[1]
    for p in range(body.m.shape[0]):
        verts, rho = _outline(body, p)
        cp, sp = math.cos(body.th[p]), math.sin(body.th[p])
        free = body.free[p] != 0
        big_m, big_i = body.m[p], body.inertia[p]
        X, Y = body.x[p, 0], body.x[p, 1]
        for q in range(con.bn[p]):
            i = con.bi[p, q]
            row = p * kc + q
            bx, by = body_from_lab(x[i, 0], x[i, 1], cp, sp, X, Y)
            d, nbx, nby, curv, feat, frac = rounded_polygon_distance(bx, by, verts, rho)
            delta = r[i] - d
            if delta <= 0.0:
                con.bon[p, q] = 0
                con.bh[row, 0] = 0.0
                continue
            nx, ny = lab_from_body(nbx, nby, cp, sp)  # from the part into the ball
            tx, ty = -ny, nx
            li = contact_lever(r[i], delta)
            px, py = x[i, 0] - li * nx, x[i, 1] - li * ny
            pvx, pvy = rigid_point_velocity(px, py, X, Y, body.vp[p, 0], body.vp[p, 1], body.wp[p])
            ux = v[i, 0] - li * w[i] * tx - pvx
            uy = v[i, 1] - li * w[i] * ty - pvy
            vn = ux * nx + uy * ny
            vt = ux * tx + uy * ty
            a, c = mat[i], body.mat[p]
            rstar = effective_radius(r[i], curv)
            mstar = m[i] * big_m / (m[i] + big_m) if free else m[i]
            cell, s = _cell_of(tables, p, feat, frac)
            if con.bon[p, q] == 0:
                con.bon[p, q] = 1
                record_impact(imp, imp_n, t, i, plog.sid0 + p, 2, -vn, px, py)
                _row(plog, t, p, i, MEDIA_PART, cell, s, -vn, abs(vt), mstar, px, py)
            fn, ft = _hk.contact_force(con.bh, row, delta, vn, vt, rstar, mstar, a, c, normal, fric, dt, False, None)
            plog.energy[0] += _hk.contact_energy(delta, con.bh[row, 0], rstar, a, c, normal, fric)
            fx, fy = fn * nx + ft * tx, fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            alpha[i] -= li * ft
            mr = 0.0
            if mur is not None:
                ieff = inertia[i] * big_i / (inertia[i] + big_i) if free else inertia[i]
                mr = rolling_resistance_torque(mur[a, c], rstar, fn, w[i] - body.wp[p], ieff, dt)
                alpha[i] += mr
            if free:
                _push(body, p, -fx, -fy, px, py, -mr)
            else:
                _chamber(diag, pose, fx, fy, px, py, pvx, pvy, mr, dt)
            plog.cells[MEDIA_PART, cell, 0] += fn * dt
            plog.cells[MEDIA_PART, cell, 1] += fn * abs(vt) * dt
            if delta > diag[2] * r[i]:
                diag[2] = delta / r[i]


@_jit
def _corner_force(t, dt, body, tables, plog, normal, fric, h, idx, p, delta, nx, ny, cx, cy, ovx, ovy,
                  rstar, mstar, mat_other, kind, other):
    """Force (fx, fy) [N] on part p from a contact at the lab point (cx, cy) with normal (nx, ny)
    into p, overlap delta, the other side's point moving at (ovx, ovy): history row ``h[idx]``,
    p's cell. Returns (fx, fy, v_n, v_t, cell, s): the force, the normal and tangential speeds
    [m/s], and where on p's perimeter the contact is (cell id, arc length s [m])."""
    pvx, pvy = rigid_point_velocity(cx, cy, body.x[p, 0], body.x[p, 1], body.vp[p, 0], body.vp[p, 1], body.wp[p])
    tx, ty = -ny, nx
    ux, uy = pvx - ovx, pvy - ovy
    vn = ux * nx + uy * ny
    vt = ux * tx + uy * ty
    verts, rho = _outline(body, p)
    bx, by = body_from_lab(cx, cy, math.cos(body.th[p]), math.sin(body.th[p]), body.x[p, 0], body.x[p, 1])
    _, _, _, _, feat, frac = rounded_polygon_distance(bx, by, verts, rho)
    cell, s = _cell_of(tables, p, feat, frac)
    a = body.mat[p]
    fn, ft = _hk.contact_force(h, idx, delta, vn, vt, rstar, mstar, a, mat_other, normal, fric, dt, False, None)
    plog.energy[0] += _hk.contact_energy(delta, h[idx, 0], rstar, a, mat_other, normal, fric)
    plog.cells[kind, cell, 0] += fn * dt
    plog.cells[kind, cell, 1] += fn * abs(vt) * dt
    return fn * nx + ft * tx, fn * ny + ft * ty, vn, vt, cell, s


@_jit
def _wall_hit(t, dt, pose, body, tables, plog, normal, fric, h, on, idx, p, delta, nx, ny, cx, cy, curv, surf_mat,
              sid, diag):
    """A contact of free part p with the chamber's surface ``sid`` at (cx, cy), normal (nx, ny) into
    the part: the force on the part, the part row if new, the chamber's work and angular impulse."""
    wvx, wvy = rigid_point_velocity(cx, cy, pose.ox, pose.oy, pose.vx, pose.vy, pose.om)
    fx, fy, vn, vt, cell, s = _corner_force(t, dt, body, tables, plog, normal, fric, h, idx, p, delta, nx, ny, cx, cy,
                                            wvx, wvy, effective_radius(body.krad[p], curv), body.m[p], surf_mat[sid],
                                            PART_WALL, sid)
    if on[idx] == 0:
        on[idx] = 1
        _row(plog, t, p, sid, PART_WALL, cell, s, -vn, abs(vt), body.m[p], cx, cy)
    _push(body, p, fx, fy, cx, cy, 0.0)
    _chamber(diag, pose, fx, fy, cx, cy, wvx, wvy, 0.0, dt)


@_jit
def part_wall_contacts(t, dt, pose, normal, fric, walls, parts, log):
    """Free parts against the chamber's surfaces (module docstring), forces into body.f, body.t,
    the chamber's work and angular impulse into log.diag."""
    body, tables, con, plog = parts.body, parts.tables, parts.contacts, parts.log
    seg, conc, conv, surf_mat = walls.seg, walls.conc, walls.conv, walls.surf_mat
    ns, nc = seg.shape[0], conc.shape[0]
    n_s = ns + nc + conv.shape[0]
    maxv = con.maxv
    c_, s_ = pose.c, pose.s
    for p in range(body.m.shape[0]):
        if not body.free[p]:
            continue
        verts, rho = _outline(body, p)
        cp, sp = math.cos(body.th[p]), math.sin(body.th[p])
        X, Y = body.x[p, 0], body.x[p, 1]
        for k in range(verts.shape[0]):
            lx, ly = lab_from_body(verts[k, 0], verts[k, 1], cp, sp)
            vx_, vy_ = X + lx, Y + ly
            bx, by = body_from_lab(vx_, vy_, c_, s_, pose.ox, pose.oy)
            for sid in range(n_s):
                idx = (p * maxv + k) * n_s + sid
                d, nbx, nby, curv = math.inf, 0.0, 0.0, 0.0
                if sid < ns:
                    ax, ay = seg[sid, 0], seg[sid, 1]
                    ex, ey = seg[sid, 2] - ax, seg[sid, 3] - ay
                    ll = ex * ex + ey * ey
                    u = ((bx - ax) * ex + (by - ay) * ey) / ll
                    if 0.0 < u < 1.0:  # an end is found by the end-point pass
                        # segments are two-sided (a lifter plate): a corner keeps the side it was on
                        # when it came within the segment's ends, so that one crossing the line (a
                        # sharp corner does, by a step) is pushed back, never through
                        lnx, lny = -ey / math.sqrt(ll), ex / math.sqrt(ll)
                        d = (bx - ax) * lnx + (by - ay) * lny
                        if con.wside[idx] == 0:
                            con.wside[idx] = 1 if d >= 0.0 else -1
                        side = con.wside[idx]
                        d, nbx, nby = side * d, side * lnx, side * lny
                    else:
                        con.wside[idx] = 0
                elif sid < ns + nc:
                    q = sid - ns
                    dx, dy = conc[q, 0] - bx, conc[q, 1] - by
                    rr = math.sqrt(dx * dx + dy * dy)
                    if rr > 0.0:
                        d, nbx, nby, curv = conc[q, 2] - rr, dx / rr, dy / rr, -1.0 / conc[q, 2]
                else:
                    q = sid - ns - nc
                    dx, dy = bx - conv[q, 0], by - conv[q, 1]
                    rr = math.sqrt(dx * dx + dy * dy)
                    if rr > 0.0:
                        d, nbx, nby, curv = rr - conv[q, 2], dx / rr, dy / rr, 1.0 / conv[q, 2]
                delta = rho - d
                if delta <= 0.0:
                    con.won[idx] = 0
                    con.wh[idx, 0] = 0.0
                    continue
                nx, ny = lab_from_body(nbx, nby, c_, s_)  # from the wall into the part
                cx, cy = vx_ - contact_lever(rho, delta) * nx, vy_ - contact_lever(rho, delta) * ny
                _wall_hit(t, dt, pose, body, tables, plog, normal, fric, con.wh, con.won, idx, p, delta, nx, ny,
                          cx, cy, curv, surf_mat, sid, log.diag)
        # the ends of the chamber's segments (vertices of radius 0) against the outline
        for e in range(con.ends.shape[0]):
            idx = p * con.ends.shape[0] + e
            lx, ly = lab_from_body(con.ends[e, 0], con.ends[e, 1], c_, s_)
            ex_, ey_ = pose.ox + lx, pose.oy + ly
            bx, by = body_from_lab(ex_, ey_, cp, sp, X, Y)
            d, nbx, nby, curv, feat, frac = rounded_polygon_distance(bx, by, verts, rho)
            delta = -d
            if delta <= 0.0:
                con.eon[idx] = 0
                con.eh[idx, 0] = 0.0
                continue
            ox_, oy_ = lab_from_body(nbx, nby, cp, sp)  # the part's outward normal
            nx, ny = -ox_, -oy_
            cx, cy = ex_ + 0.5 * delta * ox_, ey_ + 0.5 * delta * oy_
            # the wall's material is that of the first segment ending here (sid kept in column 2)
            _wall_hit(t, dt, pose, body, tables, plog, normal, fric, con.eh, con.eon, idx, p, delta, nx, ny,
                      cx, cy, curv, surf_mat, np.int64(con.ends[e, 2]), log.diag)


@_jit
def part_part_contacts(t, dt, pose, normal, fric, parts, log):
    """Each corner of part a against the outline of part b (a corner against a corner is counted in
    the pass of the lower-numbered part only), at least one of them free."""
    body, tables, con, plog = parts.body, parts.tables, parts.contacts, parts.log
    n_p = body.m.shape[0]
    maxv = con.maxv
    for a in range(n_p):
        va, ra = _outline(body, a)
        ca, sa = math.cos(body.th[a]), math.sin(body.th[a])
        for b in range(n_p):
            if a == b or not (body.free[a] or body.free[b]):
                continue
            base = (a * n_p + b) * maxv
            dx, dy = body.x[a, 0] - body.x[b, 0], body.x[a, 1] - body.x[b, 1]
            reach = body.bound[a] + body.bound[b]
            if dx * dx + dy * dy > reach * reach:
                for k in range(va.shape[0]):
                    con.pon[base + k] = 0
                    con.ph[base + k, 0] = 0.0
                continue
            vb, rb = _outline(body, b)
            cb, sb = math.cos(body.th[b]), math.sin(body.th[b])
            for k in range(va.shape[0]):
                idx = base + k
                lx, ly = lab_from_body(va[k, 0], va[k, 1], ca, sa)
                wx, wy = body.x[a, 0] + lx, body.x[a, 1] + ly
                bx, by = body_from_lab(wx, wy, cb, sb, body.x[b, 0], body.x[b, 1])
                d, nbx, nby, curv, feat, frac = rounded_polygon_distance(bx, by, vb, rb)
                delta = ra - d
                if delta <= 0.0 or (a > b and feat >= vb.shape[0]):
                    con.pon[idx] = 0
                    con.ph[idx, 0] = 0.0
                    continue
                nx, ny = lab_from_body(nbx, nby, cb, sb)  # from b into a
                cx, cy = wx - contact_lever(ra, delta) * nx, wy - contact_lever(ra, delta) * ny
                bvx, bvy = rigid_point_velocity(cx, cy, body.x[b, 0], body.x[b, 1], body.vp[b, 0], body.vp[b, 1],
                                                body.wp[b])
                if body.free[a] and body.free[b]:
                    mstar = body.m[a] * body.m[b] / (body.m[a] + body.m[b])
                else:
                    mstar = body.m[a] if body.free[a] else body.m[b]
                fx, fy, vn, vt, cell, s = _corner_force(
                    t, dt, body, tables, plog, normal, fric, con.ph, idx, a, delta, nx, ny, cx, cy, bvx, bvy,
                    effective_radius(body.krad[a], curv), mstar, body.mat[b], PART_PART, b)
                cell_b, s_b = _cell_of(tables, b, feat, frac)
                fn = fx * nx + fy * ny
                plog.cells[PART_PART, cell_b, 0] += fn * dt
                plog.cells[PART_PART, cell_b, 1] += fn * abs(vt) * dt
                if con.pon[idx] == 0:
                    con.pon[idx] = 1
                    _row(plog, t, a, b, PART_PART, cell, s, -vn, abs(vt), mstar, cx, cy)
                    _row(plog, t, b, a, PART_PART, cell_b, s_b, -vn, abs(vt), mstar, cx, cy)
                if body.free[a]:
                    _push(body, a, fx, fy, cx, cy, 0.0)
                else:
                    avx, avy = rigid_point_velocity(cx, cy, pose.ox, pose.oy, pose.vx, pose.vy, pose.om)
                    _chamber(log.diag, pose, -fx, -fy, cx, cy, avx, avy, 0.0, dt)
                if body.free[b]:
                    _push(body, b, -fx, -fy, cx, cy, 0.0)
                else:
                    _chamber(log.diag, pose, fx, fy, cx, cy, bvx, bvy, 0.0, dt)


@_jit
def forces(t, dt, b, v, w, pose, gx, gy, normal, fric, mur, walls, parts, log):
    """Step part (3) for parts, between the balls' wall contacts and their accelerations: gravity on
    the free parts, ball-part, part-wall and part-part contacts, the parts' accelerations."""
    body = parts.body
    parts.log.energy[0] = 0.0
    for p in range(body.m.shape[0]):
        body.f[p, 0] = body.m[p] * gx if body.free[p] else 0.0
        body.f[p, 1] = body.m[p] * gy if body.free[p] else 0.0
        body.t[p] = 0.0
    ball_part_contacts(t, dt, b, v, w, pose, normal, fric, mur, parts, log)
    part_wall_contacts(t, dt, pose, normal, fric, walls, parts, log)
    part_part_contacts(t, dt, pose, normal, fric, parts, log)
    for p in range(body.m.shape[0]):
        if body.free[p]:
            body.f[p, 0] /= body.m[p]
            body.f[p, 1] /= body.m[p]
            body.t[p] /= body.inertia[p]
