"""Ctrl-C and SIGTERM never strike inside compiled code: they are held while it runs and delivered right after.

A KeyboardInterrupt raised while a numba function runs (Python runs its signal handler when the function's result
is boxed) crashes the process (``Segmentation fault``, measured with numba 0.68 on a 1,000-waypoint plan) or comes out
as ``SystemError: CPUDispatcher(path_terms) returned a result with an exception set``. :func:`deferred` blocks the
signals in the main thread for the duration of a block (two ``pthread_sigmask`` calls, about a microsecond); the
kernel sees none, and Python handles them as soon as the block ends. See docs/errors.md, "Signals".
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

HELD = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
_depth = 0  # nesting of deferred() blocks in the main thread: only the outermost touches the mask


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP while the block runs (main thread, POSIX); they are delivered when it ends."""
    global _depth
    if _depth or not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, HELD)
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
