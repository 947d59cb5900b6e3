"""numba kernels of the Hertz backend: neighbour lists, contact forces, velocity-Verlet steps.

The physics is not written here: the kernels call the numba-compiled copies (in
:mod:`drumsim.backends.compiled`, shared with the pymunk backend) of the plain functions in
:mod:`drumsim.effects` (Hertz, Mindlin, rolling) and :mod:`drumsim.geometry` (distances to flat,
concave and convex surfaces). This module only arranges the loops.

Data layout (N balls, S + C + K surfaces, P listed pairs):

* ball arrays: ``x`` (N, 2) [m], ``v`` (N, 2) [m/s], ``th`` (N,) [rad], ``w`` (N,) [rad/s],
  ``acc`` (N, 2) [m/s^2], ``alpha`` (N,) [rad/s^2], ``r``, ``m``, ``inertia``, ``mat`` (N,)
* pair tables over materials (M, M): ``estar`` E* [Pa], ``gstar`` G* [Pa], ``gamma`` (Tsuji damping,
  dimensionless), ``mu``, ``mur``
* half neighbour list (Verlet list with a skin): pairs i < j in rows, ``nb_start`` (N + 1,),
  ``nb_j`` (P,), with per-pair history ``nb_xi`` [m] (tangential spring) and ``nb_on`` (in contact)
* wall candidates per ball: ``wc_n`` (N,), ``wc_s`` (N, KW) surface ids, ``wc_xi``, ``wc_on``
"""
from __future__ import annotations

import math

import numpy as np

from .compiled import jit as _jit
from .compiled import (
    damping_coefficient,
    effective_radius,
    hertz_elastic_energy,
    hertz_normal_force,
    hertz_stiffness,
    mindlin_stiffness,
    record_impact,
    rolling_resistance_torque,
    surface_contact,
    tangential_damping,
    tangential_force,
)

# status codes returned by run_steps
DONE, REBUILD_OVERFLOW, IMPACTS_FULL, WALLS_OVERFLOW = 0, 1, 2, 3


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
def carry_history(old_start, old_j, old_xi, old_on, new_start, new_j, new_xi, new_on):
    """Copy each surviving pair's history from the old list to the new one (rows sorted by j)."""
    n = new_start.shape[0] - 1
    for i in range(n):
        p, pe = old_start[i], old_start[i + 1]
        for q in range(new_start[i], new_start[i + 1]):
            j = new_j[q]
            while p < pe and old_j[p] < j:
                p += 1
            if p < pe and old_j[p] == j:
                new_xi[q] = old_xi[p]
                new_on[q] = old_on[p]
            else:
                new_xi[q] = 0.0
                new_on[q] = 0


@_jit
def build_walls(xb, r, skin, seg, conc, conv, wc_n, wc_s, wc_xi, wc_on):
    """Per ball, the surfaces within reach (distance < r + skin, body frame), history carried
    over by surface id. Returns False if a ball has more candidates than ``wc_s`` has columns."""
    n = xb.shape[0]
    kw = wc_s.shape[1]
    ns = seg.shape[0] + conc.shape[0] + conv.shape[0]
    new_s = np.empty(kw, np.int64)
    new_xi = np.empty(kw)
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
                new_xi[c] = 0.0
                new_on[c] = 0
                for q in range(wc_n[i]):
                    if wc_s[i, q] == s:
                        new_xi[c] = wc_xi[i, q]
                        new_on[c] = wc_on[i, q]
                c += 1
        for q in range(c):
            wc_s[i, q] = new_s[q]
            wc_xi[i, q] = new_xi[q]
            wc_on[i, q] = new_on[q]
        wc_n[i] = c
    return ok


@_jit
def contact_forces(delta, vn, vt, xi, rstar, mstar, estar, gstar, gamma, mu, friction_on, dt):
    """Normal and tangential force [N] of one contact and its updated history [m]: the one place
    where the effect functions are put together, for ball-ball and ball-wall contacts alike."""
    n0 = hertz_stiffness(estar, rstar)
    fn = hertz_normal_force(delta, vn, n0, damping_coefficient(gamma, mstar, n0))
    if not friction_on:
        return fn, 0.0, xi
    kt = mindlin_stiffness(gstar, rstar, delta)
    ft, xi = tangential_force(xi + vt * dt, vt, kt, tangential_damping(gamma, mstar, kt), mu, fn)
    return fn, ft, xi


