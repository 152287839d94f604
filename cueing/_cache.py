"""The user's cache folder for compiled code (the NOC's derivative libraries), made safe
to load from.

A shared library found in a cache is code that runs in this process when it is loaded, so
it is loaded only if this user owns it and nobody else can write it (nor its folder):
:func:`trusted_file`. The folder is ``$CUEING_CACHE_DIR`` or
``${XDG_CACHE_HOME:-~/.cache}/cueing/<kind>``; if it cannot be created or written (a
read-only home, as on some compute nodes and CI runners), or is not this user's alone,
:func:`cache_dir` falls back to ``<tmp>/cueing-<uid>/<kind>`` (created private, 0700), and
to a fresh private temporary folder if even that is not safe. On systems without POSIX
owners (Windows) the ownership checks are skipped.
"""

from __future__ import annotations

import os
import stat
import tempfile
import warnings
from pathlib import Path

__all__ = ["cache_dir", "trusted_file"]

#: Environment variable naming the cache folder (overrides the default).
CACHE_ENV = "CUEING_CACHE_DIR"
_FALLBACKS: dict[str, Path] = {}


def _uid() -> int | None:
    return os.geteuid() if hasattr(os, "geteuid") else None


def _private(st: os.stat_result) -> bool:
    """Owned by this user and not writable by the group or others."""
    uid = _uid()
    if uid is None:
        return True
    return st.st_uid == uid and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def trusted_file(path: Path) -> bool:
    """``path`` is a regular file (not a link) this user owns that nobody else can write,
    in a folder of the same kind: safe to load as code."""
    try:
        st = os.lstat(path)
        folder = os.stat(path.parent)
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and _private(st) and _private(folder)


def _usable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = os.stat(folder)
    except OSError:
        return False
    if not (stat.S_ISDIR(st.st_mode) and _private(st) and os.access(folder, os.W_OK | os.X_OK)):
        return False
    try:  # writable in fact (a read-only mount passes os.access for root)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def cache_dir(kind: str) -> Path:
    """The folder to cache ``kind`` files in (module docstring); exists, private."""
    env = os.environ.get(CACHE_ENV)
    if env:
        preferred = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        preferred = Path(base) / "cueing" / kind
    if _usable(preferred):
        return preferred
    if kind in _FALLBACKS and _usable(_FALLBACKS[kind]):
        return _FALLBACKS[kind]
    shared = Path(tempfile.gettempdir()) / f"cueing-{_uid() if _uid() is not None else 'user'}"
    fallback = shared / kind
    if not (_usable(shared) and _usable(fallback)):
        fallback = Path(tempfile.mkdtemp(prefix=f"cueing-{kind}-"))
    warnings.warn(
        f"cache folder {preferred} is not writable or not private to this user; "
        f"caching {kind} files in {fallback} (set ${CACHE_ENV} to choose)",
        RuntimeWarning,
        stacklevel=3,
    )
    _FALLBACKS[kind] = fallback
    return fallback
