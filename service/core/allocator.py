"""Freed heap memory kept for reuse (glibc), so the layout engine's arrays are not faulted in anew.

The secondary ray marcher allocates and frees arrays of 0.1–2 MB thousands of times a layout.
glibc serves a request above its mmap threshold with fresh pages of its own mapping and returns
free memory at the top of the heap to the system above its trim threshold; both thresholds start
at 128 KiB and glibc raises them only after it frees such a mapping, so what a process allocated
before decides whether the next array of the same size is faulted in again, page by page (the
kernel zeroes every 4 KiB page). On an AVX2 AMD EPYC, most fresh processes making layouts of
256×512 maps took 2,240–2,390 minor page faults a layout (one took 25), about 11,000 with the
thresholds held at 128 KiB and 0–21 with them fixed, and with them fixed the secondary rays took
26–29 % less time (``bench/bench_layout.py``; ``docs/measured-facts.md``).

``retain_freed_memory()`` fixes both thresholds once for the process: requests under
``MMAP_THRESHOLD_BYTES`` come from the heap, and up to ``TRIM_THRESHOLD_BYTES`` of free heap is
kept. The price is at most that much resident memory the process no longer uses. Off glibc
(macOS, musl) it does nothing. ``LayoutPredictor`` and ``density_to_layout`` call it.
"""

from __future__ import annotations

import ctypes
import platform
from functools import lru_cache

MMAP_THRESHOLD_BYTES = 4 * 2**20
"""Requests below this are served from the heap (the engine's largest arrays are about 2 MB)."""

TRIM_THRESHOLD_BYTES = 32 * 2**20
"""Free memory at the top of the heap up to this is kept for the next requests."""

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
"""``mallopt`` parameter numbers (glibc's ``malloc.h``)."""


@lru_cache(maxsize=1)
def retain_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds for the whole process, once.

    Returns:
        Whether both were set: False where the C library is not glibc or refused a value.
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    mmap_set = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    trim_set = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
    return mmap_set and trim_set
