"""Each pymunk step's arbiters in bulk, as the adapter's kernel reads them: one interface, two
implementations, the same rows bit for bit (tests/test_pymunk_backend.py).

* :class:`BatchArbiters`, through ``pymunk.batch.get_space_arbiters`` (pymunk's public bulk API);
* :class:`DirectArbiters`, the same rows read in place. Chipmunk's own iterator over the cached
  arbiters (``cpSpaceEachCachedArbiter``, the one pymunk.batch calls, so the rows come in the same
  order) hands a compiled callback each arbiter's address; a compiled loop then reads the fields
  from the ``cpArbiter`` and ``cpContact`` structs, whose layouts pymunk publishes (its cffi
  declarations: the offsets come from ``ffi.offsetof``), and each body's id from its ``cpBody``'s
  user data, at an offset (:data:`.pymunk_bodies.USER_DATA_BYTE`, with the rest of what drumsim
  knows of cpBody) checked against ``cpBodyGetUserData`` on every body of the space.

Why the second. pymunk.batch makes about ten calls into the library an arbiter (the getters, and
array pushes that test for growth each time): ~35 ns an arbiter, 9.5 % of a pymunk step at N = 500
(rolling); read in place, 5.2 % (``comparisons/bench_backends.py --breakdown``; in a loop on a
settled bed of 500, 24 us against 5 to 9 us a read).

What it re-derives from Chipmunk's getters (``cpArbiter.c``), for an arbiter that is not swapped:
bodies (a, b); normal n; first contact = state FIRST_COLLISION; the contacts counted only while the
arbiter is live (state below CACHED); total impulse -sum_i rotate(n, (jn_i, jt_i)), summed in
Chipmunk's order. Chipmunk swaps an arbiter's pair to match a collision handler's order, which no
space built with pymunk 7 has done here; a swapped arbiter, or any difference from pymunk.batch on a
probe space (handlers registered both ways round, a cached arbiter, first and later contacts) or on
the first reads of the run's own space that find arbiters, sends the reader to pymunk.batch for
good (``reason`` says why).
"""
from __future__ import annotations

import functools

import numpy as np
from numba import cfunc, types
from numba import carray

from .compiled import jit
from . import pymunk_bodies
from .pymunk_memory import _load, _load_int8, _load_int32, _load_word

#: the fields DirectArbiters reads; any other asked for (the parts' contact points) -> pymunk.batch
DIRECT_FIELDS = ("BODY_A_ID", "BODY_B_ID", "IS_FIRST_CONTACT", "NORMAL", "TOTAL_IMPULSE")
#: reads of the run's space with arbiters that DirectArbiters also makes through pymunk.batch
CHECKED_READS = 3
_FIRST_COLLISION, _CACHED = 0, 3  # enum cpArbiterState


class BatchArbiters:
    """Through ``pymunk.batch``. :meth:`read` returns (ints (A, int_stride) uint64, floats
    (A, float_stride) float64) in pymunk.batch's layout of ``fields``, one row an arbiter (valid
    until the next read); ``column(name)`` the first column of a field."""

    direct = False
    reason = ""

    def __init__(self, space, fields) -> None:
        import pymunk.batch as batch

        self.space, self.batch, self.fields = space, batch, fields
        self.layout = batch.get_arbiter_layout(fields)
        self.int_stride, self.float_stride = self.layout.int_stride, self.layout.float_stride
        self._buf = batch.Buffer()

    def column(self, name: str) -> int:
        return self.layout[getattr(self.batch.ArbiterFields, name)][0]

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        buf = self._buf
        buf.clear()
        self.batch.get_space_arbiters(self.space, self.fields, buf)
        return (np.frombuffer(buf.int_buf(), dtype=np.uint64).reshape(-1, self.int_stride),
                np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, self.float_stride))


@cfunc(types.void(types.uint64, types.CPointer(types.uint64)), cache=True)
def _collect(arbiter, data):
    """Chipmunk's arbiter callback: data = [count, capacity, address...]; every arbiter counted,
    addresses kept while they fit."""
    head = carray(data, 2)
    k, capacity = head[0], head[1]
    if k < capacity:
        carray(data, capacity + 2)[2 + k] = arbiter
    head[0] = k + 1


