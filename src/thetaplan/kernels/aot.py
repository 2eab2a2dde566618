"""numba's cost kernels compiled ahead of time (``thetaplan compile``, with ``thetaplan[fast]``): a process that
plans once starts them in ~1 ms instead of numba's ~0.7 s (its import, then loading the cached machine code).

:func:`build` compiles the functions of :mod:`thetaplan.kernels.cost_numba` named in :data:`EXPORTS`, and the
optimisers' compiled twins of :mod:`thetaplan.kernels.updates_numba` named in :data:`UPDATE_EXPORTS`, with numba's
ahead-of-time compiler (``numba.pycc``, for this machine's CPU) into one extension module, which needs neither numba
nor a compiler to run; :func:`load` imports it without importing numba. The module is filed under a key of
everything that fixes its machine code: the kernel sources, numba's and numpy's versions, Python's, the CPU's name
and features; any change and :func:`load` finds nothing, so stale code never runs. The functions are numba's own,
so their results are the JIT kernels' bit for bit (tests/test_kernels_aot.py).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import shutil
import sys
import sysconfig
import tempfile
import warnings
from pathlib import Path
from types import ModuleType

from thetaplan.folders import user_cache

AOT_DIR_ENV = "THETAPLAN_AOT_DIR"  # where the built module is kept (default: :func:`folder`)
MODULE = "thetaplan_kernels_aot"
_ANY2, _ANY1 = "f8[:, :]", "f8[:]"
# Each exported kernel and its one signature: the dtypes and layouts PathCost and SpsoCost pass (C-contiguous paths
# and tables, float64 elsewhere in any layout).
EXPORTS = {
    "path_terms": "Tuple((f8[::1], f8[::1], f8[::1]))(f8[:, :, ::1], i8, f8[:, :, ::1], b1[::1], f8[::1], f8[::1], "
                  "f8, f8, f8, f8)",
    "weighted_terms": f"UniTuple(f8[::1], 2)({_ANY1}, {_ANY1}, {_ANY1}, i8, f8, f8, f8)",
    "band_sum": f"f8[::1](f8[:, :, ::1], i8, f8[:, ::1], b1, f8, f8, b1, f8, b1, b1, {_ANY2}, {_ANY2}, {_ANY1})",
    "prism_violation_sum": f"f8[::1](f8[:, :, ::1], i8, {_ANY2}, {_ANY2}, i8[:], b1, f8, f8)",
    "spso_terms": f"UniTuple(f8[::1], 4)(f8[:, :, ::1], {_ANY2}, f8, f8, f8, b1, f8, f8, b1, b1, {_ANY2}, {_ANY2}, "
                  f"{_ANY1})",
}
# The optimisers' twins (thetaplan.kernels.policy.twin), with the layouts the optimisers pass them (any); not the
# polish's standard_normals, which takes a numpy Generator (numba.pycc has no type for it): NumPy draws there.
NOT_AHEAD = frozenset({"standard_normals"})
UPDATE_EXPORTS = {
    "swarm_step": f"UniTuple(f8[:, ::1], 2)({', '.join([_ANY2] * 6)}, f8, f8, f8, {_ANY1}, {_ANY1}, {_ANY1})",
    "polish_batch": f"f8[:, ::1]({_ANY2}, {_ANY1}, {_ANY1}, {_ANY1}, {_ANY2})",
    "polish_steps": f"Tuple((f8[:, ::1], f8[:, ::1], b1))({_ANY2}, i8[:], {_ANY1}, f8, {_ANY2})",
    "move_mean": f"void({_ANY1}, f8, {_ANY1}, {_ANY1}, f8, f8, {_ANY1})",
    "pair_ranks": f"i8[::1]({_ANY1}, i8)",
    "covariance_rows": f"void({_ANY2}, {_ANY1}, f8, f8, {_ANY1}, {_ANY1}, {_ANY1}, i8, {_ANY2}, {_ANY2}, {_ANY2}, f8)",
    "decode_sine": f"f8[:, ::1]({_ANY2}, {_ANY1}, {_ANY1})",
    "particles_to_nodes": f"f8[:, :, ::1]({_ANY2}, {_ANY1}, {_ANY1})",
}
BUILD_S = 15  # the build's time on a 2-core machine, seconds (11-12 s measured: docs/performance.md, "Fifth pass")
# what the module's machine code and contents come from: the kernels, the files whose constants they bake in, and
# this one (its exports and signatures)
_SOURCES = ("kernels/cost_numba.py", "kernels/updates_numba.py", "kernels/table.py", "site/geometry.py",
            "site/polygons.py", "kernels/aot.py")


def _cpu() -> bytes:
    """The CPU's model and features (Linux: /proc/cpuinfo), else the machine's name: the module is built for it."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.machine().encode()
    wanted = ("model name", "flags")
    return "\n".join(dict.fromkeys(line for line in lines if line.split(":")[0].strip() in wanted)).encode()


