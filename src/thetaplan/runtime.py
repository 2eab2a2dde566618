"""How a ``thetaplan`` command sets up its own process, before the libraries load (docs/performance.md).

A command is a short-lived process that builds many objects once and then runs the same numpy arithmetic on arrays of
the same few sizes hundreds of times. CPython's and glibc's defaults are tuned for the opposite, and cost it time:

- the cyclic collector walks the ~85,000 objects the imports leave, again and again: 130 collections, ~0.03 s of the
  bridge's ``thetaplan plan``; young collections 300× rarer (mypy does the same) still catch the cycles of a long
  command;
- glibc's malloc gives a freed block of more than 128 KB back to the kernel (``munmap``, or trimming the heap's
  top), so the next array of that size is new memory again, zeroed page by page: 35,000 page faults and ~0.06 s of
  kernel time in the bridge's NumPy run (300 evaluations with temporaries of 90–210 KB). Thresholds of 64 MB keep
  such blocks for reuse; a command's memory then stays at its peak until it exits;
- pydantic looks for plugins in every installed distribution's entry points when it builds the site schema's first
  validator (~7 ms): a command validates its own files and loads none (``PYDANTIC_DISABLE_PLUGINS``, unless set);
- numpy's BLAS starts a thread per core, which on a command's small matrices (the polish's 30 × 30) only adds
  hand-over latency (20× on a 30 × 30 eigendecomposition here): one thread (``OPENBLAS_NUM_THREADS`` and
  ``MKL_NUM_THREADS``, unless set) from the start, so that an optimiser's run need not limit it with threadpoolctl
  (~5 ms to load it and look the libraries up, :func:`blas_pinned`);
- the interpreter's exit runs full collections over those objects (~40 ms each on this machine, 0.09 s of the
  bridge's ``thetaplan plan`` after its work was done) and then frees every module's objects one by one:
  :func:`exit_command` ends the process as the exit would (its threads joined, ``atexit``'s handlers run, the
  standard streams flushed) without that teardown, memory the operating system takes back whole. Objects a command
  leaves are not finalised: it closes its files and connections itself (context managers, :mod:`thetaplan.atomic`).
"""

from __future__ import annotations

import atexit
import gc
import os
import sys
from typing import NoReturn

GC_THRESHOLDS = (200_000, 10, 10)  # CPython's default: (700, 10, 10)
MALLOC_KEEP_BYTES = 64 << 20  # glibc M_TRIM_THRESHOLD and M_MMAP_THRESHOLD (default 128 KB, adjusted upwards)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
BLAS_THREADS_ENV = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")  # read when numpy loads its BLAS
_blas_pinned = False


def blas_pinned() -> bool:
    """Whether this process's BLAS runs on one thread from the start: :func:`tune_process` set it before numpy
    loaded (and nobody asked for more)."""
    return _blas_pinned


def tune_process() -> None:
    """Set the collector's thresholds, pydantic's plugins off, BLAS to one thread and, on Linux with glibc, malloc's
    thresholds: once, at the start of a command."""
    global _blas_pinned
    gc.set_threshold(*GC_THRESHOLDS)
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")
    for name in BLAS_THREADS_ENV:
        os.environ.setdefault(name, "1")
    _blas_pinned = "numpy" not in sys.modules and all(os.environ[name] == "1" for name in BLAS_THREADS_ENV)
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt  # absent from musl and other C libraries: nothing to tune there
    except (OSError, AttributeError):
        return
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mallopt(_M_TRIM_THRESHOLD, MALLOC_KEEP_BYTES)
    mallopt(_M_MMAP_THRESHOLD, MALLOC_KEEP_BYTES)


def exit_command(code: int) -> NoReturn:
    """End a command with exit status ``code`` as the interpreter's exit would, without its teardown (its
    collections and the freeing of every module's objects: ~12 ms of a plan): the exit's own first steps —
    threading's exit hooks and the joining of non-daemon threads, then ``atexit``'s handlers (CPython's calls: it has
    no public ones) — then the standard streams flushed (a failed flush exits 120, as Python does) and
    ``os._exit``."""
    threading = sys.modules.get("threading")  # not loaded: no thread was started
    if threading is not None:
        threading._shutdown()
    gc.freeze()  # a handler's allocations start no collection over the command's objects
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream
            code = code or 120
    os._exit(code)
