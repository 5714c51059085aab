"""Large buffers reused from the heap instead of fresh pages (glibc only).

glibc's malloc serves every block above its mmap threshold (128 kB to start
with) by a fresh ``mmap`` and returns it to the system when freed, so each of
the planner's dense-grid evaluations (the inverse's samples and their
coefficient columns: 0.5-2 MB per call, hundreds of calls per plan) has the
kernel map and zero-fill new pages, and the page faults of two worker
processes slow each other down. Raising the mmap threshold to
:data:`MMAP_THRESHOLD` and the trim threshold to :data:`TRIM_THRESHOLD` keeps
such blocks in the heap, where the next call reuses them (the paper's plan:
62-87 -> 50-52 ms, ``FLEXSPACE_MALLOC=default python3 benches/planner_bench.py
--linear`` against the same without it, 2026-12-23; the process keeps up to
:data:`TRIM_THRESHOLD` of freed memory instead of returning it at once).

Set at import, as the first thing the package does after its Ctrl-C guard,
for the whole process; left alone when the user has set glibc's own
``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_``, or
``FLEXSPACE_MALLOC=default``, and on any other C library.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys

#: Blocks up to this size [bytes] come from the heap (glibc's M_MMAP_THRESHOLD).
MMAP_THRESHOLD = 64 << 20
#: Freed heap memory above this [bytes] is returned to the system (M_TRIM_THRESHOLD).
TRIM_THRESHOLD = 256 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h


def keep_large_buffers() -> bool:
    """Set the thresholds (see the module doc); True when they were set."""
    if os.environ.get("FLEXSPACE_MALLOC") == "default":
        return False
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return False
    if not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
