"""Which kernels run: compiled (numba, ``thetaplan[fast]``) or NumPy — one policy for the cost and the optimisers.

Every compiled function has a NumPy twin that gives the same numbers (the cost kernels to rounding, the
optimisers' element-wise updates bit for bit), so the choice changes speed, never results. ``aot`` is numba's cost
kernels compiled ahead of time (:mod:`thetaplan.kernels.aot`, ``thetaplan compile``): the same machine code's
results, bit for bit, without numba's start-up, the optimisers' compiled twins included.
"""

from __future__ import annotations

import functools
import logging
import os
import threading
import weakref
from types import ModuleType
from typing import Literal, cast

from thetaplan.errors import InputError
from thetaplan.interrupts import deferred
from thetaplan.kernels import aot

_log = logging.getLogger(__name__)
FIRST_COMPILE_S = 8  # numba's first compilation of a default plan's kernels, seconds (docs/performance.md, "Start-up")
KERNEL_ENV = "THETAPLAN_KERNEL"  # "numpy", "numba" or "aot" forces one; unset: numba if it imports, else numpy
THREADS_ENV = "THETAPLAN_THREADS"  # threads of one numba cost-kernel call; unset: numba's, at most the usable cores
# A thread's share of a swarm below which handing it over costs more than it saves: the bridge's swarm of 100 paths
# takes 69 µs on one thread, 38-40 µs on two (docs/performance.md, "Sixth pass")
PATHS_PER_THREAD = 32
Kernel = Literal["numpy", "numba", "aot"]
KERNELS: tuple[Kernel, ...] = ("numpy", "numba", "aot")
# A process that plans once and exits (``thetaplan plan``) pays numba's start-up, ~0.25 s to import it and load the
# cached kernels, for a run that numba makes ~1 estimated second shorter per estimated second (estimate.py's model,
# which assumes numba: the bridge's default plan, estimated 0.19 s, took 0.25-0.46 s with NumPy, 0.05-0.06 s with
# numba): below this estimate NumPy finishes first (docs/performance.md, "The whole command").
ONE_SHOT_NUMPY_BELOW_S = 0.3


