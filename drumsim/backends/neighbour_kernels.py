"""Neighbour lists of the Hertz kernels: the Verlet list of ball pairs and each ball's wall
candidates, built, carried over and renumbered (:mod:`.hertz_kernels` runs them; the types of
its module docstring).

**Neighbour search** (:func:`.hertz_kernels.rebuild`): balls binned in cells of side 2 r_max + skin
by a counting sort, O(N); each ball tests the 3 x 3 cells around it. The all-pairs search stays as
the reference (:func:`build_pairs_brute`, option ``neighbor_search = "brute"``). On threads, each
pass runs over ball (or pair) ranges and gives the serial result (the ``*_split`` functions; every
parallel loop calls a compiled function for its body, see :func:`copy_pairs_split`).

**Numbering.** The kernels work in their own ball numbering, which :func:`.hertz_kernels.rebuild`
renumbers in cell order (row-major bins) at every ``sort_every``-th rebuild, so that neighbours in
space are neighbours in memory; ``Neighbours.order`` (N,) maps kernel index -> scene index, and the
backend maps every output back (frames, impact and contact rows). Per-ball arrays are permuted
together in :func:`renumber` (effect data carried per ball must join there). Renumbering changes the
order in which the forces on a ball are summed, hence results at round-off; whether and when it
happens depends only on the state (the rebuild count), so a resumed run renumbers at the same steps.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from numba import prange

from .compiled import jit as _jit
from .compiled import jit_parallel as _jit_parallel
from .compiled import body_from_lab, surface_contact

#: half neighbour list (Verlet list with a skin): pairs i < j in rows sorted by j, ``start``
#: (N + 1,), ``j`` (P,), per-pair history ``h`` (P, H), ``on`` (P,) (in contact), the pair's
#: constants ``k`` (P, PAIR_CONSTANTS) (:func:`.hertz_kernels.pair_constants`)
Pairs = namedtuple("Pairs", "start j h on k")
#: the chamber's surfaces and each ball's wall candidates (:mod:`.hertz_kernels`)
Walls = namedtuple("Walls", "seg conc conv surf_mat surf_class n s h on")
#: Verlet-list upkeep: skin [m], cells (bool: binned search, else all pairs), reference positions in
#: the lab and body frames (N, 2), body-frame positions now (N, 2), a spare Pairs (the old list
#: while a new one is built), ``order`` (N,) kernel index -> scene index, ``sort_every``
#: (renumber at every sort_every-th rebuild; 0 never)
Neighbours = namedtuple("Neighbours", "skin cells x_ref xb xb_ref spare order sort_every")


# --- neighbour lists ---------------------------------------------------------------------------


@_jit
def bin_balls(x, cell, max_cells):
    """Balls in square cells (counting sort, O(N)): returns (cell of each ball (N,), ``cstart``
    (cells + 1,), ``members`` (N,) balls cell by cell, ascending within a cell, ``ncx``). Cells of
    side at least ``cell`` [m] on the balls' bounding box with a margin of one empty cell, so that
    the 3 x 3 cells around a ball always exist; wider if the box would need more than
    ``max_cells`` (any side >= the cut-off finds every pair)."""
    n = x.shape[0]
    xmin, ymin = np.inf, np.inf
    xmax, ymax = -np.inf, -np.inf
    for i in range(n):
        xmin = min(xmin, x[i, 0])
        ymin = min(ymin, x[i, 1])
        xmax = max(xmax, x[i, 0])
        ymax = max(ymax, x[i, 1])
    wx, wy = xmax - xmin, ymax - ymin
    side = cell
    if not (math.isfinite(wx) and math.isfinite(wy)):  # no balls, or a state gone non-finite (the
        xmin = ymin = 0.0  # health check stops the run): one cell, all pairs
        wx = wy = 0.0
        side = np.inf
    elif (wx / side + 3.0) * (wy / side + 3.0) > max_cells:  # in floats: no integer overflow
        side *= math.sqrt((wx / side + 3.0) * (wy / side + 3.0) / max_cells)
    ncx = int(wx / side) + 3
    ncy = int(wy / side) + 3
    cid = np.empty(n, np.int64)
    cstart = np.zeros(ncx * ncy + 1, np.int64)
    for i in range(n):
        # clamped: a non-finite coordinate lands in an edge cell instead of outside the grid
        cx = min(max(int((x[i, 0] - xmin) / side), 0), ncx - 3) if math.isfinite(x[i, 0]) else 0
        cy = min(max(int((x[i, 1] - ymin) / side), 0), ncy - 3) if math.isfinite(x[i, 1]) else 0
        c = (cy + 1) * ncx + cx + 1
        cid[i] = c
        cstart[c + 1] += 1
    for c in range(ncx * ncy):
        cstart[c + 1] += cstart[c]
    fill = cstart[:-1].copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        members[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return cid, cstart, members, ncx


@_jit
def _cut_off(r, skin):
    """Side [m] of a search cell: the largest pair distance that can be listed, 2 r_max + skin."""
    rmax = 0.0
    for i in range(r.shape[0]):
        rmax = max(rmax, r[i])
    return 2.0 * rmax + skin


@_jit
def _sort_row(nb_j, a, b):
    """Insertion sort of nb_j[a:b] (a row of ~3 pairs, usually sorted already)."""
    for p in range(a + 1, b):
        v = nb_j[p]
        q = p - 1
        while q >= a and nb_j[q] > v:
            nb_j[q + 1] = nb_j[q]
            q -= 1
        nb_j[q + 1] = v


@_jit
def cell_order(x, r, members, xs, rs, lo, hi):
    """xs[q] (N, 2), rs[q]: position [m] and radius [m] of ball members[q], q in lo..hi-1: the
    candidates of a search in the order it reads them (in a row, instead of scattered; 1.07x)."""
    for q in range(lo, hi):
        j = members[q]
        xs[q, 0], xs[q, 1], rs[q] = x[j, 0], x[j, 1], r[j]


@_jit
def pair_rows(x, r, skin, cid, cstart, members, ncx, xs, rs, lo, hi, nb_start, nb_j, count, end):
    """The rows of balls lo..hi-1 of the half list (pairs i < j closer than r_i + r_j + skin, from
    the bins of :func:`bin_balls` and :func:`cell_order`'s copy), each sorted by j, written into
    nb_j from ``count`` on while below ``end``; nb_start[i] = where row i starts. Returns the count
    after them (beyond ``end``: they did not fit, and the rows are not valid).

    A candidate is stored whether it is a pair or not and the count moves on only for a pair: no
    branch on the test, whose outcome is a coin toss (1.24x faster than branching on it)."""
    for i in range(lo, hi):
        nb_start[i] = count
        row0 = count
        xi, yi, ri = x[i, 0], x[i, 1], r[i]
        for dy in range(-1, 2):
            row = cid[i] + dy * ncx
            for q in range(cstart[row - 1], cstart[row + 2]):  # three cells of a row are contiguous
                j = members[q]
                ddx = xs[q, 0] - xi
                ddy = xs[q, 1] - yi
                cut = ri + rs[q] + skin
                if count < end:
                    nb_j[count] = j
                count += (j > i) & (ddx * ddx + ddy * ddy < cut * cut)
        _sort_row(nb_j, row0, min(count, end))
    return count


@_jit
def build_pairs_binned(x, r, skin, cid, cstart, members, ncx, nb_start, nb_j):
    """Half neighbour list from the bins of :func:`bin_balls`: pairs i < j closer than
    r_i + r_j + skin, each row sorted by j (so that history can be carried over by a merge).

    Fills ``nb_start`` (N + 1,) and ``nb_j``; returns the number of pairs, or -needed if
    ``nb_j`` is too small (nothing else is valid then).
    """
    n = x.shape[0]
    xs, rs = np.empty((n, 2)), np.empty(n)
    cell_order(x, r, members, xs, rs, 0, n)
    count = pair_rows(x, r, skin, cid, cstart, members, ncx, xs, rs, 0, n, nb_start, nb_j, 0, nb_j.shape[0])
    nb_start[n] = count
    if count > nb_j.shape[0]:
        return -count
    return count


def _build_pairs_split(x, r, skin, cid, cstart, members, ncx, nb_start, nb_j, old_start, nch):
    """:func:`build_pairs_binned` on ``nch`` threads, the same list: chunk c (balls c N / nch ..
    (c + 1) N / nch - 1) writes its rows into its own region of a scratch list, sized by the
    chunk's share of the old list ``old_start`` (in the same numbering) plus an equal share of the
    room left, and the regions are then copied into place. Returns (whether every chunk's rows
    fitted its region, the count or -needed as build_pairs_binned); if they did not, nothing is
    valid and the caller builds serially."""
    n = x.shape[0]
    cap = nb_j.shape[0]
    bounds = np.empty(nch + 1, np.int64)
    for c in range(nch + 1):
        bounds[c] = c * n // nch
    room = max(cap - old_start[n], 0) // nch
    region = np.empty(nch + 1, np.int64)
    region[0] = 0
    for c in range(nch):
        region[c + 1] = region[c] + old_start[bounds[c + 1]] - old_start[bounds[c]] + room
    xs, rs, tmp, ends = np.empty((n, 2)), np.empty(n), np.empty(region[nch], np.int64), np.empty(nch, np.int64)
    for c in prange(nch):
        cell_order(x, r, members, xs, rs, bounds[c], bounds[c + 1])
    for c in prange(nch):
        ends[c] = pair_rows(x, r, skin, cid, cstart, members, ncx, xs, rs, bounds[c], bounds[c + 1], nb_start, tmp,
                            region[c], region[c + 1])
    offset = np.zeros(nch + 1, np.int64)
    for c in range(nch):
        if ends[c] > region[c + 1]:
            return False, 0
        offset[c + 1] = offset[c] + ends[c] - region[c]
    count = offset[nch]
    if count > cap:
        return True, -count
    for c in prange(nch):
        _move_rows(nb_start, nb_j, tmp, bounds[c], bounds[c + 1], region[c], ends[c], offset[c])
    nb_start[n] = count
    return True, count


@_jit
def _move_rows(nb_start, nb_j, tmp, lo, hi, first, end, to):
    """Rows of balls lo..hi-1, tmp[first:end], to nb_j from ``to`` on, their starts with them."""
    shift = to - first
    for i in range(lo, hi):
        nb_start[i] += shift
    nb_j[to:to + end - first] = tmp[first:end]


build_pairs_split = _jit_parallel(_build_pairs_split)
build_pairs_split_serial = _jit(_build_pairs_split)  # the same source, prange as range (tests)


@_jit
def build_pairs_cells(x, r, skin, nb_start, nb_j):
    """The binned half list for positions x (N, 2), radii r (N,) [m] (see
    :func:`build_pairs_binned`)."""
    cid, cstart, members, ncx = bin_balls(x, _cut_off(r, skin), 4 * x.shape[0] + 64)
    return build_pairs_binned(x, r, skin, cid, cstart, members, ncx, nb_start, nb_j)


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
def carry_rows(old, new, lo, hi):
    """Copy each surviving pair's history from the Pairs ``old`` to ``new`` (rows sorted by j),
    rows lo..hi-1."""
    for i in range(lo, hi):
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
def carry_history(old, new):
    """Copy each surviving pair's history from the Pairs ``old`` to ``new`` (rows sorted by j)."""
    carry_rows(old, new, 0, new.start.shape[0] - 1)


@_jit_parallel
def carry_history_split(old, new, nch):
    """:func:`carry_history` on ``nch`` threads (rows are independent: the same result)."""
    n = new.start.shape[0] - 1
    for c in prange(nch):
        carry_rows(old, new, c * n // nch, (c + 1) * n // nch)


@_jit
def copy_range(src, dst, lo, hi):
    """Pairs lo..hi-1 of the Pairs src into dst (j, h, on)."""
    dst.j[lo:hi] = src.j[lo:hi]
    dst.h[lo:hi, :] = src.h[lo:hi, :]
    dst.on[lo:hi] = src.on[lo:hi]


@_jit
def copy_pairs(src, dst):
    """dst := src (the listed pairs only)."""
    dst.start[:] = src.start
    copy_range(src, dst, 0, src.start[src.start.shape[0] - 1])


@_jit_parallel
def copy_pairs_split(src, dst, nch):
    """:func:`copy_pairs` on ``nch`` threads. (Every parallel loop here calls a compiled function
    for its body: numba's parallel pass turned a slice store into a namedtuple's array, written in
    the loop itself, into a store into a copy.)"""
    count = src.start[src.start.shape[0] - 1]
    dst.start[:] = src.start
    for c in prange(nch):
        copy_range(src, dst, c * count // nch, (c + 1) * count // nch)


@_jit
def translate_pairs(old, inv, new):
    """The list ``old`` in a new numbering (ball k becomes inv[k]) into ``new``: each pair's ends
    mapped (and swapped where the order of its ends changes), rows re-sorted by j, history kept."""
    n = inv.shape[0]
    count = old.start[n]
    fill = np.zeros(n + 1, np.int64)
    for i in range(n):
        for q in range(old.start[i], old.start[i + 1]):
            fill[min(inv[i], inv[old.j[q]]) + 1] += 1
    for i in range(n):
        fill[i + 1] += fill[i]
    new.start[:] = fill
    for i in range(n):
        for q in range(old.start[i], old.start[i + 1]):
            a, b = inv[i], inv[old.j[q]]
            lo = min(a, b)
            p = fill[lo]
            fill[lo] += 1
            new.j[p] = max(a, b)
            new.h[p, :] = old.h[q, :]
            new.on[p] = old.on[q]
    nh = new.h.shape[1]
    hrow = np.empty(nh)
    for i in range(n):  # insertion sort of each row by j, history alongside
        a, b = new.start[i], new.start[i + 1]
        for p in range(a + 1, b):
            v, on = new.j[p], new.on[p]
            for c in range(nh):
                hrow[c] = new.h[p, c]
            q = p - 1
            while q >= a and new.j[q] > v:
                new.j[q + 1], new.on[q + 1] = new.j[q], new.on[q]
                new.h[q + 1, :] = new.h[q, :]
                q -= 1
            new.j[q + 1], new.on[q + 1] = v, on
            for c in range(nh):
                new.h[q + 1, c] = hrow[c]
    return count


@_jit
def renumber(perm, b, s, nbr, walls):
    """Renumber the balls: new ball k is old ball perm[k]. Every per-ball array moves with it
    (the balls, the step's scratch, the reference and body-frame positions, the wall candidates
    and their history, ``nbr.order``); the pair list is translated by :func:`rebuild`."""
    for a in (b.x, b.v, b.acc, s.xt, s.vh, s.vp, nbr.x_ref, nbr.xb, nbr.xb_ref):
        a[:, :] = a[perm]
    for a in (b.th, b.w, b.alpha, b.r, b.m, b.inertia, s.wh, s.wp):
        a[:] = a[perm]
    b.mat[:] = b.mat[perm]
    nbr.order[:] = nbr.order[perm]
    walls.n[:] = walls.n[perm]
    walls.s[:, :] = walls.s[perm]
    walls.on[:, :] = walls.on[perm]
    n, kw = walls.s.shape
    h = walls.h.reshape((n, kw, walls.h.shape[1]))
    h[:, :, :] = h[perm]


@_jit
def wall_rows(xb, r, skin, walls, lo, hi):
    """:func:`build_walls` for balls lo..hi-1; False at the first ball with too many candidates."""
    kw = walls.s.shape[1]
    seg, conc, conv = walls.seg, walls.conc, walls.conv
    ns = seg.shape[0] + conc.shape[0] + conv.shape[0]
    new_s = np.empty(ns, np.int64)
    nh = walls.h.shape[1]
    new_h = np.empty((kw, nh))
    new_on = np.empty(kw, np.uint8)
    for i in range(lo, hi):
        c = 0
        for s in range(ns):
            d, _, _, _ = surface_contact(xb[i, 0], xb[i, 1], s, seg, conc, conv)
            if d < r[i] + skin:
                new_s[c] = s
                c += 1
        if c > kw:
            return False
        for p in range(c):
            new_on[p] = 0
            for k in range(nh):
                new_h[p, k] = 0.0
            for q in range(walls.n[i]):
                if walls.s[i, q] == new_s[p]:
                    for k in range(nh):
                        new_h[p, k] = walls.h[i * kw + q, k]
                    new_on[p] = walls.on[i, q]
        for q in range(c):
            walls.s[i, q] = new_s[q]
            for k in range(nh):
                walls.h[i * kw + q, k] = new_h[q, k]
            walls.on[i, q] = new_on[q]
        walls.n[i] = c
    return True


@_jit
def build_walls(xb, r, skin, walls):
    """Per ball, the surfaces within reach (distance < r + skin, body frame), history carried
    over by surface id. Returns False, leaving that ball and those after it as they were, if a ball
    has more candidates than ``walls.s`` has columns (a retry with more columns gives the same)."""
    return wall_rows(xb, r, skin, walls, 0, xb.shape[0])


@_jit_parallel
def build_walls_split(xb, r, skin, walls, nch):
    """:func:`build_walls` on ``nch`` threads. On False, the balls of other chunks may have their
    new candidates already; a retry gives the same all the same (a ball's new list, history
    carried from itself by surface id, is its list again)."""
    n = xb.shape[0]
    fits = np.ones(nch, np.bool_)
    for c in prange(nch):
        fits[c] = wall_rows(xb, r, skin, walls, c * n // nch, (c + 1) * n // nch)
    return fits.all()


@_jit
def body_positions(x, pose, xb):
    """Lab positions x (N, 2) into the chamber's body frame at ``pose``: fills xb (N, 2)."""
    for i in range(x.shape[0]):
        xb[i, 0], xb[i, 1] = body_from_lab(x[i, 0], x[i, 1], pose.c, pose.s, pose.ox, pose.oy)
