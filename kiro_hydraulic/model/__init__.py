"""Pure models: arm rigid-body dynamics, hydraulic actuators, environment, plant. No rclpy.

The compiled kernels (numba, ``cache=True``) are cached per source file, but numba does not notice
when a function *called* by a cached kernel changes in another file (the plant kernel inlines
hydraulics, environment and rigid-body code). :func:`_drop_stale_kernel_cache` therefore keys the
whole cache of this package on a hash of all its sources and empties it when any of them changed.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def _drop_stale_kernel_cache() -> None:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "kiro_kernels.sha256"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink()
        stamp.write_text(digest)
    except OSError:  # read-only install: numba falls back to compiling in memory
        pass


_drop_stale_kernel_cache()