@jit
def gather_arbiters(found, offsets, cols, ai, af):
    """The rows of the arbiters ``found`` (filled by :func:`_collect`; its count reset to 0) into
    ``ai``, ``af`` at ``cols`` (a-id, b-id, first-contact int columns, normal, impulse float
    columns; -1 absent); ``offsets``: cpArbiter body_a, body_b, count, contacts, n, swapped, state,
    then cpContact's size, jnAcc, jtAcc, then cpBody's user data (bytes). Returns the count, or
    -1 if an arbiter is swapped (nothing here knows that case)."""
    m = np.int64(found[0])
    found[0] = 0
    if m > ai.shape[0]:
        return m
    o_a, o_b, o_count, o_contacts, o_n, o_swapped, o_state = offsets[0], offsets[1], offsets[2], offsets[3], \
        offsets[4], offsets[5], offsets[6]
    c_size, c_jn, c_jt, o_user = offsets[7], offsets[8], offsets[9], offsets[10]
    c_ida, c_idb, c_first, c_normal, c_impulse = cols[0], cols[1], cols[2], cols[3], cols[4]
    for k in range(m):
        arb = found[2 + k]
        if _load_int8(arb + o_swapped) != 0:
            return -1
        state = _load_int32(arb + o_state)
        nx, ny = _load(arb + o_n), _load(arb + o_n + np.uint64(8))
        if c_ida >= 0:
            ai[k, c_ida] = _load_word(_load_word(arb + o_a) + o_user)
        if c_idb >= 0:
            ai[k, c_idb] = _load_word(_load_word(arb + o_b) + o_user)
        if c_first >= 0:
            ai[k, c_first] = 1 if state == _FIRST_COLLISION else 0
        if c_normal >= 0:
            af[k, c_normal], af[k, c_normal + 1] = nx, ny
        if c_impulse >= 0:
            sx = sy = 0.0
            if state < _CACHED:
                contacts = _load_word(arb + o_contacts)
                for c in range(_load_int32(arb + o_count)):
                    con = contacts + np.uint64(c) * c_size
                    jn, jt = _load(con + c_jn), _load(con + c_jt)
                    sx += nx * jn - ny * jt  # cpvrotate(n, (jn, jt))
                    sy += ny * jn + nx * jt
            af[k, c_impulse], af[k, c_impulse + 1] = -sx, -sy
    return m


class DirectArbiters(BatchArbiters):
    """In place in the cpArbiter structs (see the module docstring); the same rows. Falls back to
    pymunk.batch for good (``direct`` False, ``reason`` why) if a row ever could differ."""

    direct = True

    def __init__(self, space, fields) -> None:
        super().__init__(space, fields)
        from pymunk._chipmunk_cffi import ffi, lib

        arb = {f: ffi.offsetof("struct cpArbiter", f) for f in ("body_a", "body_b", "count", "contacts", "n",
                                                                 "swapped", "state")}
        self._offsets = np.array([*arb.values(), ffi.sizeof("struct cpContact"), ffi.offsetof("struct cpContact", "jnAcc"),
                                  ffi.offsetof("struct cpContact", "jtAcc"), pymunk_bodies.USER_DATA_BYTE],
                                 dtype=np.uint64)
        names = [f.name for f in self.batch.ArbiterFields if f.name in DIRECT_FIELDS and f in fields]
        self._cols = np.array([self.column(n) if n in names else -1 for n in DIRECT_FIELDS], dtype=np.int64)
        self._each, self._space_c = lib.cpSpaceEachCachedArbiter, space._space
        self._callback = ffi.cast("void (*)(cpArbiter *, void *)", _collect.address)
        self._ffi = ffi
        self._grow(1024)
        self._checks = CHECKED_READS

    def _grow(self, capacity: int) -> None:
        self._found = np.zeros(capacity + 2, np.uint64)
        self._found[1] = capacity
        self._data = self._ffi.cast("void *", self._found.ctypes.data)
        self._ai = np.zeros((capacity, self.int_stride), np.uint64)
        self._af = np.zeros((capacity, self.float_stride))

    def _direct_read(self) -> tuple[np.ndarray, np.ndarray] | None:
        while True:
            self._each(self._space_c, self._callback, self._data)
            m = gather_arbiters(self._found, self._offsets, self._cols, self._ai, self._af)
            if m < 0:
                return None
            if m <= len(self._ai):
                return self._ai[:m], self._af[:m]
            self._grow(2 * m)

    def fall_back(self, reason: str) -> None:
        self.direct, self.reason = False, reason

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.direct:
            return super().read()
        rows = self._direct_read()
        if rows is None:
            self.fall_back("a swapped arbiter")
            return super().read()
        if self._checks and len(rows[0]):
            self._checks -= 1
            ref = super().read()
            if not same_rows(rows, ref):
                self.fall_back("a row differed from pymunk.batch's")
                return ref
        return rows


