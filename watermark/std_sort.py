"""libstdc++'s ``std::sort`` (GCC) of an index array, compiled: the order libigl's ``sort`` leaves
equal keys in (numba; ``watermark.aabb`` ranks the faces' barycentres by it).

``std_sort_order(x)`` is the permutation ``std::sort`` leaves in the indices 0..n-1 compared by
``x[a] < x[b]`` (libigl's ``IndexLessThan``): ``std::__introsort_loop`` (median of three moved to
the first position, unguarded partition, the right part sorted before the left one continues,
heap sort past 2 log2 n levels: ``__partial_sort``) down to runs of 16, then
``__final_insertion_sort``, each step as ``bits/stl_algo.h`` and ``bits/stl_heap.h`` take it.
Distinct keys have one sorted order; equal ones end up where this algorithm puts them.
``tests/test_aabb.py`` compares it with g++'s ``std::sort`` and ``std::partial_sort``.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")

_THRESHOLD = 16  # libstdc++'s _S_threshold


@njit(inline="always", **_JIT)
def _less(x, idx, i, j):
    return x[idx[i]] < x[idx[j]]


@njit(**_JIT)
def _adjust_heap(x, idx, first, hole, length, value):
    top = hole
    child = hole
    while child < (length - 1) // 2:
        child = 2 * (child + 1)
        if x[idx[first + child]] < x[idx[first + child - 1]]:
            child -= 1
        idx[first + hole] = idx[first + child]
        hole = child
    if (length & 1) == 0 and child == (length - 2) // 2:
        child = 2 * (child + 1)
        idx[first + hole] = idx[first + child - 1]
        hole = child - 1
    parent = (hole - 1) // 2
    while hole > top and x[idx[first + parent]] < x[value]:
        idx[first + hole] = idx[first + parent]
        hole = parent
        parent = (hole - 1) // 2
    idx[first + hole] = value


@njit(**_JIT)
def _heap_sort(x, idx, first, last):
    """libstdc++'s ``__partial_sort(first, last, last)``: ``__make_heap``, then ``__sort_heap``."""
    length = last - first
    if length >= 2:
        parent = (length - 2) // 2
        while True:
            _adjust_heap(x, idx, first, parent, length, idx[first + parent])
            if parent == 0:
                break
            parent -= 1
    while last - first > 1:
        last -= 1
        value = idx[last]
        idx[last] = idx[first]
        _adjust_heap(x, idx, first, 0, last - first, value)


@njit(**_JIT)
def _median_to_first(x, idx, result, a, b, c):
    """libstdc++'s ``__move_median_to_first``: the median of a, b, c swapped into ``result``
    (the comparisons are pure, so evaluating all three picks the same one)."""
    ab, bc, ac = _less(x, idx, a, b), _less(x, idx, b, c), _less(x, idx, a, c)
    if ab:
        pick = b if bc else (c if ac else a)
    else:
        pick = a if ac else (c if bc else b)
    idx[result], idx[pick] = idx[pick], idx[result]


@njit(**_JIT)
def _unguarded_insert(x, idx, last):
    value = idx[last]
    nxt = last - 1
    while x[value] < x[idx[nxt]]:
        idx[last] = idx[nxt]
        last = nxt
        nxt -= 1
    idx[last] = value


@njit(inline="always", **_JIT)
def _lg(n):
    """floor(log2(n)) of n > 0: libstdc++'s ``std::__lg``."""
    k = 0
    while n > 1:
        n >>= 1
        k += 1
    return k


@njit(**_JIT)
def std_sort_order(x):
    """The permutation ``std::sort`` (libstdc++, GCC) leaves in an index array 0..n-1 sorted by
    ``x[a] < x[b]``: libigl's ``sort`` with ``IndexLessThan``. Equal keys end up in the order this
    particular algorithm leaves them (introsort: median-of-three quicksort down to runs of 16,
    heap sort past 2 log2 n levels, then insertion sort), which is what libigl's tree depends on."""
    n = x.shape[0]
    idx = np.arange(n)
    if n < 2:
        return idx
    stack = np.empty((2 * 64 + 2, 3), np.int64)  # first, last, depth left (the loop's recursion)
    depth = 2 * _lg(n)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, n, depth
    sp = 1
    while sp > 0:
        sp -= 1
        first, last, depth = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        while last - first > _THRESHOLD:
            if depth == 0:
                _heap_sort(x, idx, first, last)
                break
            depth -= 1
            mid = first + (last - first) // 2
            _median_to_first(x, idx, first, first + 1, mid, last - 1)
            lo, hi = first + 1, last  # __unguarded_partition(first + 1, last, pivot = first)
            while True:
                while _less(x, idx, lo, first):
                    lo += 1
                hi -= 1
                while _less(x, idx, first, hi):
                    hi -= 1
                if not lo < hi:
                    break
                idx[lo], idx[hi] = idx[hi], idx[lo]
                lo += 1
            # __introsort_loop(cut, last) first, then this loop on [first, cut): the right part is
            # sorted completely before the left one continues (the order matters only for the heap
            # sort's depth, which each part carries)
            stack[sp, 0], stack[sp, 1], stack[sp, 2] = first, lo, depth
            sp += 1
            first = lo
        # (a run of at most 16, or heap-sorted: left for the final insertion sort)
    # __final_insertion_sort
    end = min(n, _THRESHOLD)
    for i in range(1, end):  # __insertion_sort(first, first + 16)
        if _less(x, idx, i, 0):
            value = idx[i]
            for k in range(i, 0, -1):
                idx[k] = idx[k - 1]
            idx[0] = value
        else:
            _unguarded_insert(x, idx, i)
    for i in range(end, n):  # __unguarded_insertion_sort(first + 16, last)
        _unguarded_insert(x, idx, i)
    return idx
