"""numba for the compiled kernels (quadlink.sitl.kernel and .truth, quadlink.controller.kernel),
with a cache that follows every source it compiles.

numba's own cache (cache=True) checks only the compiled function's file, not the files of the
functions it calls and inlines (numba's "Notes on Caching", its limitations: "changes in
symbols defined in a different file" are not recognised): with it alone, an edit of Eq. 1 in
sitl/dynamics.py would leave sitl/kernel.py's cached RK4 flying the old Eq. 1 while the
pure-Python path flew the new one. So each compile here is cached under a directory named by
a hash of every module of quadlink.common, quadlink.sitl and quadlink.controller: an edit of
any of them compiles afresh once (a few seconds), and the cache can never hold code the
sources no longer say. The base directory is numba's own NUMBA_CACHE_DIR where one is set (the
Docker image sets it), else ~/.cache/quadlink/numba.

Without numba, or with numba's NUMBA_DISABLE_JIT=1 (the benchmarks' baseline), JIT is False
and the kernels are None: the pure-Python code runs alone.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Callable
from pathlib import Path

try:
    import numba
    from numba.extending import register_jitable
except ImportError:  # the pure-Python paths serve
    numba = None
    register_jitable = None

JIT = numba is not None and not numba.config.DISABLE_JIT
VERSION = "absent" if numba is None else numba.__version__

_PACKAGES = ("common", "sitl", "controller")


def sources_hash() -> str:
    """A hash of every module the kernels may be compiled from (module docstring)."""
    h = hashlib.sha256(VERSION.encode())
    for pkg in _PACKAGES:  # found, not imported: this runs while they import
        spec = importlib.util.find_spec(f"quadlink.{pkg}")
        for folder in spec.submodule_search_locations:  # type: ignore[union-attr]
            for path in sorted(Path(folder).glob("*.py")):
                h.update(f"{pkg}/{path.name}".encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where this tree's compiled kernels are cached."""
    base = numba.config.CACHE_DIR if numba is not None and numba.config.CACHE_DIR else None
    root = Path(base) if base else Path.home() / ".cache" / "quadlink" / "numba"
    return root / sources_hash()


def njit(fn: Callable, *callees: Callable, parallel: bool = False) -> Callable | None:
    """fn compiled in nopython mode and cached under cache_dir(), or None without JIT. Each of
    callees, a plain Python function fn calls, is made callable from compiled code (and stays
    the same Python function elsewhere). parallel: numba's, for fn's prange loops."""
    if not JIT:
        return None
    for callee in callees:
        register_jitable(callee)
    was = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir())  # read once, as the dispatcher finds its cache
    try:
        return numba.njit(cache=True, parallel=parallel)(fn)
    finally:
        numba.config.CACHE_DIR = was


def describe(kernel: Callable | None) -> str:
    """Which code runs: compiled (and by which numba) or Python, and why."""
    if kernel is not None:
        return f"compiled by numba {VERSION}"
    return "Python (numba " + ("absent)" if numba is None else "off: NUMBA_DISABLE_JIT)")
