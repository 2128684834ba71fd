"""Work shared among numba's threads as they come free: an atomic counter that hands out task indices.

A `prange` over tasks splits them among the threads in fixed shares, before any runs; where a few tasks take
most of the time (the largest collision-risk component of a planning cycle, often 2-12 ms against tens of
microseconds for most), one thread works on while the other waits. With `fetch_add`, each thread takes the next
task when it finishes one (on Helsinki-200's captured cycles: 0.56 s against 0.76 s of the components' solves on
two threads, 0.96 s on one). The iLQR warm starts (1 to 30 iterations a vehicle) and the pairs' collision rows
are handed out the same way. Which thread solves a task changes nothing in its result.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def fetch_add(typingctx, counter, index, value):
    """counter[index] += value, atomically (no other thread's add between the read and the write); returns the
    value before. counter: a 1-D int64 array; index, value: integers.

    numba's optimiser does not see this write: in the function whose parallel loop added, read the counter as
    fetch_add(counter, index, 0), not counter[index] (which may give the value it held before the loop)."""
    if not (isinstance(counter, types.Array) and counter.ndim == 1 and counter.dtype == types.int64
            and isinstance(index, types.Integer) and isinstance(value, types.Integer)):
        return None
    signature = types.int64(counter, index, value)

    def codegen(context, builder, sig, args):
        array_type, index_type, value_type = sig.args
        array, at, amount = args
        ary = context.make_array(array_type)(context, builder, array)
        at = context.cast(builder, at, index_type, types.intp)
        pointer = cgutils.get_item_pointer(context, builder, array_type, ary, [at])
        return builder.atomic_rmw("add", pointer, context.cast(builder, amount, value_type, types.int64),
                                  "monotonic")

    return signature, codegen
