"""Threads of the Hertz kernels: the balls split into chunks, the edge pairs between chunks,
the chunks' logs merged in order (:mod:`.hertz_kernels` runs them).

**Threads, without changing a bit.** Balls are split into T contiguous chunks, ``Chunks.bounds`` (T
+ 1,), balanced by work; chunk c owns balls lo..hi-1 and the pair rows starting there. A pair (i, j)
whose j lies beyond hi (an *edge* pair) would write to another chunk's ball: its force is computed
first, for all chunks at once (:func:`.hertz_kernels.ball_contacts` with ``edges``), into a slot;
then every chunk (:func:`.hertz_kernels.chunk_step`) resets its balls' sums, adds the edge forces
that other chunks' rows give its balls (in row order), runs its rows and walls as the serial loop
does (an edge pair's slot in its place in the row), and finishes its balls' step. Each ball's forces
are therefore summed in exactly the serial order, and the logs (impact rows, contact rows, the
chamber's work) are merged in chunk order, which is the serial order: **any thread count gives bit-
identical results** (tested for 1 to 4 chunks), and the choice of numba threading layer (which
thread takes which chunk) does not matter. Per step: one parallel region for the edge pairs, one for
everything else (forces, kick, the next step's trial drift and rebuild test); the merges, the
binning of a rebuild and the split itself (:func:`partition`) are serial, and the rest of a
rebuild runs on the threads by ball ranges, the same list (:func:`.hertz_kernels.rebuild`).
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from .compiled import jit as _jit

#: the split into T chunks (threads): ``bounds`` (T + 1,) ball ranges (chunk c owns balls
#: bounds[c]..bounds[c + 1] - 1 and their pair rows); ``flag`` (T,) a ball of the chunk has moved
#: half the skin; this step's ``imp_n``, ``rec_n`` (T,) next impact / contact row of each chunk,
#: ``overlap`` (T,) its largest overlap / radius
Chunks = namedtuple("Chunks", "bounds flag imp_n rec_n overlap")
#: edge pairs (j in a later chunk than i), E of them: ``start`` (T + 1,) each chunk's range of
#: ``q`` (pair index) and ``i`` (its row); ``flag`` (E,) what happened (EDGE_*); ``f`` (E, 8): fx,
#: fy [N] on i, l_i F_t, l_j F_t [N m], rolling torque on i [N m], closing speed [m/s], contact
#: point x, y [m]; ``ghost_start`` (T + 1,) each chunk's range of ``ghost``: the slots of the edge
#: pairs whose j it owns, in pair order
Edges = namedtuple("Edges", "start q i flag f ghost_start ghost")
#: with several chunks, the chamber's work terms of each wall contact, summed in ball order after
#: the chunks: ``n`` (T,) contacts chunk c listed in ``row`` from bounds[c] KW on (wall-candidate
#: rows), ``work`` (N KW, 4): the contact's work [J] and angular impulse [N m s], the rolling
#: couple's work and angular impulse
WallLog = namedtuple("WallLog", "n row work")
EDGE_CONTACT, EDGE_FIRST, EDGE_ENDED = 1, 2, 4  # edge_flag bits


def make_chunks(n: int, kw: int, threads: int, edges: int) -> tuple:
    """Empty (Chunks, Edges, WallLog) for n balls, kw wall candidates a ball, ``threads`` chunks and
    room for ``edges`` edge pairs; one chunk: Edges None (the kernels compile their edge-pair
    handling out) and an empty wall log."""
    t = max(1, int(threads))
    e = edges if t > 1 else 0
    w = n * kw if t > 1 else 0
    i64 = np.int64
    return (Chunks(np.zeros(t + 1, i64), np.zeros(t, np.uint8), np.zeros(t, i64), np.zeros(t, i64), np.zeros(t)),
            Edges(np.zeros(t + 1, i64), np.zeros(e, i64), np.zeros(e, i64), np.zeros(e, np.uint8), np.zeros((e, 8)),
                  np.zeros(t + 1, i64), np.zeros(e, i64)) if t > 1 else None,
            WallLog(np.zeros(t, i64), np.zeros(w, i64), np.zeros((w, 4))))


@_jit
def partition(pairs, walls, ch, eg):
    """Split the balls into len(ch.flag) chunks of about equal work (pairs + wall candidates + 1
    a ball), list the edge pairs (j beyond the chunk of i) and, per chunk, the edge slots that
    write to its balls. Returns False if there are more edge pairs than ``eg.q`` holds."""
    nch = ch.flag.shape[0]
    n = pairs.start.shape[0] - 1
    bounds = ch.bounds
    bounds[0], bounds[nch] = 0, n
    if eg is None:  # one chunk (:func:`make_chunks`)
        return True
    total = pairs.start[n] + n + walls.n.sum()
    c, work = 1, 0
    for i in range(n):
        while c < nch and work * nch >= c * total:
            bounds[c] = i
            c += 1
        work += pairs.start[i + 1] - pairs.start[i] + 1 + walls.n[i]
    while c < nch:
        bounds[c] = n
        c += 1
    owner = np.empty(n, np.int64)
    for c in range(nch):
        owner[bounds[c]:bounds[c + 1]] = c
    cap = eg.q.shape[0]
    e = 0
    count = np.zeros(nch + 1, np.int64)
    for c in range(nch):
        eg.start[c] = e
        hi = bounds[c + 1]
        for i in range(bounds[c], hi):
            for q in range(pairs.start[i], pairs.start[i + 1]):
                j = pairs.j[q]
                if j >= hi:
                    if e < cap:
                        eg.q[e], eg.i[e] = q, i
                    count[owner[j] + 1] += 1
                    e += 1
    eg.start[nch] = e
    if e > cap:
        return False
    for c in range(nch):
        count[c + 1] += count[c]
    eg.ghost_start[:] = count
    for k in range(e):  # by the chunk of j, in pair order
        t = owner[pairs.j[eg.q[k]]]
        eg.ghost[count[t]] = k
        count[t] += 1
    return True


@_jit
def open_logs(log, rec, pairs, kw, ch):
    """Where each chunk writes this step: impact and contact rows from its own offset (room for
    all its pairs and wall candidates), its largest overlap from the log's."""
    for c in range(ch.flag.shape[0]):
        lo = ch.bounds[c]
        ch.imp_n[c] = log.imp_n[0] + pairs.start[lo] + lo * kw
        if rec is not None:
            ch.rec_n[c] = rec.n[0] + pairs.start[lo] + lo * kw
        ch.overlap[c] = log.diag[2]


