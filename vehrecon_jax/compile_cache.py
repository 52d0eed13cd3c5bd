"""XLA's persistent compilation cache for the ``vehrecon`` commands (issue 21).

The sampler compiles once per shape bucket, and on this project's 2-core machine that costs
20-30 s for the default Full+refine energy, paid again by every new process (each ``vehrecon``
run and each Dask worker). JAX can keep compiled executables on disk
(``jax_compilation_cache_dir``; keyed by the program, the compile options, the JAX version and
the machine, so a changed program or library never reads a stale entry); a second process then
only traces and lowers. Measured (docs/benchmarks.md): one vehicle's first sampler call 26 s
without the cache, 10 s with it.

Where, in this order: ``--compile-cache DIR`` of the command line; ``$VEHRECON_COMPILE_CACHE``;
an already set ``$JAX_COMPILATION_CACHE_DIR`` (left as it is); else
``$XDG_CACHE_HOME/vehrecon_jax/xla`` (``~/.cache/vehrecon_jax/xla``). ``off`` (or ``0``,
``none``) turns it off. The folder is trusted code: JAX runs what it finds there, so it must
not be writable by others (JAX's own warning); the default lies in the user's own cache folder.
The choice is also put in the environment, so that Dask workers started by the command use the
same folder.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: Environment variable naming the cache folder (or ``off``).
ENVIRONMENT_VARIABLE = "VEHRECON_COMPILE_CACHE"
#: JAX's own environment variable for the folder, read when jax is imported.
JAX_ENVIRONMENT_VARIABLE = "JAX_COMPILATION_CACHE_DIR"
OFF = ("off", "0", "none", "false", "no")


def default_folder() -> Path:
    """``$XDG_CACHE_HOME/vehrecon_jax/xla``, else ``~/.cache/vehrecon_jax/xla``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vehrecon_jax" / "xla"


def resolve_folder(requested: str | None = None) -> Path | None:
    """The cache folder for ``requested`` (a path, ``off``, or None: the environment, then the
    default); None when the cache is off."""
    for value in (requested, os.environ.get(ENVIRONMENT_VARIABLE)):
        if value is None or value == "":
            continue
        return None if value.strip().lower() in OFF else Path(value).expanduser()
    if os.environ.get(JAX_ENVIRONMENT_VARIABLE):
        return Path(os.environ[JAX_ENVIRONMENT_VARIABLE])
    return default_folder()


def enable(requested: str | None = None) -> Path | None:
    """Points JAX (this process, and the processes it starts) at the cache folder of
    :func:`resolve_folder`; returns it (None: off, and JAX's variable removed for children)."""
    folder = resolve_folder(requested)
    if folder is None:
        os.environ[ENVIRONMENT_VARIABLE] = "off"
        os.environ.pop(JAX_ENVIRONMENT_VARIABLE, None)
        if "jax" in sys.modules:
            sys.modules["jax"].config.update("jax_compilation_cache_dir", None)
        return None
    os.environ[ENVIRONMENT_VARIABLE] = str(folder)
    os.environ[JAX_ENVIRONMENT_VARIABLE] = str(folder)
    import jax

    jax.config.update("jax_compilation_cache_dir", str(folder))
    return folder
