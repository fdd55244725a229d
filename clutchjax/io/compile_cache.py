"""A persistent compilation cache for the command line and the notebooks.

Compiling the coupled scan takes seconds (about 6 s of a 12 s ``clutchjax simulate``); JAX can
store what XLA compiled in a folder and load it again in the next process instead of compiling.
:func:`enable_compilation_cache` switches that on, in a per-user cache folder; the CLI calls it
once per command (``--no-cache`` skips it), the notebooks in their setup cell. The library never
calls it: importing clutchjax changes no global JAX setting.

The folder, first match wins:

1. the ``path`` argument;
2. ``$CLUTCHJAX_CACHE_DIR``;
3. ``$XDG_CACHE_HOME/clutchjax/jax-cache`` (an absolute ``XDG_CACHE_HOME`` only, as the XDG
   specification says);
4. ``~/.cache/clutchjax/jax-cache``.

``CLUTCHJAX_NO_CACHE`` set to anything but ``""`` or ``"0"`` turns the cache off.
"""

from __future__ import annotations

import os
import sys
import tempfile
import warnings
from pathlib import Path

__all__ = ["CACHE_DIR_ENV", "NO_CACHE_ENV", "CompilationCacheWarning", "cache_dir", "cache_disabled", "cache_info", "enable_compilation_cache"]

CACHE_DIR_ENV = "CLUTCHJAX_CACHE_DIR"
NO_CACHE_ENV = "CLUTCHJAX_NO_CACHE"
_ENTRY_SUFFIX = "-cache"  # JAX's file cache: one file <program name>-<hash>-cache per entry


class CompilationCacheWarning(UserWarning):
    """The cache folder cannot be used; the run goes on without the cache."""


def cache_disabled(environ=None) -> bool:
    """Whether ``CLUTCHJAX_NO_CACHE`` switches the cache off: set to a non-empty value other
    than ``"0"``."""
    value = (os.environ if environ is None else environ).get(NO_CACHE_ENV, "")
    return value.strip() not in ("", "0")


def cache_dir(path=None, environ=None, home=None) -> Path:
    """The cache folder (not created): ``path`` if given, else ``$CLUTCHJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/clutchjax/jax-cache`` (an absolute one), else
    ``~/.cache/clutchjax/jax-cache``. ``environ`` (default ``os.environ``) and ``home``
    (default the user's home folder) are for tests."""
    env = os.environ if environ is None else environ
    if path is not None and str(path) != "":
        return Path(path).expanduser()
    if env.get(CACHE_DIR_ENV):
        return Path(env[CACHE_DIR_ENV]).expanduser()
    xdg = env.get("XDG_CACHE_HOME", "")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "clutchjax" / "jax-cache"
    return (Path.home() if home is None else Path(home)) / ".cache" / "clutchjax" / "jax-cache"


def _usable(folder: Path) -> str | None:
    """Create ``folder`` and check that a file can be written into it: ``None`` when it can,
    else why not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return e.strerror or type(e).__name__
    return None


def enable_compilation_cache(path=None) -> Path | None:
    """Turn on JAX's persistent compilation cache, so that a program compiled once is loaded
    from disk by later processes instead of compiled again (the second ``clutchjax simulate``
    compiles in a fraction of a second instead of seconds).

    Where: ``path``, else ``$CLUTCHJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/clutchjax/jax-cache``,
    else ``~/.cache/clutchjax/jax-cache`` (:func:`cache_dir`); the folder is created.
    Every compilation is stored, however short or small (``jax_persistent_cache_min_compile_time_secs``
    0, ``jax_persistent_cache_min_entry_size_bytes`` -1: no size limit), in this process from the
    call on; the cache is not bounded in size.

    Switch off: ``CLUTCHJAX_NO_CACHE=1`` (any non-empty value but ``0``) in the environment,
    ``--no-cache`` on the command line, or do not call this. Then, or when the folder cannot be
    created or written, it does nothing and returns ``None`` (the latter with one
    :class:`CompilationCacheWarning`); the run goes on and compiles as usual.

    Safe: JAX keys each entry on a hash of the lowered program (with its constants), the jaxlib
    version (released in step with jax), the backend and its version, the devices, the XLA
    flags and the compile options, so an entry is only ever used for the very program it was
    compiled from, on the same platform and versions; a stale one is simply never hit again.
    Deleting the folder, wholly or in part, at any time is safe: what is missing is compiled
    again. An entry cut short (a crash while JAX wrote it) is never used: JAX warns on each
    read and compiles afresh, until the folder is deleted. As JAX warns, a cache folder is
    trusted: do not point it at a folder others can write to.

    Calling it again with another folder moves the cache there (JAX's in-process handle is
    reset); with the same folder it changes nothing. Returns the folder in use, or ``None``.
    """
    if cache_disabled():
        return None
    folder = cache_dir(path)
    why = _usable(folder)
    if why is not None:
        warnings.warn(
            f"the compilation cache folder {folder} cannot be used ({why}); running without the cache "
            f"(set {CACHE_DIR_ENV} to a writable folder, or {NO_CACHE_ENV}=1 to silence this)",
            CompilationCacheWarning,
            stacklevel=2,
        )
        return None
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    folder = folder.resolve()
    if jax.config.jax_compilation_cache_dir != str(folder):
        jax.config.update("jax_compilation_cache_dir", str(folder))
        compilation_cache.reset_cache()  # JAX opens its folder once per process: reopen it at the new place
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    jax.config.update("jax_enable_compilation_cache", True)
    return folder


def cache_info(path=None) -> dict:
    """The cache folder and what it holds, for ``clutchjax doctor``: ``path`` (the folder
    :func:`cache_dir` gives, as a string), ``disabled`` (``CLUTCHJAX_NO_CACHE`` is set),
    ``active`` (JAX in this process writes there now), ``exists``, ``entries`` (compiled
    programs stored) and ``size_bytes`` (all files in it)."""
    folder = cache_dir(path)
    entries = size = 0
    exists = folder.is_dir()
    if exists:
        try:
            for f in folder.iterdir():
                try:
                    if f.is_file():
                        size += f.stat().st_size
                        entries += f.name.endswith(_ENTRY_SUFFIX)
                except OSError:  # removed meanwhile
                    continue
        except OSError:  # unreadable folder: report what was counted
            pass
    active = False
    if "jax" in sys.modules:  # do not import JAX just to ask
        jax = sys.modules["jax"]
        current = jax.config.jax_compilation_cache_dir
        active = bool(current) and bool(jax.config.jax_enable_compilation_cache) and exists and Path(current) == folder.resolve()
    return {"path": str(folder), "disabled": cache_disabled(), "active": active, "exists": exists, "entries": entries, "size_bytes": size}