@functools.cache
def key() -> str | None:
    """The module's key for this installation and machine; None without numba (nothing can be built)."""
    spec = importlib.util.find_spec("numba")
    if spec is None or spec.origin is None:
        return None
    import numpy

    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for part in (*(package / s for s in _SOURCES), Path(spec.origin).parent / "_version.py"):
        digest.update(part.read_bytes() if part.exists() else b"?")
    digest.update(f"{numpy.__version__}|{sys.version}".encode())  # (the module's file name carries the ABI)
    digest.update(_cpu())
    return digest.hexdigest()[:20]


def folder() -> Path:
    """Where the modules are kept: ``$THETAPLAN_AOT_DIR``, else ``kernels/__pycache__`` in the package (as numba's
    cache), else, when the package's folder is read-only, ``kernels/`` in the user's cache folder."""
    if os.environ.get(AOT_DIR_ENV):
        return Path(os.environ[AOT_DIR_ENV])
    own = Path(__file__).parent / "__pycache__"
    if os.access(own if own.exists() else own.parent, os.W_OK):
        return own
    return user_cache() / "kernels"


def module_path() -> Path | None:
    """The built module's file for :func:`key` (which may not exist yet); None without numba."""
    k = key()
    return None if k is None else folder() / f"aot-{k}" / f"{MODULE}{sysconfig.get_config_var('EXT_SUFFIX')}"


def load() -> ModuleType | None:
    """The built module for this installation and machine, imported (numba is not); None if it is not built."""
    path = module_path()
    return _import(path) if path is not None and path.exists() else None


@functools.cache
def _import(path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    loader.exec_module(module)
    return module


def outdated() -> bool:
    """Whether the folder holds a module built for another key only: a kernel source, a version or the CPU changed
    since ``thetaplan compile`` ran."""
    path = module_path()
    if path is None or path.exists():
        return False
    try:
        return any(other.is_dir() and other != path.parent for other in folder().glob("aot-*"))
    except OSError:
        return False


def build() -> Path:
    """Compile :data:`EXPORTS` and :data:`UPDATE_EXPORTS` into the module for :func:`key` (in a temporary folder of :func:`folder`, which must
    exist, then one rename: a half-built module is never found) and return its path. Needs numba and a C compiler;
    ~:data:`BUILD_S` s."""
    path = module_path()
    if path is None:
        raise RuntimeError("the ahead-of-time kernels need numba: pip install 'thetaplan[fast]'")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation: the module it builds does not change
        from numba.pycc import CC

        from thetaplan.kernels import cost_numba, updates_numba

        with tempfile.TemporaryDirectory(dir=path.parent.parent, prefix="building-") as tmp:
            cc = CC(MODULE)
            cc.output_dir, cc.target_cpu, cc.verbose = tmp, "host", False
            for module, exports in ((cost_numba, EXPORTS), (updates_numba, UPDATE_EXPORTS)):
                for name, signature in exports.items():
                    cc.export(name, signature)(getattr(module, name).py_func)
            cc.compile()
            path.parent.mkdir(exist_ok=True)
            os.replace(Path(tmp) / path.name, path)
    remove_other_builds(path)
    return path


def remove_other_builds(path: Path) -> None:
    """Delete the builds beside ``path``'s for other keys: they are never loaded again."""
    for other in path.parent.parent.glob("aot-*"):
        if other != path.parent:
            shutil.rmtree(other, ignore_errors=True)
