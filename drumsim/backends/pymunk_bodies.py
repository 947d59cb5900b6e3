"""Every body's fields in and out of pymunk at once: the adapter's transfers around each step.

One interface, two implementations, the same numbers bit for bit (tests/test_pymunk_backend.py):

* :class:`BatchBodies`, through ``pymunk.batch`` (pymunk's public bulk API);
* :class:`DirectBodies`, which reads and writes the same fields of Chipmunk's ``cpBody`` structs
  in place, from compiled code.

Why the second. pymunk's setters are Chipmunk's ``cpBodySetTorque`` and ``cpBodySetForce``:
``cpBodyActivate(body)`` and then one store. Waking a body walks its arbiters to reset their idle
timers, which does nothing in a space that never puts bodies to sleep (drumsim never turns
sleeping on), yet it was 6-7 % of a pymunk step for the rolling torques alone
(``comparisons/bench_backends.py --breakdown``). The direct path is that store without the walk.

It depends on Chipmunk 7's layout of ``cpBody``, which pymunk does not publish (its cffi type is
opaque), so it is used only after :func:`direct_access_verified` has checked the offsets below
against pymunk's own getters and setters, on a probe body and on every body of the space, and
only while sleeping is off; otherwise (another pymunk, a 32-bit build) the adapter uses
:class:`BatchBodies`.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

#: cpBody fields, as indices of 8-byte words from the struct's start (Chipmunk 7, 64-bit: two
#: function pointers, then m, m_inv, i, i_inv, cog, p, v, f, a, w, t, all cpFloat = double)
WORD = {"mass": 2, "moment": 4, "position": 8, "velocity": 10, "force": 12, "angle": 14,
        "angular_velocity": 15, "torque": 16}
#: cpBody's user data (pymunk's body id, a pointer-sized integer): byte offset from the struct's
#: start (Chipmunk 7, 64-bit), read by pymunk_arbiters once :func:`user_data_verified`
USER_DATA_BYTE = 184
#: components of each field
WIDTH = {"mass": 1, "moment": 1, "position": 2, "velocity": 2, "force": 2, "angle": 1, "angular_velocity": 1,
         "torque": 1}


def _batch_field(batch, name: str):
    return getattr(batch.BodyFields, name.upper())


def _flags(batch, names: tuple[str, ...]):
    """pymunk.batch's BodyFields for these fields."""
    flags = _batch_field(batch, names[0])
    for name in names[1:]:
        flags |= _batch_field(batch, name)
    return flags


def _columns(batch, names: tuple[str, ...]) -> tuple[int, dict[str, int]]:
    """The float stride and each field's first column in pymunk.batch's layout of these fields."""
    lay = batch.get_body_layout(_flags(batch, names))
    return lay.float_stride, {name: lay[_batch_field(batch, name)][0] for name in names}


class BatchBodies:
    """Through ``pymunk.batch``, in the space's body order.

    ``reader(names)`` gives a function of no arguments that returns (bodies, stride) float64 with
    the fields' columns at :meth:`columns` (valid until that reader runs again); ``writer(name,
    values)`` a function that writes the current contents of ``values`` ((bodies,) or (bodies, 2),
    contiguous float64, kept by reference) to that field of every body."""

    direct = False

    def __init__(self, space, bodies) -> None:
        import pymunk.batch as batch

        self.space, self.batch, self.n_bodies = space, batch, len(bodies)

    def columns(self, names: tuple[str, ...]) -> tuple[int, dict[str, int]]:
        return _columns(self.batch, names)

    def reader(self, names: tuple[str, ...]) -> Callable[[], np.ndarray]:
        batch, space, flags = self.batch, self.space, _flags(self.batch, names)
        stride = self.columns(names)[0]
        buf = batch.Buffer()

        def read() -> np.ndarray:
            buf.clear()
            batch.get_space_bodies(space, flags, buf)
            return np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, stride)

        return read

    def writer(self, name: str, values: np.ndarray) -> Callable[[], None]:
        batch, space, flag = self.batch, self.space, _batch_field(self.batch, name)
        buf = batch.Buffer()
        buf.set_float_buf(_by_reference(values, self.n_bodies, name))

        def write() -> None:
            batch.set_space_bodies(space, flag, buf)

        return write


