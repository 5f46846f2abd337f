"""JAX's persistent compilation cache for the command line, on by default.

Compiling the trainer costs a CPU a minute; the cache keeps every compiled program on
disk, so a second run of the same shape, every ``--resume`` and every ``eval`` load
it instead. Where it lives, in order:

- ``JAX_COMPILATION_CACHE_DIR`` when set: JAX's own variable, left as the user set it;
- ``--no-compile-cache``, ``JAXOGN_CACHE_DIR=off``, or ``jaxogn bench`` (which
  measures compilation): no cache;
- ``JAXOGN_CACHE_DIR``: that folder;
- else ``$XDG_CACHE_HOME/jaxogn/jax`` (default ``~/.cache/jaxogn/jax``).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "JAXOGN_CACHE_DIR"
FLAG = "--no-compile-cache"
OFF = ("off", "0", "none", "")


def cache_dir(environ=os.environ) -> Path | None:
    """The cache folder jaxogn chooses from ``environ`` (None: off), see module docstring."""
    value = environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in OFF else Path(value).expanduser()
    base = environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxogn" / "jax"


def configure(argv: list[str]) -> str | None:
    """Turn the cache on for this process (before anything compiles) as the module
    docstring says; returns the folder in use, or None. A folder that cannot be
    created leaves the cache off: compiling is slower, never wrong."""
    import jax

    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    path = None if FLAG in argv or argv[:1] == ["bench"] else cache_dir()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    return str(path)
