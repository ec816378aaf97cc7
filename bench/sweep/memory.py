"""Give the memory a finished cell freed back to the system.

glibc's allocator keeps freed blocks below its mmap threshold (which grows to 32 MB as large
blocks are freed) in its heap for reuse, so a process that has just freed the arrays of a
subdivided million-vertex copy can stay a gigabyte larger than what it holds, and the next
cell's peak comes on top of that. ``malloc_trim(0)`` hands the free pages back (milliseconds).
Elsewhere than on glibc this does nothing.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):  # not glibc
        return None


def return_free_memory() -> None:
    """``malloc_trim(0)`` where the C library has it (glibc), else nothing."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)
