"""Compiled reads and writes at raw addresses, for :class:`drumsim.backends.pymunk_bodies.DirectBodies`
and :class:`drumsim.backends.pymunk_arbiters.DirectArbiters` (which say why, and check before any
of this runs that the addresses and offsets are pymunk's)."""
from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from .compiled import jit


def _loader(result, ir_type, widen: str | None, doc: str):
    """An intrinsic: the value of ``ir_type`` at an address (uint64), as numba's ``result``
    (``widen``: 'sext' for a narrower signed integer)."""

    def load(typingctx, address):
        def codegen(context, builder, signature, args):
            value = builder.load(builder.inttoptr(args[0], ir_type().as_pointer()))
            return getattr(builder, widen)(value, ir.IntType(64)) if widen else value

        return result(types.uint64), codegen

    load.__doc__ = doc
    return intrinsic(load)


_load = _loader(types.float64, ir.DoubleType, None, "The double at the address.")
_load_word = _loader(types.uint64, lambda: ir.IntType(64), None, "The 8-byte unsigned integer (or pointer) at the address.")
_load_int32 = _loader(types.int64, lambda: ir.IntType(32), "sext", "The C int (an enum) at the address.")
_load_int8 = _loader(types.int64, lambda: ir.IntType(8), "sext", "The one-byte cpBool at the address.")


@intrinsic
def _store(typingctx, address, value):
    """Store the double ``value`` at ``address`` (uint64)."""

    def codegen(context, builder, signature, args):
        builder.store(args[1], builder.inttoptr(args[0], ir.DoubleType().as_pointer()))
        return context.get_dummy_value()

    return types.void(types.uint64, types.float64), codegen


@jit
def gather(addresses, words, out):
    """out[b, c] = word words[c] (8-byte units) of the struct at addresses[b]."""
    for b in range(addresses.shape[0]):
        for c in range(words.shape[0]):
            out[b, c] = _load(addresses[b] + np.uint64(8 * words[c]))


@jit
def scatter(addresses, words, values):
    """Word words[c] of the struct at addresses[b] = values[b, c]."""
    for b in range(addresses.shape[0]):
        for c in range(words.shape[0]):
            _store(addresses[b] + np.uint64(8 * words[c]), values[b, c])


@jit
def gather_words(addresses, offset):
    """The 8-byte word at byte ``offset`` of the struct at each of ``addresses`` (uint64)."""
    out = np.empty_like(addresses)
    for b in range(addresses.shape[0]):
        out[b] = _load_word(addresses[b] + offset)
    return out
