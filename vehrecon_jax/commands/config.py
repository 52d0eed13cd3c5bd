"""``vehrecon config``: print the defaults, or validate a config file and print it resolved."""

from __future__ import annotations

import argparse
from pathlib import Path

from vehrecon_jax.config import dumps_toml, load_config


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "config",
        help="print the default config or validate a TOML config",
        description="Without FILE, print every parameter with its default (the paper's values). "
        "With FILE, validate it and print the resolved config; a bad key is named.",
    )
    parser.add_argument("file", nargs="?", type=Path, help="a TOML config to validate")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    print(dumps_toml(load_config(args.file)), end="")
    return 0
