"""A monotonic clock callable from compiled code, for wall-clock budgets and timing.

numba has no ``time.perf_counter`` in nopython mode, so this intrinsic calls
POSIX ``clock_gettime(CLOCK_MONOTONIC)`` directly. It is resolved by symbol name
at link time, which keeps the calling kernels cacheable.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from ._jit import kernel

_CLOCK_MONOTONIC = 1  # Linux value


@intrinsic
def _clock_gettime_ns(typingctx):
    signature = types.int64()

    def codegen(context, builder, sig, args):
        i32 = ir.IntType(32)
        i64 = ir.IntType(64)
        timespec = ir.LiteralStructType([i64, i64])
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, _CLOCK_MONOTONIC), ts])
        zero = ir.Constant(i32, 0)
        seconds = builder.load(builder.gep(ts, [zero, zero]))
        nanoseconds = builder.load(builder.gep(ts, [zero, ir.Constant(i32, 1)]))
        return builder.add(builder.mul(seconds, ir.Constant(i64, 1_000_000_000)), nanoseconds)

    return signature, codegen


@kernel
def monotonic_ns():
    """Monotonic time [ns], usable inside compiled kernels."""
    return _clock_gettime_ns()
