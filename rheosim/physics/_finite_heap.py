"""Allocator tuning for the finite-strain law's NumPy temporaries (see docs/finite_strain.md)."""

from __future__ import annotations

import ctypes

_HEAP_KEPT = False


def _keep_freed_heap() -> None:
    """Stop glibc from returning freed heap to the OS after every NumPy temporary (once per
    process; a no-op elsewhere).

    glibc trims the heap top whenever more than M_TRIM_THRESHOLD (128 kB, or twice the largest
    freed mmap chunk) is free there, and maps arrays above M_MMAP_THRESHOLD afresh: a
    3200-point update holds a few MB of (nb, n) temporaries and its outputs are 0.6–4 MB, so
    without this every call page-faults its working set back in. Measured on the 2-core
    development machine, n = 3200: respond 11–16 ms → 6–7 ms, with sensitivities ~29 → ~14 ms.
    The cost is that up to 256 MB of freed memory stays with the process.
    """
    global _HEAP_KEPT
    _HEAP_KEPT = True
    try:
        mallopt = ctypes.CDLL(None).mallopt     # the process's C library (no ldconfig lookup)
    except (OSError, AttributeError, TypeError):
        return                                  # not glibc/musl: nothing to tune
    mallopt(-1, 256 << 20)      # M_TRIM_THRESHOLD
    mallopt(-3, 32 << 20)       # M_MMAP_THRESHOLD (32 MB is glibc's own dynamic maximum)


def prepare() -> None:
    """Once per process: :func:`_keep_freed_heap`."""
    if not _HEAP_KEPT:
        _keep_freed_heap()
