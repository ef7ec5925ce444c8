"""Keep freed memory for reuse instead of handing it back to the OS (glibc only).

Each Newton iteration allocates and frees the same large temporaries (element matrices,
4th-order tangents: tens of MB). By default glibc serves blocks that large with mmap and
unmaps them on free, so every iteration pays page faults to zero-fill fresh pages: a tangent
assembly at 40.5k DOFs takes 0.158 s that way and 0.094 s with freed memory kept
(`benchmarks/solver_work.py`).
``keep_freed_memory`` raises glibc's mmap and trim thresholds (``mallopt``) so that the
process reuses its heap; its peak memory is unchanged, it only keeps that peak until exit.
Set ``FRDE_KEEP_FREED_MEMORY=0`` to leave the allocator alone. A no-op off glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_THRESHOLD_BYTES = 1 << 30
_done: bool | None = None


def _libc() -> ctypes.CDLL:
    """The C library: glibc by its soname, else what ``find_library`` finds (on Linux that
    runs ``ldconfig -p`` in a subprocess, 3-5 ms at every solve's start here)."""
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")


def keep_freed_memory() -> bool:
    """Set the thresholds once per process; True when they are in force."""
    global _done
    if _done is None:
        _done = False
        if os.environ.get("FRDE_KEEP_FREED_MEMORY", "1") != "0":
            try:
                libc = _libc()
                mallopt = libc.mallopt
            except (OSError, AttributeError):  # not glibc
                return False
            _done = bool(
                mallopt(_M_MMAP_THRESHOLD, _THRESHOLD_BYTES)
                and mallopt(_M_TRIM_THRESHOLD, _THRESHOLD_BYTES)
            )
    return _done