@functools.cache
def numba_available() -> bool:
    """Whether numba imports (it refuses numpy versions newer than it supports)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_kernel(kernel: str | None = None) -> Kernel:
    """``kernel``, else ``$THETAPLAN_KERNEL``, else ``numba`` when it is installed, else ``numpy``.

    An unknown name, ``numba`` asked for without numba installed, or ``aot`` before ``thetaplan compile`` built it
    for this installation, raises :class:`InputError` naming ``kernel`` or the environment variable.
    """
    choice = kernel or os.environ.get(KERNEL_ENV) or ("numba" if numba_available() else "numpy")
    source = "kernel" if kernel else KERNEL_ENV
    if choice not in KERNELS:
        raise InputError(None, source, f"unknown kernel {choice!r} (expected one of {', '.join(KERNELS)})")
    if choice == "numba" and not numba_available():
        raise InputError(None, source, "the numba kernel needs numba: pip install 'thetaplan[fast]'")
    if choice == "aot" and aot.load() is None:
        raise InputError(None, source, "the aot kernel is not built for this installation: run thetaplan compile "
                                       "(with thetaplan[fast])")
    return cast(Kernel, choice)


def compiled_cost_kernels(kernel: Kernel) -> ModuleType:
    """The module whose ``path_terms``, ``band_sum``, ``prism_violation_sum`` and ``spso_terms`` are ``kernel``'s:
    :mod:`thetaplan.kernels.cost_numba` (``numba``) or the ahead-of-time build of it (``aot``)."""
    if kernel == "aot":
        return cast(ModuleType, aot.load())
    from thetaplan.kernels import cost_numba

    return cost_numba


_forked: list[bool] = []
if hasattr(os, "register_at_fork"):  # POSIX (where a process can fork)
    os.register_at_fork(after_in_child=lambda: _forked.append(True))


def cost_threads(paths: int) -> int:
    """How many threads one call of the numba cost kernel over ``paths`` paths runs on (1: the serial kernel):
    ``$THETAPLAN_THREADS``, else numba's thread count, at most the cores this process may use, and at most one per
    :data:`PATHS_PER_THREAD` paths. Always 1 off the main thread and in a forked child: numba's thread pool is
    not safe there under every threading layer (workqueue: one caller at a time; GNU OpenMP: not after a fork).
    The terms are the same bits on any number of threads."""
    if _forked or threading.current_thread() is not threading.main_thread() or paths < 2 * PATHS_PER_THREAD:
        return 1
    return max(1, min(_thread_setting(), paths // PATHS_PER_THREAD))


def call_kernel(kernel: Kernel, serial, threaded, *args):
    """A compiled cost kernel over the paths ``args[0]``: ``threaded(*args, threads)`` when ``kernel`` is numba and
    :func:`cost_threads` gives more than one thread, else ``serial(*args)``; with Ctrl-C held while it runs (a
    signal inside compiled code would crash the process: :mod:`thetaplan.interrupts`)."""
    threads = cost_threads(len(args[0])) if kernel == "numba" else 1
    with deferred():
        return serial(*args) if threads == 1 else threaded(*args, threads)


def _thread_setting() -> int:
    """``$THETAPLAN_THREADS`` (a positive integer, else :class:`InputError` naming it), else :func:`_numba_threads`."""
    value = os.environ.get(THREADS_ENV)
    if value is None:
        return _numba_threads()
    if not value.strip().isdigit() or int(value) < 1:
        raise InputError(None, THREADS_ENV, f"expected a positive whole number of threads, got {value!r}")
    return int(value)


@functools.cache
def _numba_threads() -> int:
    """numba's thread count (``NUMBA_NUM_THREADS``) bounded by the cores this process may use (its affinity); 1
    under numba's ``workqueue`` layer, its fallback without OpenMP or TBB, whose hand-over made the bridge's swarm
    four times slower (290 against 77 µs)."""
    import numba

    threads = numba.get_num_threads()  # starts the pool, so that the layer is known
    if numba.threading_layer() == "workqueue":
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity on this system
        cores = os.cpu_count() or 1
    return min(threads, cores)


def choose_for_one_run(estimated_s: float, heavy_graph_stage: bool = False, spso_cost: bool = False) -> None:
    """In a process that runs one plan estimated at ``estimated_s`` seconds (:mod:`thetaplan.estimate`, the
    optimiser's) and exits, unless ``$THETAPLAN_KERNEL`` already chooses: the ``aot`` kernels when they are built
    (no start-up to pay); else NumPy, without importing numba, when the plan is shorter than numba's start-up makes
    worth it (:data:`ONE_SHOT_NUMPY_BELOW_S`) and its graph stage is light (not ``heavy_graph_stage``:
    :func:`heavy_graph_stage`). With numba, the threaded kernel of the plan's cost (the SPSO benchmark's when
    ``spso_cost``) only if it is compiled already (numba takes ~2.6 s more to compile it, more than it saves on one
    plan); a bad ``$THETAPLAN_THREADS`` is an input error whichever kernel runs. The numbers do not change (the
    kernels are twins), only when the process ends."""
    if KERNEL_ENV not in os.environ:
        _choose_kernel_for_one_run(estimated_s, heavy_graph_stage)
    if THREADS_ENV in os.environ:
        _thread_setting()  # checked
    elif resolve_kernel() == "numba":
        from thetaplan.kernels import cost_numba

        if not _cached(cost_numba.spso_terms_threads if spso_cost else cost_numba.path_terms_threads):
            os.environ[THREADS_ENV] = "1"


def _choose_kernel_for_one_run(estimated_s: float, heavy_graph_stage: bool) -> None:
    if aot.load() is not None:
        os.environ[KERNEL_ENV] = "aot"
        return
    if aot.outdated():
        _log.warning("the kernels compiled ahead of time are for another version or machine: run thetaplan compile")
    if estimated_s < ONE_SHOT_NUMPY_BELOW_S and not heavy_graph_stage:
        os.environ[KERNEL_ENV] = "numpy"


def heavy_graph_stage(scenario) -> bool:
    """Whether the graph stage's cost evaluations (thousands of one-leg paths, :mod:`thetaplan.corridors`) may
    take seconds in NumPy on ``scenario``: over terrain or with prisms, whose cost is per polygon edge (a KML power
    line's curtain of 66 edges: 25.9 s of CPU in NumPy against 1.5 s with numba); cylinders alone, at most ~0.4 s
    (the bridge 0.07 s)."""
    return scenario.terrain is not None or bool(scenario.prism_polygons)


def twin(function):
    """``function``'s compiled twin, the function of the same name in :mod:`thetaplan.kernels.updates_numba`, when
    :func:`resolve_kernel` picks numba (or its ahead-of-time build, ``aot``, where it is built: not
    :data:`thetaplan.kernels.aot.NOT_AHEAD`); else ``function`` itself. All give the same numbers."""
    kernel = resolve_kernel()
    if kernel == "aot":
        return function if function.__name__ in aot.NOT_AHEAD else getattr(aot.load(), function.__name__)
    if kernel != "numba":
        return function
    from thetaplan.kernels import updates_numba

    compiled = getattr(updates_numba, function.__name__)
    note_compilation(compiled)
    return compiled


def _cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds machine code of ``dispatcher`` for its current source (numba's
    cache index; True when that cannot be read, so that nothing is said). A dispatcher found so stays so in this
    process and is not looked up again: reading the index from disk takes ~0.3 ms, and a twin that a run builds
    but never calls (the polish's unmirrored steps) had it read at every plan."""
    if dispatcher in _found_cached:
        return True
    try:
        found = bool(dispatcher.overloads) or bool(dispatcher._cache._cache_file._load_index())
    except (AttributeError, OSError, EOFError, ValueError):
        return True
    if found:
        _found_cached.add(dispatcher)
    return found


_found_cached: weakref.WeakSet = weakref.WeakSet()  # the dispatchers _cached found cached


_said: list[bool] = []


def note_compilation(*dispatchers) -> None:
    """Say once per process, on the ``thetaplan`` log (stderr), that numba is about to compile, when one of
    ``dispatchers`` has nothing cached: the first run after installing ``thetaplan[fast]`` or changing a kernel."""
    if not _said and not all(_cached(d) for d in dispatchers):
        _said.append(True)
        _log.warning("compiling the kernels, once: ~%d s", FIRST_COMPILE_S)