class DirectBodies(BatchBodies):
    """In place in the cpBody structs (see the module docstring); the same readers and writers."""

    direct = True

    def __init__(self, space, bodies) -> None:
        super().__init__(space, bodies)
        from . import pymunk_memory

        self.kernels = pymunk_memory
        self.addresses = body_addresses(bodies)

    def reader(self, names: tuple[str, ...]) -> Callable[[], np.ndarray]:
        stride, first = self.columns(names)
        if stride != sum(WIDTH[name] for name in names):
            raise RuntimeError("pymunk.batch pads this layout; DirectBodies does not know its columns")
        words = np.empty(stride, np.int64)  # the struct word of each column
        for name in names:
            words[first[name]:first[name] + WIDTH[name]] = WORD[name] + np.arange(WIDTH[name])
        out = np.zeros((self.n_bodies, stride))
        gather, addresses = self.kernels.gather, self.addresses

        def read() -> np.ndarray:
            gather(addresses, words, out)
            return out

        return read

    def writer(self, name: str, values: np.ndarray) -> Callable[[], None]:
        flat = _by_reference(values, self.n_bodies, name).reshape(self.n_bodies, WIDTH[name])
        words = WORD[name] + np.arange(WIDTH[name], dtype=np.int64)
        scatter, addresses = self.kernels.scatter, self.addresses

        def write() -> None:
            scatter(addresses, words, flat)

        return write


def _by_reference(values: np.ndarray, n_bodies: int, name: str) -> np.ndarray:
    """``values`` as one flat view (bodies x the field's components), never a copy: a writer
    keeps it and writes whatever it holds when called."""
    flat = values.reshape(-1)
    if values.dtype != np.float64 or flat.size != n_bodies * WIDTH[name] or not np.shares_memory(flat, values):
        raise ValueError(f"the {name} writer needs a contiguous float64 array of {n_bodies} x {WIDTH[name]} "
                         "values (it keeps them by reference)")
    return flat


def body_addresses(bodies) -> np.ndarray:
    """The cpBody address of each body (uint64); valid while the Body objects live."""
    from pymunk._chipmunk_cffi import ffi

    return np.array([int(ffi.cast("uintptr_t", b._body)) for b in bodies], dtype=np.uint64)


def direct_access_verified(space, bodies) -> bool:
    """Whether :class:`DirectBodies` reads and writes what pymunk's getters and setters do here:
    the space does not sleep bodies, and the offsets of :data:`WORD` hold pymunk's values, on a
    probe body with a distinct value in every field (and a store read back through pymunk) and
    on the position, velocity, angle, spin, mass and moment of each body of ``bodies``."""
    import pymunk
    from pymunk._chipmunk_cffi import ffi

    if ffi.sizeof("void *") != 8 or math.isfinite(space.sleep_time_threshold):
        return False
    from . import pymunk_memory

    probe = pymunk.Body(2.5, 7.25)
    probe.position, probe.velocity, probe.force = (11.0, 13.0), (17.0, 19.0), (37.0, 41.0)
    probe.angle, probe.angular_velocity, probe.torque = 23.0, 29.0, 31.0

    def public(b) -> list[float]:
        return [b.mass, b.moment, *b.position, *b.velocity, *b.force, b.angle, b.angular_velocity, b.torque]

    names = ("mass", "moment", "position", "velocity", "force", "angle", "angular_velocity", "torque")
    words = np.concatenate([WORD[k] + np.arange(WIDTH[k]) for k in names]).astype(np.int64)
    out = np.zeros((1, len(words)))
    pymunk_memory.gather(body_addresses([probe]), words, out)
    if out[0].tolist() != public(probe):
        return False
    pymunk_memory.scatter(body_addresses([probe]), words[-1:], np.array([[43.0]]))
    if probe.torque != 43.0:
        return False
    dynamic = [b for b in bodies if b.body_type == pymunk.Body.DYNAMIC]
    if dynamic:
        out = np.zeros((len(dynamic), len(words)))
        pymunk_memory.gather(body_addresses(dynamic), words, out)
        if not np.array_equal(out[:, :-1], np.array([public(b)[:-1] for b in dynamic])):  # all but the torque
            return False
    return True


def user_data_verified(bodies) -> bool:
    """Whether :data:`USER_DATA_BYTE` holds ``cpBodyGetUserData`` (pymunk's id) of every body."""
    from pymunk._chipmunk_cffi import ffi, lib

    from . import pymunk_memory

    if not bodies:
        return True
    want = np.array([int(ffi.cast("uintptr_t", lib.cpBodyGetUserData(b._body))) for b in bodies], dtype=np.uint64)
    return bool(np.array_equal(pymunk_memory.gather_words(body_addresses(bodies), np.uint64(USER_DATA_BYTE)), want))


def body_transfers(space, bodies, allow_direct: bool = True) -> BatchBodies:
    """:class:`DirectBodies` where :func:`direct_access_verified` allows it, else :class:`BatchBodies`."""
    if allow_direct and direct_access_verified(space, bodies):
        return DirectBodies(space, bodies)
    return BatchBodies(space, bodies)