@functools.cache
def probe_agrees() -> bool:
    """Whether DirectArbiters reads what pymunk.batch does on a small space with every case it
    meets: collision handlers registered both ways round, first contacts and later ones, ball-wall
    and ball-ball, and an arbiter kept cached after its contact ended (persistence 3). Once a
    process: it tests this pymunk build, not a scene."""
    import pymunk
    import pymunk.batch

    space = pymunk.Space()
    space.collision_persistence, space.gravity = 3, (0.0, -9.81)
    floor = pymunk.Segment(space.static_body, (-20.0, 0.0), (20.0, 0.0), 0.1)
    floor.collision_type, floor.friction = 9, 0.7
    space.add(floor)
    bodies = []
    for k, (ta, tb) in enumerate([(1, 2), (4, 3), (5, 6), (8, 7)]):
        for x, ct in ((5.0 * k, ta), (5.0 * k + 1.8, tb)):
            body = pymunk.Body(1.0 + k, 0.7)
            body.position, body.velocity, body.angular_velocity = (x, 0.95), (0.3 * k, -0.2), 0.5 - k
            shape = pymunk.Circle(body, 1.0)
            shape.collision_type, shape.friction = ct, 0.5
            space.add(body, shape)
            bodies.append(body)
        space.on_collision(ta if k % 2 else tb, tb if k % 2 else ta, pre_solve=lambda arbiter, s, d: None)
        space.on_collision(ta, 9, pre_solve=lambda arbiter, s, d: None)
    A = pymunk.batch.ArbiterFields
    fields = A.BODY_A_ID | A.BODY_B_ID | A.IS_FIRST_CONTACT | A.NORMAL | A.TOTAL_IMPULSE
    direct, batch = DirectArbiters(space, fields), BatchArbiters(space, fields)
    direct._checks = 0  # compared here instead
    if not pymunk_bodies.user_data_verified(bodies):
        return False
    listed = []
    for step in range(3):
        space.step(0.01)
        if step == 1:
            bodies[-1].position = (bodies[-1].position.x, 5.0)  # its contacts end: cached, still listed
        rows, ref = direct.read(), batch.read()
        if not direct.direct or not same_rows(rows, ref):
            return False
        listed.append(len(ref[0]))
    return listed[2] == listed[1] > 0 and np.any(ref[0][:, direct.column("IS_FIRST_CONTACT")] == 0)


def same_rows(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """The same rows to the bit (a signed zero too)."""
    return all(x.shape == y.shape and np.array_equal(x.view(np.uint64), y.view(np.uint64)) for x, y in zip(a, b))


def arbiter_reads(space, bodies, fields, allow_direct: bool = True) -> BatchArbiters:
    """:class:`DirectArbiters` where the fields allow it and it is verified (64-bit, the bodies' user
    data, :func:`probe_agrees`), else :class:`BatchArbiters`."""
    if allow_direct:
        from pymunk._chipmunk_cffi import ffi

        other = [f.name for f in type(fields) if f in fields and f.name not in DIRECT_FIELDS]
        if (not other and ffi.sizeof("void *") == 8 and ffi.sizeof("cpBool") == 1
                and ffi.sizeof("enum cpArbiterState") == 4 and pymunk_bodies.user_data_verified(bodies) and probe_agrees()):
            return DirectArbiters(space, fields)
    return BatchArbiters(space, fields)
