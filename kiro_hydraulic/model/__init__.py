"""Pure models: arm rigid-body dynamics, hydraulic actuators, environment, plant. No rclpy.

The compiled kernels (numba, ``cache=True``) are cached on disk, but numba keys a cached kernel on
its own source file only: it does not notice when a function the kernel *calls* from another file
changes (the plant kernel inlines hydraulics, environment and rigid-body code; the inner control law
calls the hydraulics). So the cache lives in a directory named after a hash of every source of
``model/`` and ``control/`` (:func:`kernel_cache_dir`): after any change the kernels compile into a
fresh directory and a stale one is never loaded. Nothing is deleted at import (a process of the
previous sources may still be reading its directory); ``make venv`` removes the other directories.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_PACKAGES = (_HERE, _HERE.parent / "control")  # control/ compiles against model/ kernels


def kernel_cache_root() -> Path:
    """Where the per-source-hash directories go: ``$NUMBA_CACHE_DIR``, else the package's ``__pycache__/kernels``."""
    return Path(os.environ.get("NUMBA_CACHE_DIR") or _HERE.parent / "__pycache__" / "kernels")


def kernel_cache_dir() -> Path:
    """The numba cache directory of these sources: :func:`kernel_cache_root` / the first 16 hex of their SHA-256
    (the root itself when it already is that directory: a child process of one that set it)."""
    sources = sorted(p for d in _PACKAGES for p in d.glob("*.py"))
    digest = hashlib.sha256(b"".join(p.name.encode() + b"\0" + p.read_bytes() for p in sources)).hexdigest()[:16]
    root = kernel_cache_root()
    return root if root.name == digest else root / digest


def _use_kernel_cache_dir() -> None:
    # numba picks a kernel's cache locator when the kernel is decorated (at the import of its module, after
    # this one), from CACHE_DIR first when that is writable; an unwritable one (read-only install) makes it
    # fall back to its usual places, keyed per file as without this. Not importing numba here keeps
    # `import kiro_hydraulic.model.arm` (joint names, for the nodes and the bag readers) free of its ~1 s.
    path = str(kernel_cache_dir())
    if "numba" in sys.modules:
        from numba.core import config

        config.CACHE_DIR = path
    else:
        os.environ["NUMBA_CACHE_DIR"] = path  # read by numba at its import; inherited by child processes


_use_kernel_cache_dir()
