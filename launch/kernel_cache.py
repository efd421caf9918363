"""The compiled kernels' on-disk cache (numba): in the user's cache directory, filled once.

Every ``swarm`` process points numba at ``$XDG_CACHE_HOME/swarm-explore/numba`` (unless
``NUMBA_CACHE_DIR`` is set), not at ``__pycache__`` beside the sources. ``swarm launch``
compiles the kernels there once, before it starts any process, when the sources, Python or
numba changed since the last time (a stamp file says so without importing numba); otherwise
each of the world and the agents would compile the same kernels at the same time on a cold
cache. A signature the warm-up did not foresee is still compiled (and cached) where it is
first called: a cost, never a different result.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import platform
import subprocess
import sys
from importlib import metadata, util
from pathlib import Path

CACHE_ENV = "NUMBA_CACHE_DIR"
KERNEL_MODULES = ("agent.kernels", "agent.field_kernels", "agent.graph_kernels",
                  "agent.medoid_kernels", "agent.view_kernels", "worldsim.coverage")
"""Modules with cached kernels; each has ``warm_kernels()`` compiling the signatures a run uses."""


def default_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "swarm-explore" / "numba"


def use_user_cache() -> None:
    """Point numba at the user's cache (before numba is imported: it reads this once)."""
    os.environ.setdefault(CACHE_ENV, str(default_dir()))


def _stamp() -> str:
    """What numba's cache depends on: the kernel sources (numba checks their mtime and size),
    Python, numba and the machine."""
    parts = [sys.version, platform.machine(), metadata.version("numba")]
    for name in KERNEL_MODULES:
        spec = util.find_spec(name)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        if origin is None:
            parts.append(f"{name}: missing")
            continue
        st = origin.stat()
        parts.append(f"{origin}:{st.st_mtime_ns}:{st.st_size}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def warm() -> bool:
    """Compile the kernels into the cache unless the stamp says it holds them; True if it had
    to (the cache was cold). The compiling runs in a child process: this one may have imported
    numba, or a kernel module, before its cache directory was set."""
    use_user_cache()
    root = Path(os.environ[CACHE_ENV])
    stamp = root / f"warm-{_stamp()}"
    if stamp.exists():
        return False
    done = subprocess.run([sys.executable, "-c", _COMPILE], check=False,
                          stdin=subprocess.DEVNULL)
    if done.returncode == 0:
        try:
            stamp.touch()
        except OSError:  # a read-only cache: every run compiles, as without the warm-up
            pass
    return True


_COMPILE = "from launch.kernel_cache import _compile_all; _compile_all()"


def _compile_all() -> None:
    try:
        Path(os.environ[CACHE_ENV]).mkdir(parents=True, exist_ok=True)
    except OSError:  # numba falls back to a cache beside the sources, or to none
        pass
    for name in KERNEL_MODULES:
        importlib.import_module(name).warm_kernels()