@_jit
def contact_energy(delta, xi, rstar, estar, gstar, friction_on):
    """Energy [J] stored in one contact's Hertz spring and (with friction) its Mindlin spring."""
    e = hertz_elastic_energy(delta, hertz_stiffness(estar, rstar))
    if friction_on:
        e += 0.5 * mindlin_stiffness(gstar, rstar, delta) * xi * xi
    return e


@_jit
def compute_forces(t, dt, x, v, w, r, m, inertia, mat,
                   estar, gstar, gamma, mu, mur,
                   nb_start, nb_j, nb_xi, nb_on,
                   seg, conc, conv, surf_mat, surf_class,
                   wc_n, wc_s, wc_xi, wc_on,
                   ang, offx, offy, om, vcx, vcy,
                   gx, gy, friction_on, rolling_on,
                   acc, alpha, imp, imp_n, diag):
    # ang, offx, offy, om, vcx, vcy: chamber angle [rad], centre [m], angular velocity [rad/s],
    # centre velocity [m/s] at time t
    """Forces at time t: fills acc (N, 2) [m/s^2] and alpha (N,) [rad/s^2], updates contact
    history, records new contacts in ``imp`` and adds to ``diag``: [0] work by the chamber [J],
    [1] angular impulse on the chamber [N m s], [2] largest overlap / radius seen."""
    n = x.shape[0]
    for i in range(n):
        acc[i, 0] = m[i] * gx
        acc[i, 1] = m[i] * gy
        alpha[i] = 0.0
    # ball-ball
    for i in range(n):
        for q in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[q]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            rs = r[i] + r[j]
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                nb_on[q] = 0
                nb_xi[q] = 0.0
                continue
            d = math.sqrt(d2)
            delta = rs - d
            nx, ny = dx / d, dy / d  # from j into i
            tx, ty = -ny, nx
            # levers to the contact point, mid-overlap (so that angular momentum is conserved)
            li, lj = r[i] - 0.5 * delta, r[j] - 0.5 * delta
            # contact-point velocity of i relative to j; w x (-l n) = -l w t, w x (l n) = l w t
            ux = v[i, 0] - v[j, 0] - (li * w[i] + lj * w[j]) * tx
            uy = v[i, 1] - v[j, 1] - (li * w[i] + lj * w[j]) * ty
            vn = ux * nx + uy * ny
            vt = ux * tx + uy * ty
            if nb_on[q] == 0:
                nb_on[q] = 1
                record_impact(imp, imp_n, t, i, j, 0, -vn, x[i, 0] - li * nx, x[i, 1] - li * ny)
            a, b = mat[i], mat[j]
            rstar = effective_radius(r[i], 1.0 / r[j])
            fn, ft, nb_xi[q] = contact_forces(delta, vn, vt, nb_xi[q], rstar, m[i] * m[j] / (m[i] + m[j]),
                                              estar[a, b], gstar[a, b], gamma[a, b], mu[a, b], friction_on, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            acc[j, 0] -= fx
            acc[j, 1] -= fy
            alpha[i] -= li * ft
            alpha[j] -= lj * ft
            if rolling_on:
                ieff = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
                mr = rolling_resistance_torque(mur[a, b], rstar, fn, w[i] - w[j], ieff, dt)
                alpha[i] += mr
                alpha[j] -= mr
            if delta > diag[2] * min(r[i], r[j]):
                diag[2] = delta / min(r[i], r[j])
    # ball-wall, in the chamber's body frame
    c, s = math.cos(ang), math.sin(ang)
    for i in range(n):
        if wc_n[i] == 0:
            continue
        rx, ry = x[i, 0] - offx, x[i, 1] - offy
        bx, by = c * rx + s * ry, -s * rx + c * ry
        for q in range(wc_n[i]):
            sid = wc_s[i, q]
            dist, nbx, nby, curv = surface_contact(bx, by, sid, seg, conc, conv)
            delta = r[i] - dist
            if delta <= 0.0:
                wc_on[i, q] = 0
                wc_xi[i, q] = 0.0
                continue
            nx, ny = c * nbx - s * nby, s * nbx + c * nby  # normal in the lab frame
            tx, ty = -ny, nx
            li = r[i] - 0.5 * delta  # lever to the contact point, mid-overlap
            px, py = x[i, 0] - li * nx, x[i, 1] - li * ny
            wvx = vcx - om * (py - offy)  # wall material velocity at the contact point
            wvy = vcy + om * (px - offx)
            ux = v[i, 0] - li * w[i] * tx - wvx
            uy = v[i, 1] - li * w[i] * ty - wvy
            vn = ux * nx + uy * ny
            vt = ux * tx + uy * ty
            if wc_on[i, q] == 0:
                wc_on[i, q] = 1
                record_impact(imp, imp_n, t, i, sid, surf_class[sid], -vn, px, py)
            a, b = mat[i], surf_mat[sid]
            rstar = effective_radius(r[i], curv)
            fn, ft, wc_xi[i, q] = contact_forces(delta, vn, vt, wc_xi[i, q], rstar, m[i], estar[a, b],
                                                 gstar[a, b], gamma[a, b], mu[a, b], friction_on, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            alpha[i] -= li * ft
            diag[0] += (fx * wvx + fy * wvy) * dt
            diag[1] -= ((px - offx) * fy - (py - offy) * fx) * dt
            if rolling_on:
                mr = rolling_resistance_torque(mur[a, b], rstar, fn, w[i] - om, inertia[i], dt)
                alpha[i] += mr
                # the wall's couple on the ball: its reaction turns the chamber back, and the
                # drive does work mr om on it
                diag[0] += mr * om * dt
                diag[1] -= mr * dt
            if delta > diag[2] * r[i]:
                diag[2] = delta / r[i]
    for i in range(n):
        acc[i, 0] /= m[i]
        acc[i, 1] /= m[i]
        alpha[i] /= inertia[i]


@_jit
def body_positions(x, ang, offx, offy, xb):
    c, s = math.cos(ang), math.sin(ang)
    for i in range(x.shape[0]):
        rx, ry = x[i, 0] - offx, x[i, 1] - offy
        xb[i, 0] = c * rx + s * ry
        xb[i, 1] = -s * rx + c * ry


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
def elastic_energy(x, r, mat, estar, gstar, nb_start, nb_j, nb_xi, seg, conc, conv, surf_mat,
                   wc_n, wc_s, wc_xi, ang, offx, offy, friction_on):
    """Energy [J] stored in the normal (Hertz) and tangential (Mindlin) springs of all contacts."""
    e = 0.0
    n = x.shape[0]
    for i in range(n):
        for q in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[q]
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            delta = r[i] + r[j] - math.sqrt(dx * dx + dy * dy)
            if delta > 0.0:
                e += contact_energy(delta, nb_xi[q], effective_radius(r[i], 1.0 / r[j]),
                                    estar[mat[i], mat[j]], gstar[mat[i], mat[j]], friction_on)
    c, s = math.cos(ang), math.sin(ang)
    for i in range(n):
        rx, ry = x[i, 0] - offx, x[i, 1] - offy
        bx, by = c * rx + s * ry, -s * rx + c * ry
        for q in range(wc_n[i]):
            sid = wc_s[i, q]
            dist, _, _, curv = surface_contact(bx, by, sid, seg, conc, conv)
            delta = r[i] - dist
            if delta > 0.0:
                e += contact_energy(delta, wc_xi[i, q], effective_radius(r[i], curv),
                                    estar[mat[i], surf_mat[sid]], gstar[mat[i], surf_mat[sid]], friction_on)
    return e


@_jit
def run_steps(n_steps, t0, dt, times_ang, times_offx, times_offy, times_om, times_vx, times_vy,
              x, v, th, w, acc, alpha, r, m, inertia, mat,
              estar, gstar, gamma, mu, mur,
              nb_start, nb_j, nb_xi, nb_on, x_ref, xb, xb_ref, skin, use_cells,
              seg, conc, conv, surf_mat, surf_class, wc_n, wc_s, wc_xi, wc_on,
              gx, gy, friction_on, rolling_on, imp, imp_n, diag,
              tmp_start, tmp_j, tmp_xi, tmp_on, xt, vp, wp, counters):
    """Up to ``n_steps`` velocity-Verlet steps; chamber pose and velocity of step k (at time
    t0 + (k + 1) dt) come from the ``times_*`` arrays.

    Returns (steps done, status). ``counters`` [0] counts neighbour-list rebuilds, [1] holds the
    number of listed pairs. A step is never left half done: on REBUILD_OVERFLOW (the pair list
    needs more room), WALLS_OVERFLOW (a ball has more wall candidates than ``wc_s`` has
    columns) or IMPACTS_FULL, the state is that after the last completed step.
    """
    limit2 = (0.5 * skin) ** 2
    n = x.shape[0]
    for k in range(n_steps):
        t = t0 + (k + 1) * dt
        ang, offx, offy = times_ang[k], times_offx[k], times_offy[k]
        # 1. drift to t (positions only) into a trial, to decide on a rebuild before moving
        for i in range(n):
            xt[i, 0] = x[i, 0] + dt * (v[i, 0] + 0.5 * dt * acc[i, 0])
            xt[i, 1] = x[i, 1] + dt * (v[i, 1] + 0.5 * dt * acc[i, 1])
        body_positions(xt, ang, offx, offy, xb)
        if needs_rebuild(xt, x_ref, xb, xb_ref, limit2):
            if use_cells:
                np_ = build_pairs_cells(xt, r, skin, tmp_start, tmp_j)
            else:
                np_ = build_pairs_brute(xt, r, skin, tmp_start, tmp_j)
            if np_ < 0:
                counters[1] = -np_
                return k, REBUILD_OVERFLOW
            carry_history(nb_start, nb_j, nb_xi, nb_on, tmp_start, tmp_j, tmp_xi, tmp_on)
            nb_start[:] = tmp_start
            nb_j[:np_] = tmp_j[:np_]
            nb_xi[:np_] = tmp_xi[:np_]
            nb_on[:np_] = tmp_on[:np_]
            if not build_walls(xb, r, skin, seg, conc, conv, wc_n, wc_s, wc_xi, wc_on):
                return k, WALLS_OVERFLOW
            x_ref[:, :] = xt
            xb_ref[:, :] = xb
            counters[0] += 1
            counters[1] = np_
        if imp_n[0] + nb_start[n] + n * wc_s.shape[1] > imp.shape[0]:
            return k, IMPACTS_FULL
        # 2. half kick, drift; predict the velocities at t (second order) for the
        #    velocity-dependent forces: v(t) ~ v(t - dt/2) + dt/2 a(t - dt)
        for i in range(n):
            v[i, 0] += 0.5 * dt * acc[i, 0]
            v[i, 1] += 0.5 * dt * acc[i, 1]
            w[i] += 0.5 * dt * alpha[i]
            vp[i, 0] = v[i, 0] + 0.5 * dt * acc[i, 0]
            vp[i, 1] = v[i, 1] + 0.5 * dt * acc[i, 1]
            wp[i] = w[i] + 0.5 * dt * alpha[i]
            x[i, 0] = xt[i, 0]
            x[i, 1] = xt[i, 1]
            th[i] += dt * w[i]
        # 3. forces at t, 4. half kick
        compute_forces(t, dt, x, vp, wp, r, m, inertia, mat, estar, gstar, gamma, mu, mur,
                       nb_start, nb_j, nb_xi, nb_on, seg, conc, conv, surf_mat, surf_class,
                       wc_n, wc_s, wc_xi, wc_on, ang, offx, offy, times_om[k], times_vx[k], times_vy[k],
                       gx, gy, friction_on, rolling_on, acc, alpha, imp, imp_n, diag)
        for i in range(n):
            v[i, 0] += 0.5 * dt * acc[i, 0]
            v[i, 1] += 0.5 * dt * acc[i, 1]
            w[i] += 0.5 * dt * alpha[i]
    return n_steps, DONE
