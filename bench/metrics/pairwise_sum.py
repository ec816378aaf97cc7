"""``np.sum`` of a float64 array that arrives in chunks, the same float as over the whole array.

numpy adds a contiguous float64 array by pairwise summation (``DOUBLE_pairwise_sum``,
``numpy/_core/src/umath/loops_utils.h.src``): a run of fewer than 8 values is added in order from
0.0; a run of at most 128 with 8 accumulators, combined ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) +
(r6 + r7))``, then the remainder in order; a longer run is split at half its length rounded down
to a multiple of 8, and the two halves' sums are added. The split points depend only on the
length, so :class:`PairwiseSum` knows every leaf run of an ``n``-value sum in advance: it adds up
each leaf as its values arrive (a leaf may straddle two chunks: at most 127 values are carried),
and :meth:`PairwiseSum.total` adds the leaf sums as the recursion would. The result is
``np.add.reduce`` of the concatenated chunks bit for bit (``tests/test_distance_bounded.py``
compares them over many lengths and chunkings), without the array: the Metro distances of a
subdivided million-vertex mesh are 80 M samples, 640 MB a direction.

Hand-written (numba) because numpy offers no streamed reduction with its own summation order.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")
_BLOCK = 128  # numpy's PW_BLOCKSIZE


@njit(**_JIT)
def _leaves(n):
    """Start and length of every leaf run of numpy's pairwise sum of ``n`` values, in order."""
    starts = np.empty(max(2 * (n // 64) + 2, 1), np.int64)
    lengths = np.empty_like(starts)
    stack = np.empty((130, 2), np.int64)
    stack[0, 0], stack[0, 1] = 0, n
    sp, k = 1, 0
    while sp > 0:
        sp -= 1
        s, m = stack[sp, 0], stack[sp, 1]
        if m <= _BLOCK:
            starts[k], lengths[k] = s, m
            k += 1
            continue
        half = m // 2
        half -= half % 8
        stack[sp, 0], stack[sp, 1] = s + half, m - half  # the right half after the left one
        stack[sp + 1, 0], stack[sp + 1, 1] = s, half
        sp += 2
    return starts[:k].copy(), lengths[:k].copy()


@njit(**_JIT)
def _leaf_sum(a, s, n):
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[s + i]
        return res
    r0, r1, r2, r3 = a[s], a[s + 1], a[s + 2], a[s + 3]
    r4, r5, r6, r7 = a[s + 4], a[s + 5], a[s + 6], a[s + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[s + i]
        r1 += a[s + i + 1]
        r2 += a[s + i + 2]
        r3 += a[s + i + 3]
        r4 += a[s + i + 4]
        r5 += a[s + i + 5]
        r6 += a[s + i + 6]
        r7 += a[s + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[s + i]
        i += 1
    return res


@njit(**_JIT)
def _add_leaves(buf, offset, starts, lengths, first, sums):
    """Sum the leaves from ``first`` on that lie inside ``buf`` (values ``offset`` ...); returns
    the first leaf not complete in it."""
    end = offset + buf.shape[0]
    k = first
    while k < starts.shape[0] and starts[k] + lengths[k] <= end:
        sums[k] = _leaf_sum(buf, starts[k] - offset, lengths[k])
        k += 1
    return k


@njit(**_JIT)
def _combine(sums, n, at):
    """The pairwise recursion over the leaf sums: ``(sum of the next n values, next leaf)``."""
    if n <= _BLOCK:
        return sums[at], at + 1
    half = n // 2
    half -= half % 8
    left, at = _combine(sums, half, at)
    right, at = _combine(sums, n - half, at)
    return left + right, at


class PairwiseSum:
    """numpy's sum of ``n`` float64 values, fed in consecutive chunks by :meth:`add`."""

    def __init__(self, n: int):
        self.n = n
        self.starts, self.lengths = _leaves(n)
        self.sums = np.empty(len(self.starts))
        self.next_leaf = 0
        self.seen = 0
        self.carry = np.empty(0)

    def add(self, chunk: np.ndarray) -> None:
        chunk = np.ascontiguousarray(chunk, dtype=np.float64)
        buf = np.concatenate([self.carry, chunk]) if len(self.carry) else chunk
        offset = self.seen - len(self.carry)
        self.next_leaf = _add_leaves(buf, offset, self.starts, self.lengths, self.next_leaf, self.sums)
        self.seen += len(chunk)
        done = self.starts[self.next_leaf] - offset if self.next_leaf < len(self.starts) else len(buf)
        self.carry = buf[done:].copy()

    def total(self) -> float:
        if self.seen != self.n:
            raise ValueError(f"PairwiseSum of {self.n} values was given {self.seen}")
        if self.n == 0:
            return 0.0
        return float(_combine(self.sums, self.n, 0)[0])
