"""The ``vehrecon`` command line. Each subcommand lives in ``vehrecon_jax/commands/<name>.py``
with a ``register(subparsers)`` function; this module only assembles them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from vehrecon_jax import __version__
from vehrecon_jax.errors import InputError

#: Subcommand modules, in the order ``--help`` lists them (roughly the data flow).
COMMANDS = (
    "info",
    "config",
    "disparity",
    "detect",
    "learn_asm",
    "synth",
    "scene_crops",
    "train_cnn",
    "eval_cnn",
    "reconstruct",
    "learn_weights",
    "evaluate",
    "bench",
    "demo",
)

DESCRIPTION = """\
Pose, type and shape of vehicles from calibrated stereo images, by fitting a
subcategory-aware deformable shape model (Coenen & Rottensteiner) with a
sequential Monte Carlo sampler. Run `vehrecon COMMAND --help` for details.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vehrecon",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"vehrecon_jax {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"vehrecon_jax.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"vehrecon_jax.commands.{name}":
                raise
            continue  # a stage whose issue has not landed yet simply has no subcommand
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    try:
        return int(args.run(args) or 0)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
