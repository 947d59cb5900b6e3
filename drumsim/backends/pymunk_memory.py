"""Compiled reads and writes of doubles at raw addresses, for
:class:`drumsim.backends.pymunk_bodies.DirectBodies` (which says why, and checks before any of this
runs that the addresses and offsets are pymunk's)."""
from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import intrinsic

from .compiled import jit


@intrinsic
def _load(typingctx, address):
    """The double at ``address`` (uint64)."""
    from llvmlite import ir

    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

    return types.float64(types.uint64), codegen


@intrinsic
def _store(typingctx, address, value):
    """Store the double ``value`` at ``address`` (uint64)."""
    from llvmlite import ir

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


@intrinsic
def _load_word(typingctx, address):
    """The 8-byte unsigned integer (or pointer) at ``address`` (uint64)."""
    from llvmlite import ir

    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(64).as_pointer()))

    return types.uint64(types.uint64), codegen


def _integer_load(bits: int, doc: str):
    """An intrinsic: the signed integer of ``bits`` bits at an address (uint64), widened to int64."""

    def load(typingctx, address):
        from llvmlite import ir

        def codegen(context, builder, signature, args):
            value = builder.load(builder.inttoptr(args[0], ir.IntType(bits).as_pointer()))
            return builder.sext(value, ir.IntType(64))

        return types.int64(types.uint64), codegen

    load.__doc__ = doc
    return intrinsic(load)


_load_int32 = _integer_load(32, "The C int (an enum) at the address.")
_load_int8 = _integer_load(8, "The one-byte cpBool at the address.")
