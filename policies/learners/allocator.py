"""Training keeps the memory it frees for its next tensors.

glibc's malloc serves every block above its mmap threshold (at most 32 MB on 64-bit) with a
fresh mapping and unmaps it when freed, so the kernel faults in and zeroes each page again
the next time. MF-HPPO's per-sensor actor on the paper scenario makes temporaries of 41 MB
(20 UAVs x 80 frames x 100 sensors x 64 units, float32) several times per gradient step:
2.4 million page faults and 5 s of kernel time per round of 8 episodes. With mmap off and
no trimming, freed blocks stay in the heap and are reused. The numbers computed do not
change; only where the memory comes from does.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
"""mallopt's parameter numbers (glibc's malloc.h)."""
NEVER_TRIM_BYTES = 2**31 - 1
"""The largest trim threshold mallopt takes (an int): a heap never shrinks by that much."""


def keep_freed_memory() -> bool:
    """Turn off glibc malloc's mmap for large blocks and its trimming of the heap, for the
    rest of this process; False (and nothing changed) where the C library is not glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
        gnu_get_libc_version = libc.gnu_get_libc_version  # glibc only
    except (OSError, AttributeError):
        return False
    del gnu_get_libc_version
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, NEVER_TRIM_BYTES))
