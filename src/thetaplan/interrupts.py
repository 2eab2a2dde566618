"""Ctrl-C and SIGTERM never strike inside compiled code: they are held while it runs and raised right after.

A KeyboardInterrupt raised while a numba function runs (Python runs the signal handler while the function's result
is boxed) crashes the process (``Segmentation fault``, measured with numba 0.68 on a 1,000-waypoint plan) or comes out
as ``SystemError: CPUDispatcher(path_terms) returned a result with an exception set``. Within :func:`deferred` the
handler of SIGINT (and, once :func:`install` ran, SIGTERM and SIGHUP) only notes the signal; the KeyboardInterrupt is
raised when the outermost block ends. Two assignments per block, no system call. See docs/errors.md, "Signals".
"""

from __future__ import annotations

import signal
import threading

_depth = 0  # nesting of deferred() blocks
_pending: int | None = None  # a signal that arrived inside a block


def _hold_or_raise(signum: int, frame: object) -> None:
    """The handler: inside a :func:`deferred` block note the signal, outside raise KeyboardInterrupt at once."""
    global _pending
    if _depth:
        _pending = signum
        return
    raise KeyboardInterrupt


def install(names: tuple[str, ...] = ("SIGINT", "SIGTERM", "SIGHUP")) -> None:
    """Make these signals (where they exist) raise KeyboardInterrupt, held inside :func:`deferred` (main thread)."""
    for name in names:
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), _hold_or_raise)


class _Deferred:
    """The context manager of :func:`deferred` (a class: about ten times cheaper than a generator-based one)."""

    __slots__ = ()

    def __enter__(self) -> None:
        global _depth, _checked
        if not _checked and threading.current_thread() is threading.main_thread():
            _checked = True
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                signal.signal(signal.SIGINT, _hold_or_raise)  # Python's own would raise inside compiled code
        _depth += 1

    def __exit__(self, *exc: object) -> None:
        global _depth, _pending
        _depth -= 1
        if not _depth and _pending is not None:
            _pending = None
            raise KeyboardInterrupt


_DEFERRED = _Deferred()
_checked = False  # whether the first block in the main thread has looked at the SIGINT handler


def deferred() -> _Deferred:
    """Hold Ctrl-C (and what :func:`install` covers) while the block runs; raise it when the block ends."""
    return _DEFERRED
