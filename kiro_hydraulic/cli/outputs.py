"""Output paths checked before any work starts, and written so that a failure leaves nothing that looks valid.

Every check raises :class:`~kiro_hydraulic.config.ConfigError` (one line, exit 2) naming the option.
"""

from __future__ import annotations

import os
from pathlib import Path

from kiro_hydraulic.config import ConfigError


def check_output_file(path: str | os.PathLike | None, option: str) -> None:
    """``path`` can be created or overwritten as a file (tried: a file created here is removed again)."""
    if not path:
        return
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option} {p}: is a directory, not a file")
    parent = p.parent
    if not parent.exists():
        raise ConfigError(f"{option} {p}: folder {parent} does not exist")
    if not parent.is_dir():
        raise ConfigError(f"{option} {p}: {parent} is not a folder")
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as err:
        raise ConfigError(f"{option} {p}: cannot be written ({err.strerror or err})") from None
    if not existed:
        p.unlink(missing_ok=True)


def check_output_dir(path: str | os.PathLike, option: str) -> None:
    """``path`` is a folder or can be created as one."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option} {p}: exists and is not a folder")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{option} {p}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {p}: {probe} is not writable")


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it over ``path``."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, p)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"cannot write {p}: {err.strerror or err}") from None
