"""numba kernels of the Hertz backend: neighbour lists, contact forces, velocity-Verlet steps.

The physics is not written here: the kernels call the numba-compiled copies (in
:mod:`drumsim.backends.compiled`, shared with the pymunk backend) of the plain functions in
:mod:`drumsim.effects` (Hertz, Mindlin, rolling) and :mod:`drumsim.geometry` (distances to flat,
concave and convex surfaces, frame rotation, wall-point velocity, contact lever). This module only
arranges the loops.

State and parameters travel in named tuples of arrays (the on-disk cache keys on their types; each
kernel takes the fields it loops over into locals first, which measured faster than reading them
from the tuple inside the loop), N balls, M materials, P listed pairs, KW wall candidates per ball,
H history values per contact, T chunks (threads):

* :class:`Balls`: ``x`` (N, 2) [m], ``v`` (N, 2) [m/s], ``th`` (N,) [rad], ``w`` (N,) [rad/s],
  ``acc`` (N, 2) [m/s^2], ``alpha`` (N,) [rad/s^2], ``r`` [m], ``m`` [kg], ``inertia`` [kg m^2],
  ``mat`` (N,) material index: all in the kernel's numbering (below);
* :class:`Normal` pair tables (M, M): ``estar`` E* [Pa], ``gamma`` (Tsuji damping, dimensionless);
  :class:`Friction`: ``gstar`` G* [Pa], ``mu``; rolling: ``mur`` (M, M);
* :class:`Pairs`: half neighbour list (Verlet list with a skin), pairs i < j in rows sorted by j,
  ``start`` (N + 1,), ``j`` (P,), per-pair history ``h`` (P, H) and ``on`` (P,) (in contact), and
  the pair's constants ``k`` (P, PAIR_CONSTANTS) (:func:`pair_constants`);
* :class:`Walls`: surfaces ``seg`` (S, 4), ``conc`` (C, 3), ``conv`` (K, 3) [m] (body frame, see
  :mod:`drumsim.backends.compiled`), ``surf_mat``, ``surf_class``; per ball the candidates ``n``
  (N,), ``s`` (N, KW) surface ids, history ``h`` (N KW, H) (row i KW + q), ``on`` (N, KW);
* :class:`Path`: the chamber at each step of a call, (n,) arrays: time ``t`` [s], ``ang`` [rad],
  centre ``offx``, ``offy`` [m], ``om`` [rad/s], centre velocity ``vx``, ``vy`` [m/s], angular
  acceleration ``al`` [rad/s^2], centre acceleration ``ax``, ``ay`` [m/s^2];
* the effects beyond contact (drag, electrostatic, magnetic): the tuples of
  :mod:`drumsim.backends.field_kernels`, whose per-ball arrays (charges ``Electric.q``,
  susceptibilities ``Magnetic.chi``) keep the scene's ball numbering (scenes with them run on one
  chunk, never renumbered); :class:`Lubrication` for a contact
  damping that comes from the fluid;
* :class:`Scratch`: one step's trial state (below); :class:`Chunks`: the split into threads.

History row of a contact: ``h[0]`` the tangential spring xi [m]; with contact-force recording also
``h[1]`` start time [s], ``h[2]`` peak normal force [N], ``h[3]`` normal impulse [N s],
``h[4]`` tangential impulse [N s] (along t = (-n_y, n_x), n from j into i); with a lubricated
restitution, last, the contact's Tsuji damping gamma, fixed at first touch from its Stokes number.
Swapping i and j leaves all of them unchanged (n and t flip with the relative velocity), so a pair's history survives a
renumbering that swaps its ends.

**Effects are compiled in or out.** Friction, rolling resistance, contact-force recording, the
lubricated restitution, drag, electrostatic and magnetic forces, contact itself (``normal``), and
the timing of the force terms (``clock``) are arguments that are either their data or ``None``; numba compiles one specialisation per
combination and removes every ``if x is not None`` branch of an absent effect before typing it (a
branch that survived would not compile: it reads fields of ``None``), so an effect that is off is
never evaluated nor branched on. Each specialisation is cached on disk (tests/test_hertz_kernels.py
checks that a fresh process compiles none again). New effects (body forces, pair forces) join the
same way: one more argument, data or ``None``, and a call in :func:`chunk_step` (per-ball terms
over the chunk's own balls ``lo..hi``, after :func:`body_forces`; a term that loops over all balls
or keeps ball indices (drag, electrostatic, magnetic, parts) runs with one chunk only). The threaded kernel is one more
such argument (``threaded``: None or True), so a serial run never compiles the parallel code.

**Neighbour search and numbering**: :mod:`.neighbour_kernels` (the Verlet list, binned in O(N), the balls
renumbered in cell order). **Threads, without changing a bit**: :mod:`.chunk_kernels` (chunks, edge
pairs, the logs merged in order).

Step order, per step k (:func:`run_steps`): the trial drift to t_k (half kick, drift: ``Scratch``,
from the committed state, done at the end of the previous step), a rebuild if a ball has moved half
the skin, the forces at t_k with the predicted velocities, the second half kick, commit.

**What each term costs.** With ``clock`` (an int64 array of :data:`TIMING_SLOTS`), every
:data:`TIMING_STRIDE`-th step reads the process's CPU clock around each force term and the whole
step (~0.2 us a reading, so ~0.03 % of a step at N = 2000 over the stride), for the shares of step
time that ``result.meta['effect_cost']`` reports.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import prange

from . import part_kernels as _parts
from .compiled import jit as _jit
from .compiled import jit_inline as _jit_inline
from .compiled import jit_parallel as _jit_parallel
from .compiled import (
    added_mass,
    body_from_lab,
    contact_lever,
    cpu_clock_ns,
    damping_coefficient,
    effective_radius,
    fluid_force_power,
    hertz_elastic_energy,
    hertz_normal_force,
    hertz_stiffness,
    lab_from_body,
    mindlin_coefficient,
    mindlin_stiffness,
    record_impact,
    rigid_point_velocity,
    rolling_resistance_torque,
    stokes_number,
    lubricated_restitution,
    surface_contact,
    tangential_damping,
    tangential_damping_coefficient,
    tangential_force,
)
from .field_kernels import charge_contacts, drag_forces, electric_forces, magnetic_forces
from .chunk_kernels import EDGE_CONTACT, EDGE_ENDED, EDGE_FIRST, merge_logs, open_logs, partition
from .neighbour_kernels import _cut_off, bin_balls, build_pairs_binned, build_pairs_brute, build_walls, carry_history
from .neighbour_kernels import build_pairs_split, build_walls_split, carry_history_split, copy_pairs, copy_pairs_split
# the state's types and builders that the backend (hertz.py) and the tests reach through this module
from .chunk_kernels import Chunks, Edges, WallLog, make_chunks  # noqa: F401
from .neighbour_kernels import Neighbours, Pairs, Walls, body_positions, build_pairs_cells  # noqa: F401
from .neighbour_kernels import renumber, translate_pairs  # noqa: F401

# status codes returned by run_steps
DONE, REBUILD_OVERFLOW, IMPACTS_FULL, WALLS_OVERFLOW, CONTACTS_FULL, EDGES_FULL = 0, 1, 2, 3, 4, 5

Balls = namedtuple("Balls", "x v th w acc alpha r m inertia mat")
Normal = namedtuple("Normal", "estar gamma")
Friction = namedtuple("Friction", "gstar mu")
Path = namedtuple("Path", "t ang offx offy om vx vy al ax ay")
#: what a step reports: impact rows ``imp`` (I, 7) and their count ``imp_n`` (1,); ``diag`` (3,):
#: [0] work by the chamber [J], [1] angular impulse on the chamber [N m s], [2] largest overlap /
#: radius; ``counters`` (3,): [0] neighbour-list rebuilds, [1] listed pairs, [2] renumberings
Log = namedtuple("Log", "imp imp_n diag counters")
#: finished contacts (recording on): ``rows`` (C, 8): start [s], end [s], i, j, kind, peak normal
#: force [N], normal impulse [N s], tangential impulse [N s]; ``n`` (1,) rows written
ContactLog = namedtuple("ContactLog", "rows n")
#: one step's trial state, from the committed one: positions after the step xt (N, 2), the
#: half-kicked velocities vh (N, 2) and spins wh (N,), the predicted velocities at the new time
#: vp (N, 2) and spins wp (N,) (for the velocity-dependent forces)
Scratch = namedtuple("Scratch", "xt vh wh vp wp")
#: the chamber at one instant: cos, sin of its angle, centre [m], angular velocity, centre velocity,
#: angular acceleration, centre acceleration
Pose = namedtuple("Pose", "c s ox oy om vx vy al ax ay")
#: a contact damping from the fluid (drumsim.effects.drag, lubricated restitution): viscosity
#: ``mu`` [Pa s], the dry restitution ``e_dry`` (M, M), the table ``e_table`` (ascending) ->
#: ``gamma_table`` of Tsuji's damping for a restitution, the history column ``col`` that keeps it
Lubrication = namedtuple("Lubrication", "mu e_dry e_table gamma_table col")


HISTORY_RECORDING = 5  # history values per contact with contact-force recording (else 1)
#: columns of ``Pairs.k``: what a pair's contact law needs that does not change while it is listed
K_N0, K_DAMPING, K_KT, K_CT, K_RSTAR, K_MSTAR, K_IEFF = range(7)
PAIR_CONSTANTS = 7
#: the columns every contact reads; R*, m* and the rolling inertia only rolling resistance or a
#: lubricated restitution read, and a run without them keeps these four (4 doubles a pair streamed
#: through every step instead of 7)
CONTACT_CONSTANTS = 4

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


@_jit
def rebuild(b, s, nbr, pairs, walls, counters, normal, fric, threaded, nch):
    """Neighbour list and wall candidates for the trial positions ``s.xt`` (N, 2) and the
    body-frame positions ``nbr.xb``, history carried over; first, at every ``nbr.sort_every``-th
    rebuild, the balls renumbered in cell order (:func:`renumber`). With ``threaded`` (None or
    True), the old list's copy, the pair search, the history carried over, the pairs' constants
    and the wall candidates on ``nch`` threads, the same list (:func:`.neighbour_kernels.build_pairs_split`;
    at N = 100 000 on 2 threads the rebuild was 16 % of a step's wall time). Returns DONE,
    REBUILD_OVERFLOW (``counters[1]`` then holds the pairs needed) or WALLS_OVERFLOW; on overflow
    the list is the old one (renumbered with the balls), and a retry with more room gives what a
    first try with enough room would have."""
    x, r = s.xt, b.r
    n = x.shape[0]
    spare = nbr.spare
    cell = _cut_off(r, nbr.skin)
    cid, cstart, members, ncx = bin_balls(x, cell, 4 * n + 64)
    if nbr.sort_every > 0 and counters[0] % nbr.sort_every == 0:
        inv = np.empty(n, np.int64)
        for k in range(n):
            inv[members[k]] = k
        renumber(members, b, s, nbr, walls)
        translate_pairs(pairs, inv, spare)  # the old list, in the new numbering
        cid, cstart, members, ncx = bin_balls(x, cell, 4 * n + 64)
        counters[2] += 1
    elif threaded is None:
        copy_pairs(pairs, spare)
    else:
        copy_pairs_split(pairs, spare, nch)
    if nbr.cells:
        fitted = False
        if threaded is not None:
            fitted, count = build_pairs_split(x, r, nbr.skin, cid, cstart, members, ncx, pairs.start, pairs.j,
                                              spare.start, nch)
        if not fitted:
            count = build_pairs_binned(x, r, nbr.skin, cid, cstart, members, ncx, pairs.start, pairs.j)
    else:
        count = build_pairs_brute(x, r, nbr.skin, pairs.start, pairs.j)
    if count < 0:
        copy_pairs(spare, pairs)
        counters[1] = -count
        return REBUILD_OVERFLOW
    if threaded is None:
        carry_history(spare, pairs)
        pair_constants(b, normal, fric, pairs)
        walls_fit = build_walls(nbr.xb, r, nbr.skin, walls)
    else:
        carry_history_split(spare, pairs, nch)
        pair_constants_split(b, normal, fric, pairs, nch)
        walls_fit = build_walls_split(nbr.xb, r, nbr.skin, walls, nch)
    if not walls_fit:
        return WALLS_OVERFLOW
    nbr.x_ref[:, :] = x
    nbr.xb_ref[:, :] = nbr.xb
    counters[0] += 1
    counters[1] = count
    return DONE


# --- forces --------------------------------------------------------------------------------------


@_jit_inline
def contact_constants(normal, fric, a, b, rstar, mstar):
    """(N0 [N/m^1.5], damping [kg^0.5 N^0.5 m^-0.75], K_t [N/m^1.5], C_t [kg s^-1 m^-0.25]) of a
    contact between materials a and b of effective radius ``rstar`` [m] and mass ``mstar`` [kg]:
    the parts of its Hertz and (with ``fric``; else 0) Mindlin laws that do not change during the
    contact (a listed pair keeps them in ``Pairs.k``)."""
    gamma = normal.gamma[a, b]
    n0 = hertz_stiffness(normal.estar[a, b], rstar)
    kt0 = ct0 = 0.0
    if fric is not None:
        kt0 = mindlin_coefficient(fric.gstar[a, b], rstar)
        ct0 = tangential_damping_coefficient(gamma, mstar, kt0)
    return n0, damping_coefficient(gamma, mstar, n0), kt0, ct0


@_jit
def constant_rows(b, normal, fric, pairs, lo, hi):
    """:func:`pair_constants` of the pair rows of balls lo..hi-1."""
    r, m, inertia, mat = b.r, b.m, b.inertia, b.mat
    start, nbj, k = pairs.start, pairs.j, pairs.k
    extra = k.shape[1] > CONTACT_CONSTANTS
    for i in range(lo, hi):
        for q in range(start[i], start[i + 1]):
            j = nbj[q]
            rstar = effective_radius(r[i], 1.0 / r[j])
            mstar = m[i] * m[j] / (m[i] + m[j])
            k[q, K_N0], k[q, K_DAMPING], k[q, K_KT], k[q, K_CT] = contact_constants(normal, fric, mat[i], mat[j],
                                                                                   rstar, mstar)
            if extra:
                k[q, K_RSTAR], k[q, K_MSTAR] = rstar, mstar
                k[q, K_IEFF] = inertia[i] * inertia[j] / (inertia[i] + inertia[j])


@_jit
def pair_constants(b, normal, fric, pairs):
    """Each listed pair's constants into ``pairs.k`` (K_* columns): :func:`contact_constants` and,
    if ``pairs.k`` has more than :data:`CONTACT_CONSTANTS` columns, the effective radius and mass and
    the effective moment of inertia of the rolling couple. Computed when the list changes
    (:func:`rebuild`, the start of a kernel call), so that a step only reads them: they are four of
    a contact's seven square roots and four of its divisions."""
    if normal is None:
        return
    constant_rows(b, normal, fric, pairs, 0, pairs.start.shape[0] - 1)


@_jit_parallel
def pair_constants_split(b, normal, fric, pairs, nch):
    """:func:`pair_constants` on ``nch`` threads (pairs are independent: the same result)."""
    n = pairs.start.shape[0] - 1
    for c in prange(nch):
        constant_rows(b, normal, fric, pairs, c * n // nch, (c + 1) * n // nch)


@_jit_inline
def contact_force(h, q, delta, vn, vt, rstar, mstar, a, b, normal, fric, dt, first, lub):
    """Normal and tangential force [N] of one contact between materials a and b, its history row
    ``h[q]`` updated (:func:`constant_contact_force` with the contact's :func:`contact_constants`)."""
    n0, damping, kt0, ct0 = contact_constants(normal, fric, a, b, rstar, mstar)
    return constant_contact_force(h, q, delta, vn, vt, rstar, mstar, n0, damping, kt0, ct0, a, b, normal, fric, dt,
                                  first, lub)


@_jit_inline
def constant_contact_force(h, q, delta, vn, vt, rstar, mstar, n0, damping, kt0, ct0, a, b, normal, fric, dt, first,
                           lub):
    """Normal and tangential force [N] of one contact between materials a and b whose constants
    (:func:`contact_constants`) are given, its history row ``h[q]`` updated: the one place where
    the effect functions are put together, for ball-ball, ball-wall and part contacts alike.
    ``fric`` None: frictionless; ``lub`` None: the pair's own damping (both compiled out). With
    ``lub`` the damping is the contact's own, set at its ``first`` step from the restitution its
    Stokes number gives (:func:`wet_gamma`)."""
    if lub is not None:
        if first:
            h[q, lub.col] = wet_gamma(lub, a, b, mstar, rstar, -vn)
        gamma = h[q, lub.col]
        damping = damping_coefficient(gamma, mstar, n0)
        ct0 = tangential_damping_coefficient(gamma, mstar, kt0)
    if fric is None:
        return hertz_normal_force(delta, vn, n0, damping), 0.0
    # the roots of delta before the normal force, whose own (the same expressions) the compiler then
    # drops: three square roots a contact, not five
    root = math.sqrt(delta)
    quarter = math.sqrt(root)
    fn = hertz_normal_force(delta, vn, n0, damping)
    ft, h[q, 0] = tangential_force(h[q, 0] + vt * dt, vt, mindlin_stiffness(kt0, root),
                                   tangential_damping(ct0, quarter), fric.mu[a, b], fn)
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
        e += 0.5 * mindlin_stiffness(mindlin_coefficient(fric.gstar[a, b], rstar), math.sqrt(delta)) * xi * xi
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
def _record_end(rows, rec_n, h, q, t, i, j, kind):
    k = rec_n[0]
    if k < rows.shape[0]:
        rows[k, 0], rows[k, 1], rows[k, 2], rows[k, 3], rows[k, 4] = h[q, 1], t, i, j, kind
        rows[k, 5], rows[k, 6], rows[k, 7] = h[q, 2], h[q, 3], h[q, 4]
    rec_n[0] = k + 1


@_jit
def body_forces(acc, alpha, m, lo, hi, gx, gy):
    """Start the step's sums of balls lo..hi-1: acc := m g [N] (gravity; 0 without it), alpha := 0."""
    for i in range(lo, hi):
        acc[i, 0] = m[i] * gx
        acc[i, 1] = m[i] * gy
        alpha[i] = 0.0


@_jit
def edge_reactions(c, acc, alpha, nbj, mur, eg):
    """Add to chunk c's balls the reactions of the edge pairs of earlier chunks' rows, in pair
    order: where the serial loop adds them, before any row of chunk c."""
    f, flags, q = eg.f, eg.flag, eg.q
    for g in range(eg.ghost_start[c], eg.ghost_start[c + 1]):
        e = eg.ghost[g]
        if flags[e] & EDGE_CONTACT:
            j = nbj[q[e]]
            acc[j, 0] -= f[e, 0]
            acc[j, 1] -= f[e, 1]
            alpha[j] -= f[e, 3]
            if mur is not None:
                alpha[j] -= f[e, 4]


@_jit
def ball_contacts(c, edges, t, dt, b, s, normal, fric, mur, pairs, imp, rec, ch, eg, lub):
    """Ball-ball contacts at time t, with the step's positions ``s.xt`` and predicted velocities
    ``s.vp``, ``s.wp``; the pairs' history updated. ``edges`` an :class:`Edges`: chunk c's edge
    pairs (j in a later chunk), their forces into their slots, what is recorded of them left for
    the rows; None: chunk c's rows, forces [N] and torques [N m] added to b.acc and b.alpha of
    both balls (an edge pair's from its slot in ``eg``), new contacts recorded into ``imp`` from
    row ``ch.imp_n[c]`` and, with ``rec``, finished ones. ``eg`` None: one chunk, no edge pairs.
    Both are types, not values, so that numba compiles each case apart (the one-chunk rows test
    for no edge pair: measured 6 % of the contact loop at N = 2000, and a flat loop over the pair
    rows ~13 % slower than this one over balls and their rows). One loop for all three, so that
    the physics is written once: a helper taking arrays pays their reference counts at every
    call (a per-pair helper measured 60x slower)."""
    x, r, mat, acc, alpha = s.xt, b.r, b.mat, b.acc, b.alpha
    v, w = s.vp, s.wp
    start, nbj, hist, on, pk = pairs.start, pairs.j, pairs.h, pairs.on, pairs.k
    imp_n = ch.imp_n[c:c + 1]
    rec_n = ch.rec_n[c:c + 1]
    lo, hi = ch.bounds[c], ch.bounds[c + 1]
    e = 0  # the rows' next edge slot
    if eg is not None:
        e = eg.start[c]
    top = ch.overlap[c]
    # ball i's row of pairs q0..q1-1; with ``edges``, an edge pair alone (its slot k)
    if edges is not None:
        n_rows = edges.start[c + 1] - edges.start[c]
    else:
        n_rows = hi - lo
    k = 0
    for row in range(n_rows):
        if edges is not None:
            k = edges.start[c] + row
            i, q0 = edges.i[k], edges.q[k]
            q1 = q0 + 1
        else:
            i = lo + row
            q0, q1 = start[i], start[i + 1]
        for q in range(q0, q1):
            j = nbj[q]
            if edges is None:
                if eg is not None:
                    if j >= hi:  # an edge pair (last in its row): its force is in slot e
                        f, flag = eg.f, eg.flag[e]
                        if rec is not None:
                            if flag & EDGE_ENDED:
                                _record_end(rec.rows, rec_n, hist, q, t, i, j, 0)
                        if flag & EDGE_CONTACT:
                            if flag & EDGE_FIRST:
                                record_impact(imp, imp_n, t, i, j, 0, f[e, 5], f[e, 6], f[e, 7])
                            acc[i, 0] += f[e, 0]
                            acc[i, 1] += f[e, 1]
                            alpha[i] -= f[e, 2]
                            if mur is not None:
                                alpha[i] += f[e, 4]
                        e += 1
                        continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            rs = r[i] + r[j]
            d2 = dx * dx + dy * dy
            if d2 >= rs * rs:
                ended = on[q] != 0
                on[q] = 0
                hist[q, 0] = 0.0
                if edges is not None:
                    edges.flag[k] = EDGE_ENDED if ended else 0
                elif rec is not None:
                    if ended:
                        _record_end(rec.rows, rec_n, hist, q, t, i, j, 0)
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
            a, cm = mat[i], mat[j]
            rstar = mstar = 0.0  # read only by rolling resistance and the lubricated restitution
            if mur is not None:
                rstar = pk[q, K_RSTAR]
            if lub is not None:
                rstar, mstar = pk[q, K_RSTAR], pk[q, K_MSTAR]
            fn, ft = constant_contact_force(hist, q, delta, vn, vt, rstar, mstar, pk[q, K_N0],
                                            pk[q, K_DAMPING], pk[q, K_KT], pk[q, K_CT], a, cm, normal, fric, dt,
                                            first, lub)
            if rec is not None:
                _record_step(hist, q, t, first, fn, ft, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            mr = 0.0
            if mur is not None:
                mr = rolling_resistance_torque(mur[a, cm], rstar, fn, w[i] - w[j], pk[q, K_IEFF], dt)
            if edges is not None:
                f = edges.f
                edges.flag[k] = EDGE_CONTACT | (EDGE_FIRST if first else 0)
                f[k, 0], f[k, 1], f[k, 2], f[k, 3], f[k, 4] = fx, fy, li * ft, lj * ft, mr
                # a contact can begin with the step's velocities already parting (a strong field force
                # turned them within the step): it began at zero closing speed, as pymunk's rows say
                f[k, 5], f[k, 6], f[k, 7] = max(0.0, -vn), x[i, 0] - li * nx, x[i, 1] - li * ny
            else:
                if first:
                    # as above
                    record_impact(imp, imp_n, t, i, j, 0, max(0.0, -vn), x[i, 0] - li * nx, x[i, 1] - li * ny)
                acc[i, 0] += fx
                acc[i, 1] += fy
                acc[j, 0] -= fx
                acc[j, 1] -= fy
                alpha[i] -= li * ft
                alpha[j] -= lj * ft
                if mur is not None:
                    alpha[i] += mr
                    alpha[j] -= mr
            rmin = min(r[i], r[j])
            if delta > top * rmin:  # a division only for a new largest overlap
                top = delta / rmin
    ch.overlap[c] = top


@_jit
def wall_contacts(c, t, dt, b, s, pose, normal, fric, mur, walls, diag, imp, rec, ch, wl, lub):
    """Chunk c's ball-wall contacts at time t (as :func:`ball_contacts`), in the chamber's body
    frame at ``pose``; the chamber's work and angular impulse go to ``diag`` (one chunk) or, in
    order, to the chunk's part of the wall log (several: summed in :func:`merge_logs`)."""
    x, r, m, mat, inertia, acc, alpha = s.xt, b.r, b.m, b.mat, b.inertia, b.acc, b.alpha
    v, w = s.vp, s.wp
    imp_n = ch.imp_n[c:c + 1]
    rec_n = ch.rec_n[c:c + 1]
    seg, conc, conv = walls.seg, walls.conc, walls.conv
    wn, ws, hist, on, surf_mat, surf_class = walls.n, walls.s, walls.h, walls.on, walls.surf_mat, walls.surf_class
    c_, s_, ox, oy, om, vcx, vcy = pose.c, pose.s, pose.ox, pose.oy, pose.om, pose.vx, pose.vy
    kw = ws.shape[1]
    lo, hi = ch.bounds[c], ch.bounds[c + 1]
    direct = ch.flag.shape[0] == 1
    listed = lo * kw
    top = ch.overlap[c]
    for i in range(lo, hi):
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
                        _record_end(rec.rows, rec_n, hist, row, t, i, sid, surf_class[sid])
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
                record_impact(imp, imp_n, t, i, sid, surf_class[sid], max(0.0, -vn), px, py)  # as ball_contacts
            a, cm = mat[i], surf_mat[sid]
            rstar = effective_radius(r[i], curv)
            fn, ft = contact_force(hist, row, delta, vn, vt, rstar, m[i], a, cm, normal, fric, dt, first, lub)
            if rec is not None:
                _record_step(hist, row, t, first, fn, ft, dt)
            fx = fn * nx + ft * tx
            fy = fn * ny + ft * ty
            acc[i, 0] += fx
            acc[i, 1] += fy
            alpha[i] -= li * ft
            work, turn = (fx * wvx + fy * wvy) * dt, ((px - ox) * fy - (py - oy) * fx) * dt
            mr = 0.0
            if mur is not None:
                mr = rolling_resistance_torque(mur[a, cm], rstar, fn, w[i] - om, inertia[i], dt)
                alpha[i] += mr
            if direct:
                diag[0] += work
                diag[1] -= turn
                if mur is not None:
                    # the wall's couple on the ball: its reaction turns the chamber back, and the
                    # drive does work mr om on it
                    diag[0] += mr * om * dt
                    diag[1] -= mr * dt
            else:
                wl.row[listed] = row
                wl.work[row, 0], wl.work[row, 1] = work, turn
                wl.work[row, 2], wl.work[row, 3] = mr * om * dt, mr * dt
                listed += 1
            if delta > top * r[i]:
                top = delta / r[i]
    if not direct:
        wl.n[c] = listed - lo * kw
    ch.overlap[c] = top


@_jit
def integrate(c, dt, b, s, pose, ref, limit2, ch, accelerate, commit, drift, drag):
    """Chunk c's balls, one pass of velocity Verlet in three optional parts, each ball's in turn:
    ``accelerate``, the force and torque sums in b.acc, b.alpha into accelerations; ``commit``,
    the second half kick from the step's half-kicked state (:class:`Scratch`), the positions and
    angles after it; ``drift``, the next step's trial state (half kick, positions after the
    step, predicted velocities, body-frame positions at ``pose``), ``ch.flag[c]`` set if a ball
    has moved more than sqrt(limit2) [m] from where the list was built (lab or chamber frame;
    ``ref``: the arrays (x_ref, xb, xb_ref) of :class:`Neighbours`). With ``drag`` that has
    added mass, its work (:func:`drumsim.effects.drag.fluid_force_power`) with the step's
    accelerations and predicted velocities, in ball order (one chunk).

    One loop with every value read once into a local: the compiler cannot know that the arrays
    do not overlap, so it reloads an element after every store; three loops of stores measured
    ~10 us a step slower at N = 2000 than this one (comparisons/bench_hertz.py)."""
    x, v, th, w, acc, alpha, m, inertia = b.x, b.v, b.th, b.w, b.acc, b.alpha, b.m, b.inertia
    xt, vh, wh, vp, wp = s.xt, s.vh, s.wh, s.vp, s.wp
    x_ref, xb, xb_ref = ref
    cs, sn, ox, oy = pose.c, pose.s, pose.ox, pose.oy
    half = 0.5 * dt
    top = 0.0  # the largest squared move
    power = 0.0  # of the added mass [W]
    for i in range(ch.bounds[c], ch.bounds[c + 1]):
        ax, ay, al = acc[i, 0], acc[i, 1], alpha[i]
        if accelerate:
            mi = m[i]
            ax, ay, al = ax / mi, ay / mi, al / inertia[i]
            acc[i, 0], acc[i, 1], alpha[i] = ax, ay, al
            if drag is not None:
                if drag.added:  # before the drift below replaces this step's prediction
                    power += fluid_force_power(0.0, 0.0, added_mass(b.r[i], drag.rho), drag.gx, drag.gy, ax, ay,
                                               vp[i, 0], vp[i, 1])
        if commit:
            hx, hy, hw, px, py = vh[i, 0], vh[i, 1], wh[i], xt[i, 0], xt[i, 1]
            vx, vy, wi = hx + half * ax, hy + half * ay, hw + half * al
            v[i, 0], v[i, 1], w[i] = vx, vy, wi
            x[i, 0], x[i, 1] = px, py
            th[i] += dt * hw
        else:
            vx, vy, wi, px, py = v[i, 0], v[i, 1], w[i], x[i, 0], x[i, 1]
        if drift:
            hx, hy, hw = vx + half * ax, vy + half * ay, wi + half * al
            px, py = px + dt * hx, py + dt * hy
            bx, by = body_from_lab(px, py, cs, sn, ox, oy)
            vh[i, 0], vh[i, 1], wh[i] = hx, hy, hw
            xt[i, 0], xt[i, 1] = px, py
            vp[i, 0], vp[i, 1], wp[i] = hx + half * ax, hy + half * ay, hw + half * al
            xb[i, 0], xb[i, 1] = bx, by
            dx, dy = px - x_ref[i, 0], py - x_ref[i, 1]
            ex, ey = bx - xb_ref[i, 0], by - xb_ref[i, 1]
            top = max(top, dx * dx + dy * dy, ex * ex + ey * ey)
    if drift:
        ch.flag[c] = top > limit2
    if drag is not None:
        if drag.added:
            drag.work[0] += power * dt


@_jit
def chunk_step(c, t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, step, ref,
               limit2, nxt, more, parts, lub, drag, elec, magn, clock, timed):
    """Chunk c at time t: its balls' accelerations into b.acc (N, 2) and b.alpha (N,), each ball's
    force terms in the order of the serial loop (gravity, drag, electrostatic, magnetic, the
    reactions of earlier chunks' edge pairs, the pair rows, the walls, the rigid parts' contacts);
    with ``step``, the second half kick and commit, and with ``more`` the next step's trial state
    at the pose ``nxt``. Each effect is compiled out when its argument is None (``normal`` None: no
    contacts). ``parts`` (:mod:`.part_kernels`) and the fields (:mod:`.field_kernels`) only with
    one chunk: their loops run over all balls. With ``clock`` and ``timed``, each term's CPU time
    is added to its slot."""
    lo, hi = ch.bounds[c], ch.bounds[c + 1]
    acc, alpha, m, inertia = b.acc, b.alpha, b.m, b.inertia
    # the balls at the step's trial state, for the terms that take a Balls
    bt = Balls(s.xt, s.vp, b.th, s.wp, acc, alpha, b.r, b.m, inertia, b.mat)
    t0 = _start(clock, timed)
    body_forces(acc, alpha, m, lo, hi, gx, gy)
    t0 = _lap(clock, timed, T_GRAVITY, t0)
    if drag is not None:
        drag_forces(bt, s.vp, s.wp, pose, drag, dt)
        t0 = _lap(clock, timed, T_DRAG, t0)
    if elec is not None:
        electric_forces(bt, s.vp, pose, elec, dt)
        t0 = _lap(clock, timed, T_ELECTRIC, t0)
    if magn is not None:
        magnetic_forces(t, bt, s.vp, pose, magn, dt)
        t0 = _lap(clock, timed, T_MAGNETIC, t0)
    if normal is not None:
        if eg is not None:
            edge_reactions(c, acc, alpha, pairs.j, mur, eg)
        ball_contacts(c, None, t, dt, b, s, normal, fric, mur, pairs, log.imp, rec, ch, eg, lub)
        wall_contacts(c, t, dt, b, s, pose, normal, fric, mur, walls, log.diag, log.imp, rec, ch, wl, lub)
        if parts is not None:  # rows after the chunk's own
            _parts.forces(t, dt, bt, s.vp, s.wp, pose, gx, gy, normal, fric, mur, walls, parts,
                          Log(log.imp, ch.imp_n[c:c + 1], log.diag, log.counters))
        t0 = _lap(clock, timed, T_CONTACT, t0)
    # accelerations; with ``step`` the second half kick and commit, with ``more`` the next trial
    integrate(c, dt, b, s, nxt, ref, limit2, ch, True, step, step and more, drag)


def _edge_pass(t, dt, b, s, normal, fric, mur, pairs, imp, rec, ch, eg, lub):
    for c in prange(ch.flag.shape[0]):
        ball_contacts(c, eg, t, dt, b, s, normal, fric, mur, pairs, imp, rec, ch, eg, lub)


def _chunk_pass(t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, step, ref, limit2,
                nxt, more):
    """The chunks on numba's threads, without the one-chunk terms (parts, fields, the clock)."""
    for c in prange(ch.flag.shape[0]):
        chunk_step(c, t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, step, ref,
                   limit2, nxt, more, None, None, None, None, None, None, False)


def _trial_pass(dt, b, s, pose, ref, limit2, ch):
    for c in prange(ch.flag.shape[0]):
        integrate(c, dt, b, s, pose, ref, limit2, ch, False, False, True, None)


# each pass compiled twice from the one source: serial (prange is range) and on numba's threads
# (the chunk pass only threaded: serially, the callers loop over chunk_step, which takes the parts)
edge_pass, edge_pass_threaded = _jit(_edge_pass), _jit_parallel(_edge_pass)
chunk_pass_threaded = _jit_parallel(_chunk_pass)
trial_pass, trial_pass_threaded = _jit(_trial_pass), _jit_parallel(_trial_pass)


@_jit
def compute_forces(t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, nbr, log, rec, ch, eg, wl, threaded,
                   parts, lub, drag, elec, magn):
    """Accelerations at time t into b.acc (N, 2) and b.alpha (N,) for the positions ``s.xt`` and
    velocities ``s.vp``, ``s.wp``, nothing committed (the start of a run; the caller has made room
    for the rows). The terms as :func:`chunk_step` (parts and fields: one chunk). Returns DONE or
    EDGES_FULL."""
    if not partition(pairs, walls, ch, eg):
        return EDGES_FULL
    pair_constants(b, normal, fric, pairs)
    kw = walls.s.shape[1]
    ref = (nbr.x_ref, nbr.xb, nbr.xb_ref)  # flat: a parallel loop takes tuples of arrays, not tuples of tuples
    open_logs(log, rec, pairs, kw, ch)
    if threaded is None:
        if eg is not None:
            edge_pass(t, dt, b, s, normal, fric, mur, pairs, log.imp, rec, ch, eg, lub)
        for c in range(ch.flag.shape[0]):
            chunk_step(c, t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, False,
                       ref, 0.0, pose, False, parts, lub, drag, elec, magn, None, False)
    else:
        edge_pass_threaded(t, dt, b, s, normal, fric, mur, pairs, log.imp, rec, ch, eg, None)
        chunk_pass_threaded(t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, False,
                            ref, 0.0, pose, False)
    merge_logs(log, rec, pairs, kw, ch, wl, mur)
    return DONE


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
def run_steps(n_steps, dt, path, b, gx, gy, normal, fric, mur, pairs, walls, nbr, log, rec, scratch, ch, eg, wl,
              threaded, parts, lub, drag, elec, magn, clock):
    """Up to ``n_steps`` velocity-Verlet steps; step k ends at time ``path.t[k]`` with the
    chamber at that row of ``path`` (the caller computes the times from a global step count, so
    that how steps are split into calls never changes them). ``threaded`` None: the chunks one
    after the other in this thread; True: on numba's threads (the same results, bit for bit).

    Each step: (1) the trial drift (half kick, drift: at the end of the previous step, or on entry)
    and, if a ball has moved half the skin, a rebuild of the Verlet list and wall candidates;
    (2) the force terms at the new time (and, with contact charging, the charge the new contacts
    exchange); (3) the second half kick, commit. ``normal`` None: no contacts, no neighbour
    upkeep. ``parts``, ``lub``, the fields and ``clock`` as :func:`chunk_step` (one chunk only:
    the backend runs scenes with them on one thread). Returns (steps done,
    status). A step is never left half done: on REBUILD_OVERFLOW (the pair list needs more room),
    WALLS_OVERFLOW (a ball has more wall candidates than ``walls.s`` has columns), EDGES_FULL (more
    edge pairs than ``eg`` holds), IMPACTS_FULL or CONTACTS_FULL the committed state is that after
    the last completed step.
    """
    limit2 = (0.5 * nbr.skin) ** 2
    ref = (nbr.x_ref, nbr.xb, nbr.xb_ref)  # flat: a parallel loop takes tuples of arrays, not tuples of tuples
    n = b.x.shape[0]
    kw = walls.s.shape[1]
    room = n * kw
    s = scratch
    nch = ch.flag.shape[0]
    if not partition(pairs, walls, ch, eg):
        return 0, EDGES_FULL
    pair_constants(b, normal, fric, pairs)  # the list may have changed outside (renumbered, loaded)
    if threaded is None:
        trial_pass(dt, b, s, pose_at(path, 0), ref, limit2, ch)
    else:
        trial_pass_threaded(dt, b, s, pose_at(path, 0), ref, limit2, ch)
    for k in range(n_steps):
        timed = _due(clock)
        t_step = _start(clock, timed)
        pose = pose_at(path, k)
        if normal is not None:
            # 1. neighbour upkeep (the trial state is ready)
            rebuilt = ch.flag.any()
            if rebuilt:
                status = rebuild(b, s, nbr, pairs, walls, log.counters, normal, fric, threaded, nch)
                if status != DONE:
                    return k, status
                if not partition(pairs, walls, ch, eg):
                    return k, EDGES_FULL
            if parts is not None:
                status = _parts.upkeep(s.xt, b.r, nbr.skin, pose, dt, parts, rebuilt, log.imp_n,
                                       log.imp.shape[0], pairs.start[n] + room)
                if status != DONE:
                    return k, status
            if log.imp_n[0] + pairs.start[n] + room > log.imp.shape[0]:
                return k, IMPACTS_FULL
            if rec is not None:
                if rec.n[0] + pairs.start[n] + room > rec.rows.shape[0]:
                    return k, CONTACTS_FULL
        # 2. forces at the new time, 3. half kick and commit; then the next step's trial
        if parts is not None:
            _parts.kick_drift(parts.body, dt, pose)
        open_logs(log, rec, pairs, kw, ch)
        t, more = path.t[k], k + 1 < n_steps
        nxt = pose_at(path, k + 1) if more else pose
        first_row = log.imp_n[0]
        if threaded is None:
            if eg is not None:
                if eg.start[nch] > 0:
                    edge_pass(t, dt, b, s, normal, fric, mur, pairs, log.imp, rec, ch, eg, lub)
            for c in range(nch):
                chunk_step(c, t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, True,
                           ref, limit2, nxt, more, parts, lub, drag, elec, magn, clock, timed)
        else:
            edge_pass_threaded(t, dt, b, s, normal, fric, mur, pairs, log.imp, rec, ch, eg, None)
            chunk_pass_threaded(t, dt, b, s, pose, gx, gy, normal, fric, mur, pairs, walls, log, rec, ch, eg, wl, True,
                                ref, limit2, nxt, more)
        merge_logs(log, rec, pairs, kw, ch, wl, mur)
        if elec is not None:
            if elec.charging:  # the balls committed at the new time
                t0 = _start(clock, timed)
                charge_contacts(log.imp, first_row, log.imp_n[0], b, pose, elec)
                _lap(clock, timed, T_ELECTRIC, t0)
        if parts is not None:
            _parts.kick(parts.body, dt)
        _lap(clock, timed, T_STEP, t_step)
        if clock is not None:
            if timed:
                clock[T_SAMPLES] += 1
    return n_steps, DONE
