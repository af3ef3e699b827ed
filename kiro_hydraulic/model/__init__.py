"""Pure models: arm rigid-body dynamics, hydraulic actuators, environment, plant. No rclpy.

The compiled kernels (numba, ``cache=True``) are cached per source file, but numba does not notice
when a function *called* by a cached kernel changes in another file (the plant kernel inlines
hydraulics, environment and rigid-body code; the inner control law calls the hydraulics).
:func:`_drop_stale_kernel_cache` therefore keys the kernel caches of ``model/`` and ``control/`` on a
hash of all their sources and empties them when any of them changed.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def _drop_stale_kernel_cache() -> None:
    here = Path(__file__).resolve().parent
    packages = (here, here.parent / "control")  # control/backstepping.py compiles against model/ kernels
    sources = sorted(p for d in packages for p in d.glob("*.py"))
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
    stamp = here / "__pycache__" / "kiro_kernels.sha256"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for d in packages:
            cache = d / "__pycache__"
            cache.mkdir(exist_ok=True)
            for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                f.unlink()
        stamp.write_text(digest)
    except OSError:  # read-only install: numba falls back to compiling in memory
        pass


_drop_stale_kernel_cache()