@_jit
def merge_logs(log, rec, pairs, kw, ch, wl, mur):
    """The chunks' rows moved together in chunk order, the chamber's work terms summed in ball
    order, the largest overlap taken: what one serial loop would have written (the caller has
    checked that every chunk's rows fit: :func:`run_steps`)."""
    nch = ch.flag.shape[0]
    diag = log.diag
    k = log.imp_n[0]
    kr = rec.n[0] if rec is not None else 0
    for c in range(nch):
        lo = ch.bounds[c]
        for row in range(log.imp_n[0] + pairs.start[lo] + lo * kw, ch.imp_n[c]):
            if row != k:
                log.imp[k, :] = log.imp[row, :]
            k += 1
        if rec is not None:
            for row in range(rec.n[0] + pairs.start[lo] + lo * kw, ch.rec_n[c]):
                if row != kr:
                    rec.rows[kr, :] = rec.rows[row, :]
                kr += 1
        if nch > 1:
            for p in range(lo * kw, lo * kw + wl.n[c]):
                row = wl.row[p]
                diag[0] += wl.work[row, 0]
                diag[1] -= wl.work[row, 1]
                if mur is not None:
                    diag[0] += wl.work[row, 2]
                    diag[1] -= wl.work[row, 3]
        diag[2] = max(diag[2], ch.overlap[c])
    log.imp_n[0] = k
    if rec is not None:
        rec.n[0] = kr
