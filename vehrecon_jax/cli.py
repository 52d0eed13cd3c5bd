"""The ``vehrecon`` command line. Each subcommand lives in ``vehrecon_jax/commands/<name>.py``
with a ``register(subparsers)`` function; this module only assembles them.

Only the subcommand being run is imported (``vehrecon --help`` lists the others from
:data:`vehrecon_jax.commands.SUMMARIES` without importing jax, flax, cv2 or trimesh), so that
the top-level help answers at once. Help texts are printed as plain text: the reST markup of
the docstrings some commands reuse is taken out (:func:`plain_text`), and every option's default
is shown where its help does not already state it.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys

from vehrecon_jax import __version__, compile_cache
from vehrecon_jax.commands import MODULES, SUMMARIES
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs import EXIT_INPUT_ERROR

#: CLI names of the subcommands, in the order ``--help`` lists them.
COMMANDS = tuple(MODULES)

DESCRIPTION = """\
Pose, type and shape of vehicles from calibrated stereo images, by fitting a
subcategory-aware deformable shape model (Coenen & Rottensteiner) with a
sequential Monte Carlo sampler. Run 'vehrecon COMMAND --help' for details.
"""

_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|obj|exc|ref|doc|file|py:\w+):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_INTERPRETED = re.compile(r"(?<![`\w])`([^`]+)`(?![`\w])")
_STRONG = re.compile(r"\*\*([^*]+)\*\*")


def plain_text(text: str) -> str:
    """``text`` without reST markup: roles (``:mod:`a.b```) become their target, literals
    (double backquotes) and strong emphasis lose their marks, single-backquoted names are quoted
    with '...', and a paragraph-ending ``::`` becomes ``:``."""
    text = _ROLE.sub(lambda m: m.group(1), text)
    text = _LITERAL.sub(lambda m: m.group(1), text)
    text = _STRONG.sub(lambda m: m.group(1), text)
    text = _INTERPRETED.sub(lambda m: f"'{m.group(1)}'", text)
    return re.sub(r"(\S)::(\s|$)", r"\1:\2", text)


class VehreconParser(argparse.ArgumentParser):
    """An ArgumentParser whose help is plain text and shows every option's default."""

    def format_help(self) -> str:
        return plain_text(super().format_help())

    def format_usage(self) -> str:
        return plain_text(super().format_usage())

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        _show_default(action)
        return action


def _show_default(action: argparse.Action) -> None:
    if not action.option_strings or not action.help or action.help == argparse.SUPPRESS:
        return
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, ""):
        return  # flags, and options whose absence means "not given"
    if "default" in action.help.lower():
        return
    action.help += " (default: %(default)s)"


def _add_global_flags(parser: argparse.ArgumentParser, after_command: bool) -> None:
    # After the subcommand, the flag must not reset what was given before it.
    default = argparse.SUPPRESS if after_command else False
    parser.add_argument(
        "-v", "--verbose", action="store_true", default=default, help="log debug messages"
    )
    parser.add_argument(
        "--compile-cache",
        metavar="DIR",
        default=argparse.SUPPRESS if after_command else None,
        help="XLA's persistent compilation cache folder, or 'off' (default: "
        "$VEHRECON_COMPILE_CACHE, else $JAX_COMPILATION_CACHE_DIR, else "
        "~/.cache/vehrecon_jax/xla; vehrecon_jax.compile_cache)",
    )


def build_parser(commands: str | tuple[str, ...] | None = None) -> argparse.ArgumentParser:
    """The parser with ``commands`` fully registered (their modules imported) and the other
    subcommands listed by name and summary only. ``None`` registers every command."""
    if commands is None:
        commands = COMMANDS
    elif isinstance(commands, str):
        commands = (commands,)
    parser = VehreconParser(
        prog="vehrecon",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"vehrecon_jax {__version__}")
    _add_global_flags(parser, after_command=False)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if name in commands:
            module = importlib.import_module(f"vehrecon_jax.commands.{MODULES[name]}")
            module.register(subparsers)
            _add_global_flags(subparsers.choices[name], after_command=True)
        else:
            subparsers.add_parser(name, help=SUMMARIES[name])
    return parser


def _command_in(argv: list[str]) -> str | None:
    """The subcommand named in ``argv``: its first word that is not an option."""
    for token in argv:
        if not token.startswith("-"):
            return token if token in MODULES else None
    return None


def configure_logging(verbose: bool) -> None:
    """This package's messages at INFO (DEBUG with ``-v``); other libraries' at WARNING, so
    that jax's backend notes ("Unable to initialize backend 'tpu'") stay out of every run."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("vehrecon_jax").setLevel(logging.DEBUG if verbose else logging.INFO)
    for noisy in ("jax", "absl", "orbax", "flax", "matplotlib", "PIL", "trimesh"):
        logging.getLogger(noisy).setLevel(logging.DEBUG if verbose else logging.WARNING)


#: BLAS thread settings the command line pins to one thread unless the user set them.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def pin_blas_threads() -> bool:
    """Runs NumPy's BLAS on one thread, as Dask runs its workers, so that outputs do not
    depend on ``--workers``.

    A multi-threaded BLAS splits some sums by thread, so their float rounding (and, seldom, a
    box coordinate in the second decimal) depends on the thread count; Dask's nanny starts
    every worker with the three variables at 1. Setting them here, before NumPy is imported,
    gives a serial run the workers' sums. The host-side NumPy work (scene layout, detection) is
    small matrices, so one thread costs nothing measurable; XLA's and OpenCV's threads are
    not BLAS's and are unaffected. A variable the user set wins. Returns whether the setting
    can take effect (False once NumPy is loaded, e.g. when ``main`` is called from Python).
    """
    if "numpy" in sys.modules:
        return False
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    return True


def main(argv: list[str] | None = None) -> int:
    pin_blas_threads()
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_in(argv)
    parser = build_parser(command or ())
    args = parser.parse_args(argv)
    configure_logging(bool(getattr(args, "verbose", False)))
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    try:
        compile_cache.enable(getattr(args, "compile_cache", None))
        return int(args.run(args) or 0)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except OSError as exc:
        # A file-system fault (read-only folder, a file where a folder should be, a disk full)
        # is an input problem of the run, not a bug: one line naming the path.
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR


if __name__ == "__main__":
    sys.exit(main())
